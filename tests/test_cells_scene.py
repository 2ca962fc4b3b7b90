"""Cells in scenes: bad set-ups are one-line errors naming the cell; blow-ups stop the run."""
import math
import warnings

import h5py
import numpy as np
import pytest

import ibframe
from ibframe.registry import available_solvers
from ibframe.stepping import available_schemes, needs_linear_fluid

#: the IB schemes that run on every solver (the implicit one needs a fluid step linear in the
#: force: tests/test_implicit_scheme.py)
GENERAL_SCHEMES = [s for s in available_schemes() if not needs_linear_fluid(s)]
from tests.scenes import merged, scene_dict


def scene(cells, **over):
    """Cells in a Couette flow at the cells' scale: 20 um by 20 um, h = 0.5 um, walls at
    +-10 mm/s (shear rate 1000 1/s), 1.2 cP, dt = 1e-8 s, 20 steps, TRT collision."""
    return merged(scene_dict("couette", name="cells", cells=cells,
                             domain={"length": "20 um", "width": "20 um", "h": "0.5 um"},
                             flow={"top_wall_velocity": "10 mm/s",
                                   "bottom_wall_velocity": "-10 mm/s"},
                             time={"dt": "1e-8 s", "duration": "2e-7 s"},
                             lbm={"collision": "trt"}), **over)


RBC = {"kind": "rbc", "center": ["10 um", "10 um"]}
PLT = {"kind": "platelet", "center": ["3 um", "4 um"]}


@pytest.mark.parametrize("cells,words", [
    ([RBC, RBC | {"center": ["12 um", "10.5 um"]}], ["cells[1] (rbc at (12, 10.5) um)", "overlaps cells[0]"]),
    ([RBC | {"center": ["10 um", "1 um"]}], ["cells[0]", "below y = 0", "wall"]),
    ([PLT | {"center": ["3 um", "1.2 um"]}], ["cells[0]", "overlaps a wall"]),
    ([RBC | {"center": ["25 um", "10 um"]}], ["cells[0]", "outside the domain"]),
    ([RBC | {"shear_modulus": "-6e-3 dyn/cm"}], ["cells[0].shear_modulus", "must be >= 0"]),
    ([PLT | {"stiffness": "0 dyn/cm"}], ["cells[0]", "stiffness", "S > 0"]),
    ([{"kind": "ellipse", "center": ["10 um", "10 um"]}], ["cells[0].axes"]),
    ([RBC | {"colour": "red"}], ["cells[0].colour", "unknown key"]),
    ([RBC | {"center": ["10 um"]}], ["cells[0].center"]),
])
def test_bad_cells_are_one_line_errors(cells, words):
    with pytest.raises(ibframe.SceneError) as ei:
        ibframe.build(ibframe.load_scene(scene(cells)))
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


def test_cells_across_the_periodic_boundary_overlap():
    with pytest.raises(ibframe.SceneError, match=r"cells\[1\].*overlaps cells\[0\]"):
        ibframe.build(ibframe.load_scene(scene([RBC | {"center": ["1 um", "10 um"]},
                                                RBC | {"center": ["19 um", "10 um"]}])))


def test_cells_across_the_periodic_y_seam_overlap():
    raw = scene([RBC | {"center": ["10 um", "0.5 um"], "angle_deg": 90},
                 RBC | {"center": ["10 um", "19 um"], "angle_deg": 90}],
                domain={"y_boundary": "periodic"}, flow=None)
    with pytest.raises(ibframe.SceneError, match=r"cells\[1\].*overlaps cells\[0\]"):
        ibframe.build(ibframe.load_scene(raw))


def test_run_writes_cells_and_markers(tmp_path):
    sim = ibframe.build(ibframe.load_scene(scene([RBC, PLT], output={"interval": "1e-7 s"})))
    sim.run(progress=False, directory=tmp_path)
    with h5py.File(tmp_path / "cells.h5") as f:
        assert list(f["cells/kind"][:]) == [b"rbc", b"platelet"]
        assert f["cells/area"].shape == (3, 2) and f["markers/X"].shape[0] == 3
        # polygons of markers at h/2 = 0.25 um: within 1 % of the continuum areas
        assert f["cells/area"][0, 0] * 1e12 == pytest.approx(14.26, rel=0.01)   # seed eq. 14-15
        assert f["cells/area"][0, 1] * 1e12 == pytest.approx(np.pi, rel=0.01)   # 2 um circle
        n = f["cells/offsets"][2] - f["cells/offsets"][1]   # regular n-gon of radius 1 um
        assert f["cells/area"][0, 1] == pytest.approx(0.5 * n * 1e-12 * np.sin(2 * np.pi / n),
                                                      rel=1e-9)
        off = f["cells/offsets"][:]
        assert off[-1] == f["markers/X"].shape[1]


