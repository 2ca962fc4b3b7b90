"""The FFT/projection Navier-Stokes solver: FFT back-ends, projection, kernels, walls, errors."""
import math

import numpy as np
import pytest

import ibframe
from solvers.fftns import _kernels
from solvers.fftns.fft import FFT2
from tests.scenes import make_scene, scene_dict


def box_scene(n=32, backend="auto", advection=True, dt="2e-7 s"):
    """A fluid at rest in an n um by n um box periodic both ways, h = 1 um, 1.2 cP, 1 g/cm^3,
    dt = 2e-7 s, 50 steps (1e-5 s), no drive (the tests push it with forces of their own)."""
    return make_scene("periodic", "fftns", flow=None,
                      domain={"length": f"{n} um", "width": f"{n} um"},
                      time={"dt": dt, "duration": "1e-5 s"},
                      fftns={"advection": advection}, machine={"fft_backend": backend})


def test_pyfftw_and_numpy_fft_agree():
    rng = np.random.default_rng(0)
    a = rng.normal(size=(2, 48, 40))
    f1, f2 = FFT2(2, 48, 40, backend="pyfftw"), FFT2(2, 48, 40, backend="numpy")
    assert f1.backend == "pyfftw" and f2.backend == "numpy"
    A1, A2 = f1.forward(a).copy(), f2.forward(a)
    np.testing.assert_allclose(A1, A2, rtol=0, atol=1e-12 * np.abs(A2).max())
    np.testing.assert_allclose(f1.inverse(A1), a, atol=1e-13)
    np.testing.assert_allclose(f2.inverse(A2), a, atol=1e-13)


def test_solver_gives_the_same_flow_with_both_fft_backends():
    rng = np.random.default_rng(1)
    forces = rng.normal(0, 1e5, size=(10, 2, 32, 32))
    out = {}
    for backend in ("pyfftw", "numpy"):
        sim = ibframe.build(box_scene(backend=backend))
        assert sim.solver.fft.backend == backend
        for f in forces:
            sim.solver.step(f)
        out[backend] = sim.solver.velocity().copy()
    np.testing.assert_allclose(out["pyfftw"], out["numpy"], rtol=0,
                               atol=1e-12 * np.abs(out["numpy"]).max())


def test_velocity_is_discretely_divergence_free():
    sim = ibframe.build(box_scene())
    rng = np.random.default_rng(2)
    for _ in range(5):
        sim.solver.step(rng.normal(0, 1e5, size=(2, 32, 32)))
    u = sim.solver.velocity()
    div = sim.solver.divergence()
    # round-off relative to the size of the individual difference terms |u| / h
    assert np.max(np.abs(div)) < 1e-12 * np.max(np.abs(u)) / 1e-6
    assert np.max(np.abs(u)) > 1e-5  # the test is not vacuous (|u| ~ 4e-5 m/s here)


def test_advection_kernel_matches_numpy_reference():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(2, 20, 24))
    f = rng.normal(size=(2, 20, 24))
    out = np.empty_like(u)
    _kernels.advection(u, 0.7, out, f, False, 0.5)
    np.testing.assert_allclose(out, _kernels.advection_reference(u, 0.7), rtol=1e-13, atol=1e-13)
    _kernels.advection(u, 0.7, out, f, True, 0.5)
    np.testing.assert_allclose(out, _kernels.advection_reference(u, 0.7, f, 0.5), rtol=1e-13,
                               atol=1e-13)


def test_skew_symmetric_advection_conserves_energy():
    # sum_i u . S(u) = 0 on a periodic grid (the point of the skew-symmetric form)
    rng = np.random.default_rng(4)
    u = rng.normal(size=(2, 16, 16))
    out = np.empty_like(u)
    _kernels.advection(u, 1.0, out, u, False, 0.0)
    assert abs(np.sum(u * out)) < 1e-12 * np.sum(np.abs(u * out))


def test_stokes_option_drops_advection():
    # a Taylor-Green vortex decays identically with and without advection (its projected
    # advection vanishes), but a random field does not
    rng = np.random.default_rng(5)
    u0 = rng.normal(0, 1e-2, size=(2, 32, 32))
    res = {}
    for adv in (True, False):
        sim = ibframe.build(box_scene(advection=adv))
        sim.solver.initialize(velocity=u0)
        for _ in range(20):
            sim.solver.step()
        res[adv] = sim.solver.velocity().copy()
    assert np.max(np.abs(res[True] - res[False])) > 1e-6


