"""`ibframe plot` (ibframe/plots.py): one-line errors that write nothing, vorticity against
analytic fields, one colour scale per run, file names by time, figure aspect, GIF frames, the
per-cell series, reading a run file while it is being written (SWMR)."""
import argparse
import json
import warnings

import h5py
import numpy as np
import pytest
from PIL import Image

import ibframe
from ibframe import plots
from ibframe.errors import IbframeError
from tests.scenes import merged, scene_dict


# --------------------------------------------------------------------------------------------
# synthetic run files, in the layout of ibframe/io.py

def write_run(path, L=20e-6, W=50e-6, h=1e-6, times=(0.0, 5e-4, 1e-3), u=None, rho=None,
              fields=("velocity", "density"), cells=0, name="demo", **attrs):
    """A run file of an L x W domain (nodes at (i + 1/2) h), frames at ``times`` [s].

    u(t, X, Y) -> (ux, uy) [m/s] on the (ny, nx) node arrays X, Y [m] (default: a Poiseuille
    profile 1 mm/s x (1 + frame index) at the centre); rho(t, X, Y) [kg/m^3] (default 1000 plus
    a small ripple). ``cells``: that many cells (kinds cycling rbc, platelet, ellipse), 12
    markers each, with made-up diagnostics."""
    nx, ny = round(L / h), round(W / h)
    x, y = (np.arange(nx) + 0.5) * h, (np.arange(ny) + 0.5) * h
    X, Y = np.meshgrid(x, y)
    times = np.asarray(times, float)
    nf = len(times)
    with h5py.File(path, "w") as f:
        f.attrs.update({"scene_name": name, "solver": "lbm", "dt": 1e-7,
                        "scene": json.dumps({"name": name, "time": {
                            "duration": f"{times[-1] if nf else 0} s"}})})
        f.attrs.update(attrs)
        f["grid/x"], f["grid/y"] = x, y
        f["frames/time"] = times
        f["frames/step"] = np.arange(nf)
        if "velocity" in fields:
            v = np.zeros((nf, 2, ny, nx))
            for k, t in enumerate(times):
                if u is None:
                    v[k, 0] = 1e-3 * (1 + k) * Y * (W - Y) / (W / 2) ** 2
                else:
                    v[k, 0], v[k, 1] = u(t, X, Y)
            f["frames/velocity"] = v
        if "density" in fields:
            f["frames/density"] = np.array([1000.0 + 1e-3 * np.sin(X / W) * (1 + k) if rho is None
                                            else rho(t, X, Y) for k, t in enumerate(times)]
                                           ).reshape(nf, ny, nx)
        if cells:
            kinds = [("rbc", "platelet", "ellipse")[c % 3] for c in range(cells)]
            th = np.linspace(0, 2 * np.pi, 12, endpoint=False)
            P = np.vstack([np.c_[(c + 0.5) * L / cells + 1e-6 * np.cos(th),
                                 W / 2 + 0.5e-6 * np.sin(th)] for c in range(cells)])
            f["cells/kind"] = np.array(kinds, dtype="S16")
            f["cells/offsets"] = np.arange(cells + 1) * 12
            rng = np.random.default_rng(0)
            for k in ("area", "perimeter", "axis_ratio", "max_stretch"):
                f["cells/" + k] = 1 + rng.random((nf, cells))
            f["cells/inclination"] = np.outer(times, np.ones(cells)) * 100
            f["cells/phase"] = np.angle(np.exp(1j * np.outer(times, np.arange(1, cells + 1)) * 1e4))
            f["cells/centroid"] = np.full((nf, cells, 2), W / 2)
            f["markers/X"] = np.repeat(P[None], nf, axis=0)
    return path


@pytest.fixture
def run(tmp_path):
    return write_run(tmp_path / "demo.h5")


def listing(d):
    return sorted(p.name for p in d.iterdir()) if d.exists() else []