@pytest.mark.parametrize("scheme", GENERAL_SCHEMES)
def test_stiff_membrane_blow_up_names_the_cell(scheme):
    # the seed's RBC (K = 5e2 dyn/cm) at dt = 1e-7 s, h = 0.5 um is far past the explicit limit
    raw = scene([RBC], time={"dt": "1e-7 s", "duration": "1e-4 s"}, lbm={"max_mach": 0.3},
                ib={"guard_interval": 1, "scheme": scheme})
    with pytest.warns(ibframe.errors.IbframeWarning, match="explicit-IB limit of cells"):
        sim = ibframe.build(ibframe.load_scene(raw))
    with pytest.raises(ibframe.SimulationError) as ei:
        sim.run(progress=False, output=False)
    msg = str(ei.value)
    assert msg.startswith("step ") and "cells[0] (rbc)" in msg
    assert any(w in msg for w in ("stretched", "non-finite", "outside", "area changed",
                                  "density deviation"))


@pytest.mark.parametrize("solver", available_solvers())
@pytest.mark.parametrize("scheme", GENERAL_SCHEMES)
def test_schemes_run_on_every_solver_and_conserve_momentum_balance(solver, scheme):
    raw = scene([RBC | {"area_modulus": "1e-1 dyn/cm"}, PLT], solver=solver,
                ib={"scheme": scheme}, time={"dt": "2e-8 s", "duration": "2e-6 s"})
    sim = ibframe.build(ibframe.load_scene(raw))
    a0 = sim.cells.diagnostics(sim.structures.X)["area"]
    sim.run(progress=False, output=False)
    a1 = sim.cells.diagnostics(sim.structures.X)["area"]
    assert np.all(np.isfinite(sim.structures.X))
    assert np.max(np.abs(a1 / a0 - 1)) < 1e-3


def test_seed_dt_with_seed_rbc_warns_with_the_measured_limit():
    """The seed's RBC (K = 5e2 dyn/cm) at h = 1/7 um: explicit IB is stable only below
    c sqrt(rho h^3 / E) (c = 1.85 for the LBM with the explicit scheme: the smallest measured
    over red cells and platelets, ``solvers.lbm.solver.MEMBRANE_DT_COEFFICIENT``); dt = 2e-8 s
    is 9.0x over that estimate, and the framework says so."""
    import math

    from validation.cases.stiff_membrane import stiff_scene
    with pytest.warns(ibframe.errors.IbframeWarning, match=r"cells\[0\] \(rbc\).*by 9x"):
        sim = ibframe.build(ibframe.load_scene(stiff_scene("lbm", "explicit", 2e-8, 10)))
    dt_max, who = sim.membrane_dt_limit()
    E = 2 * (6e-6 + 2 * 0.5)
    expected = 1.85 * math.sqrt(sim.scene.fluid.density * (1e-6 / 7) ** 3 / E)
    assert dt_max == pytest.approx(expected, rel=1e-6) and who == "cells[0] (rbc)"
    # the stiff-membrane case measured 3.22e-9 s (2000-step trials): the estimate is below it
    assert 0.6 < dt_max / 3.22e-9 < 1.0


@pytest.mark.parametrize("factor,stable", [(0.8, True), (1.5, False)])
def test_stiff_rbc_stability_limit_lbm(factor, stable):
    from validation.cases.stiff_membrane import stiff_run_is_stable
    assert stiff_run_is_stable("lbm", "explicit", factor * 3.22e-9, steps=2000) is stable


@pytest.mark.parametrize("factor,stable", [(0.85, True), (1.15, False)])
def test_stiff_membrane_tether_sweep_finds_the_tether_law(factor, stable):
    """stiff-membrane's --tether-stiffnesses: with the soft Table II platelet between walls of
    kappa = 1e12 N/m^3 the walls set the limit, C sqrt(rho h / kappa) with the C = 3.26 that
    tether-stability measured (cosine4 kernel, no cell): stable at 0.85 of it, not at 1.15."""
    from solvers.fftns.solver import TETHER_DT_COEFF
    from validation.cases.stiff_membrane import CF2010_H, stiff_run_is_stable
    kappa = 1e12
    lim = TETHER_DT_COEFF * math.sqrt(1000.0 * CF2010_H / kappa)
    assert stiff_run_is_stable("fftns", "explicit", factor * lim, steps=600,
                               cell={"kind": "platelet"},
                               sections={"fftns": {"tether_stiffness": f"{kappa} N/m^3"}}) is stable