@pytest.mark.parametrize("n", [16, 32])
def test_tether_stability_limit_is_as_measured(n):
    """dt_max = 3.26 sqrt(rho h / kappa) (ibframe validate tether-stability): stable at 0.9x,
    unstable at 1.1x."""
    from validation.cases.tether_stability import tether_run_is_stable
    from solvers.fftns.solver import TETHER_DT_COEFF
    h, k = 50e-6 / n, 1e10
    lim = TETHER_DT_COEFF * math.sqrt(1000.0 * h / k)
    assert tether_run_is_stable(n, 0.9 * lim, k, steps=600)
    assert not tether_run_is_stable(n, 1.1 * lim, k, steps=600)


def test_walls_hold_with_the_expected_displacement():
    from validation.cases.tether_stability import tether_scene
    W, n = 50e-6, 16
    dt = 5e-7
    steps = int(2 * W * W / 1.2e-6 / dt)
    sim = ibframe.build(tether_scene(n, dt, steps, 1e9))
    sim.run(progress=False, output=False)
    reps = sim.structures.reports(sim.solver.t)
    tau_w = 1.2e-3 * 1100.0  # wall shear stress [Pa] held by kappa * displacement
    for r in reps.values():
        assert r["max_displacement_m"] == pytest.approx(tau_w / 1e9, rel=0.02)
        assert r["max_slip_velocity_m_s"] < 1e-9


def test_dt_above_tether_limit_warns():
    from validation.cases.tether_stability import tether_scene
    with pytest.warns(ibframe.errors.IbframeWarning, match="exceeds the estimated explicit-IB limit"):
        sim = ibframe.build(tether_scene(16, 5e-6, 10, 1e10))
    assert len(sim.warnings) == 1


def _channel(**fftns):
    """The channel (8 um by 16 um, h = 1 um) at a wall shear rate of 1100 1/s, 10 steps."""
    return scene_dict("channel", "fftns", name="c", time={"duration": "1e-6 s"},
                      flow={"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s"},
                      fftns=fftns)


@pytest.mark.parametrize("raw,words", [
    (_channel(tether_stiffness="0 N/m^3"), ["fftns.tether_stiffness", "must be > 0"]),
    (_channel(tether_stiffness="-1e9 N/m^3"), ["fftns.tether_stiffness", "must be > 0"]),
    (_channel(wall_gap="1 um"), ["fftns.wall_gap", "too small for the delta kernel 'peskin4'"]),
    (_channel(wall_gap="9 um"), ["fftns.wall_gap", "prime factor 17"]),
    (_channel(collision="trt"), ["fftns.collision", "an LBM option", "[lbm]"]),
    (_channel() | {"lbm": {"tether_stiffness": "1e9 N/m^3"}},
     ["lbm.tether_stiffness", "an FFT-solver option", "[fftns]"]),
    (_channel() | {"domain": {"length": "17 um", "width": "16 um", "h": "1 um"}},
     ["domain.length", "17 grid points", "prime factor 17"]),
])
def test_bad_fftns_input(raw, words):
    with pytest.raises(ibframe.SceneError) as ei:
        ibframe.build(ibframe.load_scene(raw))
    msg = str(ei.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("half,has_f,has_a", [(0, 1, 1), (1, 1, 1), (0, 0, 0), (1, 0, 1)])
def test_spectral_update_matches_numpy_reference(half, has_f, has_a):
    rng = np.random.default_rng(6)
    shp = (2, 12, 7)
    c = lambda: rng.normal(size=shp) + 1j * rng.normal(size=shp)  # noqa: E731
    uh, fh, bh, ah = c(), c(), c(), c()
    sx, sy = rng.normal(size=shp[1:]), rng.normal(size=shp[1:])
    is2 = 1.0 / (sx ** 2 + sy ** 2)
    A, B = rng.uniform(0.5, 1, size=shp[1:]), rng.uniform(-1, 1, size=shp[1:])
    out = np.empty_like(uh)
    _kernels.spectral_update(uh, fh, has_f, 1e-3, bh, ah, has_a, sx, sy, is2, A, B, 0.1, half, out)
    ref = _kernels.spectral_update_reference(uh, fh, has_f, 1e-3, bh, ah, has_a, sx, sy, is2, A, B,
                                             0.1, half)
    np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13)


def test_numpy_fallback_only_without_pyfftw_and_said_once(monkeypatch, caplog):
    import importlib.util

    from solvers.fftns import fft as fftmod
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "pyfftw" else real(name, *a))
    monkeypatch.setattr(fftmod, "_SAID", set())
    with caplog.at_level("WARNING", logger="ibframe.fftns"):
        assert fftmod.resolve_backend("auto") == "numpy"
        assert fftmod.resolve_backend("auto") == "numpy"
    assert sum("pyFFTW is not importable" in r.message for r in caplog.records) == 1
    monkeypatch.setattr(importlib.util, "find_spec", real)
    assert fftmod.resolve_backend("auto") == "pyfftw"