# --------------------------------------------------------------------------------------------
# every failure: one line naming the argument, nothing written

def _bad_inputs(tmp):
    """name -> (path, plot_run keywords, words of the message)."""
    real = write_run(tmp / "real.h5", times=np.linspace(0, 1e-3, 5))
    b = real.read_bytes()
    (tmp / "half.h5").write_bytes(b[:len(b) // 2])
    (tmp / "notes.h5").write_text("frames, not HDF5\n")
    with h5py.File(tmp / "other.h5", "w") as f:
        f["data"] = np.arange(3)
    ck = tmp / "demo_step000200.ckpt.h5"
    with h5py.File(ck, "w") as f:                  # what ibframe.checkpoint writes
        f.attrs.update({"scene": "{}", "step": 200, "t": 2e-5, "frames": 3})
        f.create_group("solver")["f"] = np.zeros(3)
        f.create_group("structures")["X"] = np.zeros((3, 2))
    (tmp / "folder").mkdir()
    write_run(tmp / "dens.h5", fields=("density",))
    write_run(tmp / "vel.h5", fields=("velocity",))
    write_run(tmp / "empty.h5", times=())
    (tmp / "blocker").write_text("a file")
    return {
        "missing": (tmp / "nope.h5", {}, ["nope.h5", "does not exist"]),
        "folder": (tmp / "folder", {}, ["is a folder"]),
        "not hdf5": (tmp / "notes.h5", {}, ["not an HDF5 file"]),
        "truncated": (tmp / "half.h5", {}, ["truncated"]),
        "checkpoint": (ck, {}, ["checkpoint", "step 200", "ibframe run SCENE --restart"]),
        "not a run": (tmp / "other.h5", {}, ["not an ibframe run", "/frames"]),
        "no velocity": (tmp / "dens.h5", {"field": "vorticity"},
                        ["--field vorticity", "velocity", "it has: density", "--field density"]),
        "no density": (tmp / "vel.h5", {"field": "density"},
                       ["--field density", "it has: velocity", "--field speed or ux"]),
        "unknown field": (real, {"field": "pressure"}, ["--field 'pressure'", "speed, ux, uy"]),
        "no frames": (tmp / "empty.h5", {}, ["no frames"]),
        "times unreadable": (real, {"times": "0.5 ms, soon"}, ["--times", "soon"]),
        "times wrong unit": (real, {"times": "3 m"}, ["--times", "3 m", "time"]),
        "times outside": (real, {"times": "0.5 ms,2 ms"},
                          ["--times 2 ms", "outside", "0 ms to 1 ms"]),
        "output under a file": (real, {"out_dir": tmp / "blocker" / "figs"},
                                ["--output", "cannot be created"]),
        "output is a file": (real, {"out_dir": tmp / "blocker"}, ["--output", "is a file"]),
        "vmin above vmax": (real, {"vmin": 3.0, "vmax": 1.0}, ["--vmin", "below --vmax"]),
        "vmin above the data": (real, {"vmin": 50.0},
                                ["--vmin 50 mm/s", "maximum 4.998 mm/s", "give --vmax"]),
        "vmax below the data": (real, {"vmax": -1, "field": "ux"},
                                ["--vmax -1 mm/s", "minimum 0", "give --vmin"]),
        "series without cells": (real, {"series": True}, ["--series", "no cells"]),
        "fps": (real, {"fps": 0, "gif": True}, ["--fps"]),
    }


CASES = ["missing", "folder", "not hdf5", "truncated", "checkpoint", "not a run",
         "no velocity", "no density", "unknown field", "no frames",
         "times unreadable", "times wrong unit", "times outside",
         "output under a file", "output is a file",
         "vmin above vmax", "vmin above the data", "vmax below the data",
         "series without cells", "fps"]


@pytest.mark.parametrize("case", CASES)
def test_every_failure_is_one_line_and_writes_nothing(tmp_path, case):
    path, kw, words = _bad_inputs(tmp_path)[case]
    kw.setdefault("out_dir", tmp_path / "figs")
    before = listing(tmp_path)
    with pytest.raises(IbframeError) as ei:
        plots.plot_run(path, **kw)
    msg = str(ei.value)
    assert msg.startswith("plot: ") and "\n" not in msg
    for w in words:
        assert w in msg, (w, msg)
    assert listing(tmp_path) == before                     # no figs/ folder, no file
    assert not (tmp_path / "figs").exists()


def test_the_checkpoint_message_names_the_run_beside_it(tmp_path):
    write_run(tmp_path / "demo.h5")
    ck = tmp_path / "demo_step000200.ckpt.h5"
    with h5py.File(ck, "w") as f:
        f.attrs.update({"step": 200, "t": 2e-5})
        f.create_group("solver")
        f.create_group("structures")
    with pytest.raises(IbframeError, match=r"--restart .*demo_step000200.ckpt.h5.*demo\.h5"):
        plots.plot_run(ck)


def test_an_unwritable_output_folder_is_refused_before_drawing(run, tmp_path, monkeypatch):
    """A folder that exists but cannot be written (as for a read-only folder: root may write
    anywhere, so the refusal is simulated at the probe file plots writes)."""
    figs = tmp_path / "figs"
    figs.mkdir()

    def denied(path, *a, **k):
        raise PermissionError(13, "Permission denied", str(path))
    monkeypatch.setattr(plots, "open", denied, raising=False)
    with pytest.raises(IbframeError,
                       match=r"--output .*figs.*cannot be written.*Permission denied"):
        plots.plot_run(run, out_dir=figs)
    assert listing(figs) == []


def test_a_read_only_output_folder_is_refused(run, tmp_path):
    import os
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders")
    figs = tmp_path / "ro"
    figs.mkdir()
    figs.chmod(0o555)
    try:
        with pytest.raises(IbframeError, match="cannot be written"):
            plots.plot_run(run, out_dir=figs)
        assert listing(figs) == []
    finally:
        figs.chmod(0o755)


def test_a_failed_write_leaves_no_partial_file(run, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    def half_then_fail(self, fname, **kw):
        with open(fname, "wb") as fh:
            fh.write(b"\x89PNG half")
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(Figure, "savefig", half_then_fail)
    figs = tmp_path / "figs"
    with pytest.raises(IbframeError, match="No space left on device.*no partial file"):
        plots.plot_run(run, out_dir=figs)
    assert listing(figs) == []


def test_cmd_plot_options(run, tmp_path, capsys):
    p = argparse.ArgumentParser()
    plots.add_plot_arguments(p)
    figs = tmp_path / "figs"
    args = p.parse_args([str(run), "--output", str(figs), "--times", "0.5 ms,1e-3",
                         "--range=0,4", "--field", "ux"])
    assert plots.cmd_plot(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert out == [f"wrote {figs / 'demo_ux_t0.500ms.png'}",
                   f"wrote {figs / 'demo_ux_t1.000ms.png'}"]
    meta = Image.open(figs / "demo_ux_t0.500ms.png").text["Description"]
    assert "vmin=0.0 vmax=4.0" in meta and "unit=mm/s" in meta
    for argv, words in ((["--range", "1,2", "--vmin", "0"], "either --range"),
                        (["--range", "1"], "--range"), (["--vmax", "fast"], "--vmax 'fast'")):
        with pytest.raises(IbframeError, match=words):
            plots.cmd_plot(p.parse_args([str(run), "--output", str(tmp_path / "x")] + argv))
    assert not (tmp_path / "x").exists()


# --------------------------------------------------------------------------------------------
# numbers

def test_vorticity_of_a_shear_and_of_a_rotation():
    h, ny, nx = 0.5e-6, 20, 16
    y = (np.arange(ny) + 0.5) * h
    x = (np.arange(nx) + 0.5) * h
    X, Y = np.meshgrid(x, y)
    g = 1100.0                                   # u_x = g y: omega = -g, first and last row too
    w = plots.vorticity(np.stack([g * Y, 0 * Y]), h)
    np.testing.assert_allclose(w, -g, rtol=1e-10)
    a = 300.0                                    # u = (-a y, a x): omega = 2 a (inside in x;
    w = plots.vorticity(np.stack([-a * Y, a * X]), h)   # x is differenced periodically)
    np.testing.assert_allclose(w[:, 1:-1], 2 * a, rtol=1e-10)


def test_vorticity_is_second_order_in_x_and_at_the_walls():
    """omega of u = (sin(k y) / k, sin(k x) / k) is cos(k x) - cos(k y); the error falls 4x per
    halving of h (centred inside, one-sided second order at the first and last row)."""
    L, k = 10e-6, 2 * np.pi / 10e-6
    err = []
    for n in (32, 64, 128):
        h = L / n
        c = (np.arange(n) + 0.5) * h
        X, Y = np.meshgrid(c, c)
        w = plots.vorticity(np.stack([np.sin(k * Y) / k, np.sin(k * X) / k]), h)
        err.append(np.max(np.abs(w - (np.cos(k * X) - np.cos(k * Y)))))
    order = np.log2(np.array(err[:-1]) / np.array(err[1:]))
    assert np.all(order > 1.9), (err, order)


def test_the_drawn_vorticity_is_the_files_in_1_per_s(tmp_path):
    g = 1100.0
    p = write_run(tmp_path / "shear.h5", u=lambda t, X, Y: (g * Y, 0 * Y))
    f, info = plots.open_run(p)
    with f:
        np.testing.assert_allclose(plots.field_values(f, info, "vorticity", 1), -g, rtol=1e-10)
        s = plots.field_values(f, info, "speed", 2)
    np.testing.assert_allclose(s, g * info.y[:, None] * 1e3 * np.ones(len(info.x)), rtol=1e-12)


def test_one_colour_scale_for_all_frames(tmp_path):
    """Uniform speed k mm/s in frame k: with one scale over the frames drawn, frame 0 is drawn
    in the bottom colour of viridis and the last frame in its top colour."""
    from matplotlib import colormaps
    times = np.arange(5) * 1e-4
    p = write_run(tmp_path / "ramp.h5", times=times,
                  u=lambda t, X, Y: (np.full_like(X, t * 10.0), 0 * X))   # 1e-3 m/s per frame
    out = plots.plot_run(p, tmp_path / "figs", times=[0.0, 2e-4, 4e-4])
    metas = [Image.open(q).text["Description"].split("; ")[-1] for q in out]
    assert len(out) == 3 and len(set(metas)) == 1
    assert metas[0] == "field=speed unit=mm/s vmin=0.0 vmax=4.0"

    def share(q, rgb):
        a = np.asarray(Image.open(q).convert("RGB"), dtype=int)
        return np.mean(np.all(np.abs(a - rgb) <= 2, axis=-1))
    lo, hi = (np.round(np.array(colormaps["viridis"](v)[:3]) * 255) for v in (0.0, 1.0))
    assert share(out[0], lo) > 0.15 and share(out[0], hi) < 0.01
    assert share(out[2], hi) > 0.15 and share(out[2], lo) < 0.01
    # with the GIF, the PNGs share the GIF's scale (all frames): frame 2 of 0..4 in the middle
    out = plots.plot_run(p, tmp_path / "g", times=[2e-4], gif=True, field="ux")
    assert Image.open(out[0]).text["Description"].endswith("vmin=0.0 vmax=4.0")


def test_color_range_helper():
    assert plots.color_range([np.array([1.0, np.nan]), np.array([3.0, -0.5])]) == (-0.5, 3.0)
    assert plots.color_range([np.array([1.0, -0.5])], diverging=True) == (-1.0, 1.0)
    assert plots.color_range([np.zeros(3)]) == (0.0, 1.0)
    with pytest.raises(ValueError):
        plots.color_range([np.array([np.nan])])


def test_frames_are_named_by_time_sortable_and_unique():
    t = np.arange(21) * 5e-4                        # 0 .. 10 ms
    lab = plots.time_labels(t)
    assert lab[1] == "t00.500ms" and lab[-1] == "t10.000ms"
    assert sorted(lab) == lab and len(set(lab)) == len(lab)
    lab = plots.time_labels(np.arange(5) * 5e-8)    # 50 ns apart: more decimals
    assert lab == ["t0.00000ms", "t0.00005ms", "t0.00010ms", "t0.00015ms", "t0.00020ms"]
    assert plots.time_labels([0.0, 1e-3], duration=20e-3) == ["t00.000ms", "t01.000ms"]


def test_times_with_units_pick_the_nearest_frames(run, tmp_path):
    out = plots.plot_run(run, tmp_path, times="0.4 ms, 1e-3, 1000 us")
    assert [q.name for q in out] == ["demo_speed_t0.500ms.png", "demo_speed_t1.000ms.png"]
    out = plots.plot_run(run, tmp_path / "all", times="all", field="density", fmt="svg")
    assert [q.name for q in out] == [f"demo_density_t{s}ms.svg"
                                     for s in ("0.000", "0.500", "1.000")]


@pytest.mark.parametrize("length_um", [20, 700])
def test_the_domain_fills_the_figure(tmp_path, length_um):
    """A 20 x 50 um and a 700 x 50 um channel: the axes have the domain's aspect and fill most
    of the figure's height (narrow) or width (wide); the figure stays within 2.5 .. 12.5 in."""
    (w, h), orient = plots.figure_size(length_um, 50)
    assert 2.5 <= h <= 12.5 and 3 <= w <= 12.5
    assert orient == ("vertical" if length_um == 20 else "horizontal")
    p = write_run(tmp_path / "c.h5", L=length_um * 1e-6, cells=3)
    fig = plots.snapshot_figure(p, field="vorticity")
    try:
        ax = fig.axes[0]
        bb = ax.get_window_extent()
        W, H = fig.get_size_inches() * fig.dpi
        assert bb.width / bb.height == pytest.approx(length_um / 50, rel=0.01)
        assert ax.get_xlim() == pytest.approx((0, length_um))
        assert ax.get_ylim() == pytest.approx((0, 50))
        if length_um == 20:
            assert bb.height / H > 0.75
        else:
            assert bb.width / W > 0.9 and bb.height / H > 0.25
        assert "demo (lbm): t = 1.000 ms" == ax.get_title()
        assert [t.get_text() for t in fig.legends[0].get_texts()] == ["rbc (1)", "platelet (1)",
                                                                      "ellipse (1)"]
        assert "[1/s]" in fig.axes[1].get_ylabel() + fig.axes[1].get_xlabel()
    finally:
        plots.pyplot().close(fig)
    fig = plots.snapshot_figure(write_run(tmp_path / "n.h5", L=length_um * 1e-6))
    assert fig.legends == []                      # no cells, no legend
    plots.pyplot().close(fig)


def test_gif_has_every_frame_and_the_colour_bar(tmp_path):
    p = write_run(tmp_path / "g.h5", times=np.arange(7) * 1e-4, cells=2)
    out = plots.plot_run(p, tmp_path, times=[], gif=True, fps=5)
    assert [q.name for q in out] == ["g_speed.gif"]
    im = Image.open(out[0])
    assert im.n_frames == 7 and im.info["duration"] == 200
    out = plots.plot_run(p, tmp_path, times=[], gif=True, every=3, field="uy")
    assert Image.open(out[0]).n_frames == 3           # frames 0, 3, 6
    assert listing(tmp_path) == ["g.h5", "g_speed.gif", "g_uy.gif"]   # no temporary left


def test_series_of_many_cells(tmp_path):
    p = write_run(tmp_path / "many.h5", times=np.arange(6) * 1e-4, cells=12)
    out = plots.plot_run(p, tmp_path, times=[], series=True, fmt="pdf")
    assert [q.name for q in out] == ["many_cells.pdf"]
    assert out[0].read_bytes()[:5] == b"%PDF-"


def test_plot_profile_labels(tmp_path):
    y = np.linspace(0, 50e-6, 11)
    q = plots.plot_profile(y, y * 10, y * 10.1, tmp_path / "a.png", title="run", error=0.01)
    assert Image.open(q).text["Title"] == "run\nrelative L2 error 1.00e-02"
    q = plots.plot_profile(y, y * 10, y * 10.1, tmp_path / "b.png", title="run", error=0.01,
                           reference_label="cell-free analytic",
                           difference_label="relative L2 difference from the cell-free "
                           "analytic profile")
    meta = Image.open(q).text
    assert meta["Title"].endswith(
        "relative L2 difference from the cell-free analytic profile 1.00e-02")
    assert "cell-free analytic" in meta["Description"]


# --------------------------------------------------------------------------------------------
# a run being written (SWMR)

def test_a_run_being_written_in_swmr_mode_is_read(tmp_path):
    p = tmp_path / "live.h5"
    ny, nx = 6, 4
    w = h5py.File(p, "w", libver="latest")
    try:
        w.attrs["scene_name"] = "live"
        w["grid/x"] = (np.arange(nx) + 0.5) * 1e-6
        w["grid/y"] = (np.arange(ny) + 0.5) * 1e-6
        t = w.create_dataset("frames/time", shape=(0,), maxshape=(None,), dtype="f8")
        v = w.create_dataset("frames/velocity", shape=(0, 2, ny, nx), maxshape=(None, 2, ny, nx),
                             dtype="f8", chunks=(1, 2, ny, nx))
        w.swmr_mode = True

        def append(n, time_too=True):
            v.resize(n + 1, axis=0)
            v[n] = (n + 1) * 1e-3
            if time_too:
                t.resize(n + 1, axis=0)
                t[n] = n * 1e-4
            w.flush()
        for n in range(2):
            append(n)
        out = plots.plot_run(p, tmp_path / "a", times="all", field="ux")
        assert [q.name for q in out] == ["live_ux_t0.000ms.png", "live_ux_t0.100ms.png"]
        append(2, time_too=False)                   # velocity one frame ahead of the time
        out = plots.plot_run(p, tmp_path / "b", times="all", gif=True)
        assert len(out) == 3 and Image.open(out[-1]).n_frames == 2
        t.resize(3, axis=0)                          # time resized, value not yet written
        w.flush()
        f, info = plots.open_run(p)
        f.close()
        assert len(info.t) == 2
        t[2] = 2e-4
        w.flush()
        out = plots.plot_run(p, tmp_path / "c", times=[2e-4])
        assert [q.name for q in out] == ["live_speed_t0.200ms.png"]
    finally:
        w.close()


# --------------------------------------------------------------------------------------------
# a real run, with cells and a checkpoint

@pytest.fixture(scope="module")
def real_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("real")
    cells = [{"kind": "rbc", "center": ["10 um", "10 um"]},
             {"kind": "platelet", "center": ["3 um", "4 um"]}]
    sc = merged(scene_dict("couette", name="cells", cells=cells,
                           domain={"length": "20 um", "width": "20 um", "h": "0.5 um"},
                           flow={"top_wall_velocity": "10 mm/s",
                                 "bottom_wall_velocity": "-10 mm/s"},
                           time={"dt": "1e-8 s", "duration": "2e-7 s"}),
                output={"interval": "5e-8 s", "profile_plot": False},
                checkpoint={"interval": "1e-7 s"})
    with warnings.catch_warnings():      # the platelet is thinner than the kernel: expected
        warnings.simplefilter("ignore", ibframe.errors.IbframeWarning)
        sim = ibframe.build(ibframe.load_scene(sc))
    sim.run(progress=False, directory=d)
    return d


def test_a_real_run(real_run, tmp_path):
    out = plots.plot_run(real_run / "cells.h5", tmp_path, gif=True, series=True)
    assert [q.name for q in out] == ["cells_speed_t0.00000ms.png", "cells_speed_t0.00010ms.png",
                                     "cells_speed_t0.00020ms.png", "cells_speed.gif",
                                     "cells_cells.png"]
    assert all(q.stat().st_size > 10_000 for q in out)
    assert Image.open(out[3]).n_frames == 5          # frames at t = 0, 50, ..., 200 ns
    ck = sorted(real_run.glob("cells_step*.ckpt.h5"))
    assert ck
    with pytest.raises(IbframeError, match="checkpoint.*--restart"):
        plots.plot_run(ck[-1], tmp_path / "no")
    assert not (tmp_path / "no").exists()


def test_series_data_units_and_unwrapped_phase(tmp_path):
    """Inclination in degrees, centroid y in µm, and the phase unwrapped: the file's phase is a
    ramp (c + 1) x 1e4 rad/s wrapped into (-pi, pi], 1, 2, 3 rad per frame."""
    t = np.arange(8) * 1e-4
    f, info = plots.open_run(write_run(tmp_path / "s.h5", times=t, cells=3))
    with f:
        (_, ratio), (_, incl), (_, cy), (_, phase) = plots.series_data(f, info)
        np.testing.assert_allclose(incl, np.degrees(f["cells/inclination"][...]))
    np.testing.assert_allclose(cy, 25.0)
    np.testing.assert_allclose(phase, np.outer(t, [1, 2, 3]) * 1e4, atol=1e-9)
    assert ratio.shape == (8, 3)


def test_stability_limits_chart_draws_the_tether_law_and_tau(tmp_path, saved_axes):
    """plot_stability_limits: the tether panel's dashed law is TETHER_DT_COEFF sqrt(rho h /
    kappa) (from each row's c_tether), the LBM's viscosity panel is drawn against tau."""
    import math

    from solvers.fftns.solver import TETHER_DT_COEFF
    from validation.plots import plot_stability_limits
    rho_h = 1000.0 * 1e-6 / 7
    rows = [{"scheme": "explicit", "modulus": "tether", "value": k, "bracket": [1, 2],
             "dt_max_s": 3.3 * math.sqrt(rho_h / k), "c_tether": 3.3} for k in (1e11, 1e12)]
    plot_stability_limits({"solver": "fftns", "seed_dt_s": 2e-8, "results": rows},
                          tmp_path / "t.png")
    (ax,) = saved_axes["axes"]
    law = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"][0]
    k, y = law.get_data()
    assert list(k) == [1e11, 1e12]
    assert y == pytest.approx([TETHER_DT_COEFF * math.sqrt(rho_h / x) for x in k], rel=1e-9)
    visc = [{"scheme": "explicit", "modulus": "viscosity", "value": v, "bracket": [1, 2],
             "dt_max_s": 3e-9, "viscosity_Pa_s": v * 1e-3, "tau_at_limit": 0.5 + v}
            for v in (0.4, 1.2, 4.0)]
    plot_stability_limits({"solver": "lbm", "seed_dt_s": 2e-8, "results": visc},
                          tmp_path / "v.png")
    (ax,) = saved_axes["axes"]
    assert "tau" in ax.get_xlabel()
    xs = sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_marker() == "o"
                and len(ln.get_xdata()) == 1)
    assert xs == pytest.approx([0.9, 1.7, 4.5])