def test_plot_command_draws_snapshots_and_gif(tmp_path):
    import subprocess
    import sys

    from PIL import Image
    sim = ibframe.build(ibframe.load_scene(scene([RBC, PLT], output={"interval": "5e-8 s"})))
    sim.run(progress=False, directory=tmp_path)
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "plot", str(tmp_path / "cells.h5"),
                        "--gif"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    pngs = sorted(tmp_path.glob("cells_speed_t*.png"))   # named by time: first, middle, last
    assert len(pngs) == 3 and all(p.stat().st_size > 10_000 for p in pngs)
    gif = Image.open(tmp_path / "cells_speed.gif")
    assert gif.n_frames == 5   # frames at t = 0, 50, 100, 150, 200 ns


@pytest.mark.slow
def test_platelet_shear_solvers_agree():
    """Measured (ibframe validate platelet-shear): deviation from a circle 0.76 / 4.4 / 8.5 %
    (LBM) and 0.79 / 4.6 / 8.8 % (FFT) at 100 / 600 / 1200 1/s with the seed's Table II; every
    solver within 10 % of the first one's at 1200 1/s."""
    from validation.cases import platelet_shear as P
    dev = {s: P.run(P.Options(solver=s, shear_rates=(1200.0,)))["results"][0]
           ["max_radial_deviation"] for s in available_solvers()}
    ref = dev[available_solvers()[0]]
    for s, d in dev.items():
        assert d == pytest.approx(ref, rel=0.1), dev
        assert 0.05 < d < 0.12, (s, dev)


def test_xdmf_sidecar_opens_in_vtk_xdmf_reader(tmp_path):
    """ParaView's reader (VTK's vtkXdmfReader) sees every frame, the fields and the outlines."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkCommonExecutionModel import vtkStreamingDemandDrivenPipeline as SDDP
    from vtkmodules.vtkIOXdmf2 import vtkXdmfReader
    sim = ibframe.build(ibframe.load_scene(scene([RBC, PLT], output={"interval": "5e-8 s"})))
    sim.run(progress=False, directory=tmp_path)
    r = vtkXdmfReader()
    r.SetFileName(str(tmp_path / "cells.xdmf"))
    r.UpdateInformation()
    times = r.GetOutputInformation(0).Get(SDDP.TIME_STEPS())
    with h5py.File(tmp_path / "cells.h5") as f:
        np.testing.assert_allclose(times, f["frames/time"][:], rtol=1e-12)
        r.UpdateTimeStep(times[3])
        out = r.GetOutputDataObject(0)
        fluid, outlines = out.GetBlock(0), out.GetBlock(1)
        ux = vtk_to_numpy(fluid.GetPointData().GetArray("u_x"))
        np.testing.assert_array_equal(ux, f["frames/velocity"][3, 0].ravel())
        assert outlines.GetNumberOfCells() == 2
        pts = vtk_to_numpy(outlines.GetPoints().GetData())[:, :2]
        np.testing.assert_array_equal(pts, f["markers/X"][3])
        area = vtk_to_numpy(outlines.GetCellData().GetArray("area"))
        np.testing.assert_array_equal(area, f["cells/area"][3])


def test_coarse_marker_spacing_warns():
    with pytest.warns(ibframe.errors.IbframeWarning, match=r"cells\[0\]: marker_spacing above h/2"):
        sim = ibframe.build(ibframe.load_scene(scene([PLT | {"marker_spacing": 1.0}])))
    # the default spacing is h/2 or finer
    sim = ibframe.build(ibframe.load_scene(scene([RBC])))
    X = sim.structures.X
    assert np.max(sim.cells.edge_stretch(X) * sim.cells.L0) <= 0.5 * 0.5e-6 * (1 + 1e-9)


def test_self_intersecting_polygon_is_detected():
    from structures.shapes import self_intersects
    t = np.linspace(0, 2 * np.pi, 60, endpoint=False)
    eight = np.stack([np.sin(t), np.sin(t) * np.cos(t)], axis=1)   # a figure eight
    circle = np.stack([np.cos(t), np.sin(t)], axis=1)
    assert self_intersects(eight) and not self_intersects(circle)


def test_midpoint_reuses_the_lbm_velocity_across_steps_exactly(monkeypatch):
    """The LBM keeps current_velocity() until its state changes, so the midpoint scheme costs one
    moments pass per step (its end-of-step velocity is the next step's start): counted here, and
    the run is bitwise the one that recomputes it every time."""
    from solvers.lbm import _kernels as LK
    raw = scene([RBC | {"area_modulus": "1e-1 dyn/cm"}, PLT], ib={"scheme": "midpoint"},
                time={"dt": "2e-8 s", "duration": "4e-7 s"})
    runs = []
    for fresh in (False, True):
        sim = ibframe.build(ibframe.load_scene(raw))
        calls = []
        real = LK.moments
        monkeypatch.setattr(LK, "moments", lambda *a: (calls.append(1), real(*a))[1])
        if fresh:                              # forget the kept velocity before every step
            step = sim.scheme.step

            def forgetful(solver, coupling, structures, step=step):
                solver._cv = None
                step(solver, coupling, structures)
            monkeypatch.setattr(sim.scheme, "step", forgetful)
        n = sim.run(progress=False, output=False).steps
        monkeypatch.setattr(LK, "moments", real)
        runs.append((sim.structures.X.copy(), len(calls), n))
    (X0, c0, n), (X1, c1, _) = runs
    # (the guard and the end-of-run profile take moments passes of their own, in both runs)
    assert n == 20 and c1 - c0 == n - 1
    assert np.array_equal(X0, X1)
    with pytest.raises(ValueError):
        sim.solver.current_velocity()[0, 0, 0] = 1.0        # read-only


@pytest.mark.parametrize("over,words", [
    ({"domain": {"y_boundary": "periodic"}, "flow": None},
     ["ib.wall_repulsion_range = 0.5 um", "no walls"]),
    ({"ib": {"wall_repulsion_range": "5 um"}}, ["ib.wall_repulsion_range = 5 um", "quarter"]),
    ({"ib": {"wall_repulsion_range": "-1 um"}}, ["ib.wall_repulsion_range"]),
    ({"ib": {"wall_repulsion_range": "0.5 um", "wall_repulsion_stiffness": "0 N/m^3"}},
     ["ib.wall_repulsion_stiffness"]),
])
def test_bad_wall_repulsion_is_a_one_line_error(over, words):
    raw = merged(scene([RBC]), ib={"wall_repulsion_range": "0.5 um"})
    with pytest.raises(ibframe.SceneError) as ei:
        ibframe.build(ibframe.load_scene(merged(raw, **over)))
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("solver", available_solvers())
def test_wall_repulsion_pushes_a_cell_off_the_wall_on_every_solver(solver):
    """A platelet 0.25 um above the bottom wall (h/2) in fluid at rest: with a 1 um range the
    wall pushes it up (centroid speed > 0), the top of the channel is out of reach, and the
    push is the fluid's doing: the total force the markers spread equals the repulsion's
    analytic sum (membrane forces sum to zero). Without it the platelet barely moves."""
    plt = PLT | {"center": ["10 um", "1.25 um"]}
    base = scene([plt], solver=solver, flow={"top_wall_velocity": "0 m/s",
                                             "bottom_wall_velocity": "0 m/s"},
                 time={"dt": "1e-8 s", "duration": "1e-6 s"})
    speeds = {}
    for d0 in ("0 um", "1 um"):
        sim = ibframe.build(ibframe.load_scene(merged(base, ib={"wall_repulsion_range": d0})))
        c = sim.cells
        X0 = sim.structures.X[:c.n_markers].copy()
        if d0 != "0 um":
            F = c.forces(X0).copy()
            y = X0[:, 1]
            total = np.sum(2e9 * c.ell * np.clip(1e-6 - y, 0, None))
            assert np.sum(F[:, 1]) == pytest.approx(total, rel=1e-9)
            assert abs(np.sum(F[:, 0])) < 1e-9 * total
        y0 = c.diagnostics(X0)["centroid"][0, 1]
        sim.run(progress=False, output=False)
        speeds[d0] = (c.diagnostics(sim.structures.X[:c.n_markers])["centroid"][0, 1] - y0) / 1e-6
    assert speeds["1 um"] > 0
    assert abs(speeds["0 um"]) < 0.05 * speeds["1 um"], speeds


def test_wall_push_beyond_the_lattice_is_warned_and_the_warning_predicts_the_density():
    """A platelet 0.25 um off the bottom wall with a 1 um repulsion (traction kappa x 0.75 um
    = 1500 Pa at the start) on the LBM, in fluid at rest, at two dts: at 2e-8 s the lattice
    (rho c_s^2 = 2.1e5 Pa) carries it and no warning is given; at 2e-7 s (2.1e3 Pa) it does not,
    the warning names the key, the cell, the traction and a dt below which it would, and the run
    is predicted unstable (``ibframe run`` refuses it without --force). The
    warning's estimate, deviation = 0.5 T / (rho c_s^2), is checked against the density
    deviation the run raises in its first 20 steps (within 0.3-0.7 of T / (rho c_s^2); measured
    0.45 and 0.38)."""
    plt = PLT | {"center": ["10 um", "1.25 um"]}
    base = scene([plt], flow={"top_wall_velocity": "0 m/s", "bottom_wall_velocity": "0 m/s"},
                 ib={"wall_repulsion_range": "1 um"})
    for dt, warned in (("2e-8 s", False), ("2e-7 s", True)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = ibframe.build(ibframe.load_scene(merged(base, time={"dt": dt})))
        T, i, d = sim.cells.wall_push(sim.cells.initial_positions())
        assert d == pytest.approx(0.25e-6, abs=0.02e-6) and T == pytest.approx(2e9 * (1e-6 - d))
        w = [m for m in sim.warnings if m.startswith("ib.wall_repulsion_range = 1 um")]
        assert len(w) == int(warned), sim.warnings
        pc = 1000.0 * (0.5e-6 / sim.model.dt) ** 2 / 3         # rho c_s^2 [Pa]
        push = [lim for lim in sim.model.stability_limits() if "walls' push" in lim["what"]]
        assert len(push) == 1 and push[0]["exceeded"] == warned, push   # `ibframe run` refuses
        assert push[0]["dt_s"] == pytest.approx(sim.model.dt * math.sqrt(0.05 * 2 * pc / T),
                                                rel=1e-2)
        peak = 0.0
        for _ in range(20):
            sim.model.step(1)
            peak = max(peak, sim.solver.density_variation())
        assert 0.3 < peak / (T / pc) < 0.7, (dt, peak, T / pc)
        if warned:
            msg = w[0]
            assert "cells[0] (platelet)" in msg and f"{T:.3g} Pa" in msg and "\n" not in msg
            dt_ok = float(msg.split("reduce time.dt below ")[1].split(" s")[0])
            assert dt_ok == pytest.approx(push[0]["dt_s"], rel=1e-2)
            d0_ok = float(msg.split("ib.wall_repulsion_range below ")[1].split(" um")[0])
            assert d0_ok == pytest.approx((d + 0.05 * 2 * pc / 2e9) * 1e6, rel=1e-2)


def test_run_refuses_a_wall_push_the_lattice_cannot_carry(tmp_path):
    """`ibframe run` of the platelet 0.25 um off the wall with a 1 um repulsion at dt = 2e-7 s
    (the test above: limit 7.4e-8 s) is refused before any work, naming the push's limit and
    its remedies (dt, stiffness, range) in one line; nothing is written."""
    import subprocess
    import sys
    from tests.scenes import write_toml
    plt = PLT | {"center": ["10 um", "1.25 um"]}
    raw = scene([plt], flow={"top_wall_velocity": "0 m/s", "bottom_wall_velocity": "0 m/s"},
                ib={"wall_repulsion_range": "1 um"}, time={"dt": "2e-7 s"})
    path = write_toml(tmp_path / "push.toml", raw)
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "run", str(path), "--no-progress",
                        "--output", str(tmp_path / "out")], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode != 0
    line = r.stderr.strip().splitlines()[-1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        lim = ibframe.build(ibframe.load_scene(raw)).model.predicted_unstable()
    assert "walls' push" in lim["what"] and lim["dt_s"] == pytest.approx(7.4e-8, rel=0.02)
    for words in ("time.dt = 2e-07 s", "walls' push at t = 0", "cells[0] (platelet)",
                  f"at most {0.7 * lim['dt_s']:.3g} s", "ib.wall_repulsion_stiffness below",
                  "ib.wall_repulsion_range below", "--force"):
        assert words in line, line
    assert not (tmp_path / "out").exists()
