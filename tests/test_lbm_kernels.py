"""The fused AA kernels (numba) against the plain-numpy two-array reference.

Small grids only; the cost is the one-time numba compilation (cached on disk afterwards).
"""
import numba
import numpy as np
import pytest

from solvers.lbm import _kernels as K

RNG_SEED = 12345
UB, UT = 0.03, -0.02          # moving walls (lattice units)
GX, GY = 1.0e-4, -2.0e-5      # uniform body force
TAU = 0.8


def omegas(collision):
    wp = 1.0 / TAU
    if collision == "bgk":
        return wp, wp
    tau_m = 0.5 + (3.0 / 16.0) / (TAU - 0.5)     # TRT, magic parameter 3/16
    return wp, 1.0 / tau_m


def random_state(ny, nx, rng):
    rho = 1.0 + 0.05 * rng.standard_normal((ny, nx))
    v = 0.05 * rng.standard_normal((2, ny, nx))
    noise = 0.01 * rng.standard_normal((9, ny, nx)) * K.W[:, None, None]
    return K.reference_equilibrium(rho, v) + noise


def padded(fs, dtype=np.float64):
    """(9, ny, padded_nx(nx)) copy with NaN in the padding columns (must stay untouched)."""
    ny, nx = fs.shape[1:]
    f = np.full((9, ny, K.padded_nx(nx)), np.nan, dtype=dtype)
    f[:, :, :nx] = fs
    return f


FS = 0.25   # force scale passed to the kernels
VS = 4.0    # velocity scale


def aa_step(f, parity, force, has_force, wp, wm, walls, ub, ut, nx, goff, write_macro=1,
            gx=GX, gy=GY):
    dt = f.dtype
    ny = f.shape[1]
    if write_macro:
        rho = np.full((ny, nx), np.nan, dt)
        vel = np.full((2, ny + 2 * goff, nx), np.nan, dt)
    else:
        rho = np.full((1, 1), np.nan, dt)
        vel = np.full((2, 1, 1), np.nan, dt)
    # the force goes in scaled by 1/FS and the kernel multiplies by FS; the velocity comes out
    # times VS (the unit conversions the solver folds into the kernels; powers of 2: exact)
    fl = (force / FS).astype(dt) if has_force else np.full((2, 1, 1), np.nan, dt)  # dummy
    kern = K.aa_even if parity == 0 else K.aa_odd
    kern(f, fl, has_force, gx, gy, wp, wm, walls, ub, ut, rho, vel, write_macro, nx, goff, FS, VS)
    return parity ^ 1, rho, vel / VS


def test_lattice_constants():
    assert K.E.shape == (9, 2) and K.W.shape == (9,)
    for i in range(1, 9):
        assert K.OPP[i] == ((i + 3) % 8) + 1
        assert np.array_equal(K.E[K.OPP[i]], -K.E[i])
    assert K.OPP[0] == 0
    assert np.array_equal(K.E[:, 0], K.EX) and np.array_equal(K.E[:, 1], K.EY)
    assert abs(K.W.sum() - 1.0) < 1e-15
    second = np.einsum("i,ia,ib->ab", K.W, K.E, K.E)
    assert np.allclose(second, np.eye(2) / 3.0, atol=1e-15)
    # seed ordering: 1 = E, 2 = NE, 3 = N, 4 = NW, ..., 8 = SE
    assert K.E[1].tolist() == [1, 0] and K.E[2].tolist() == [1, 1] and K.E[8].tolist() == [1, -1]


@pytest.mark.parametrize("nx", [1, 2, 7, 64, 500, 1024])
def test_padded_nx(nx):
    p = K.padded_nx(nx)
    assert p >= nx and p % 8 == 0 and p % 64 != 0
    assert p - nx < 16


def test_reference_bgk_limit():
    """TRT with omega_m == omega_p is BGK with the Guo source (seed eq. 11)."""
    rng = np.random.default_rng(RNG_SEED)
    fs = random_state(5, 6, rng)
    force = 1e-3 * rng.standard_normal((2, 5, 6))
    w = 1.0 / TAU
    got = K.reference_collide(fs, w, w, GX, GY, force, 0)
    F = force + np.array([GX, GY])[:, None, None]
    rho, v = K.reference_moments(fs, GX, GY, force, 0)
    feq = K.reference_equilibrium(rho, v)
    e = K.E.astype(float)
    ev = np.einsum("ia,ajk->ijk", e, v)
    eF = np.einsum("ia,ajk->ijk", e, F)
    vF = (v * F).sum(axis=0)
    S = K.W[:, None, None] * (3 * eF + 9 * ev * eF - 3 * vF)
    bgk = fs - w * (fs - feq) + (1 - 0.5 * w) * S
    assert np.max(np.abs(got - bgk)) < 1e-15
    # Guo velocity: v = (sum e f + F/2) / rho
    assert np.allclose(rho * v, np.einsum("ia,ijk->ajk", e, fs) + 0.5 * F, atol=1e-15)


CASES = [(walls, coll, ff) for walls in (0, 1) for coll in ("bgk", "trt")
         for ff in ("field", "uniform")]


@pytest.mark.parametrize("walls,collision,forcing", CASES)
@pytest.mark.parametrize("shape", [(6, 9), (5, 2)])
def test_aa_matches_reference(walls, collision, forcing, shape):
    ny, nx = shape
    rng = np.random.default_rng(RNG_SEED)
    goff = 2 if walls else 0
    ub, ut = (UB, UT) if walls else (0.0, 0.0)
    wp, wm = omegas(collision)
    fs = random_state(ny, nx, rng)
    has_force = 1 if forcing == "field" else 0
    force = 1e-3 * rng.standard_normal((2, ny + 2 * goff, nx)) if has_force else None
    f = padded(fs)
    ref = fs.copy()
    parity = 0
    for _ in range(5):
        r_rho, r_v = K.reference_moments(ref, GX, GY, force, goff)
        parity, rho, vel = aa_step(f, parity, force, has_force, wp, wm, walls, ub, ut, nx, goff)
        ref = K.reference_step(ref, wp, wm, GX, GY, force, goff, walls, ub, ut)
        # populations (standard layout, any parity)
        st = K.to_standard(f, parity, walls, ub, ut, nx)
        assert st.shape == (9, ny, nx)
        assert np.max(np.abs(st - ref)) <= 1e-12 * np.max(np.abs(ref))
        # moments written by the kernel: those at the start of the step
        assert np.max(np.abs(rho - r_rho)) <= 1e-12
        assert np.max(np.abs(vel[:, goff:goff + ny] - r_v)) <= 1e-12
        # moments() of the current state
        m_rho = np.empty((ny, nx))
        m_vel = np.zeros((2, ny + 2 * goff, nx))
        K.moments(f, parity, walls, ub, ut, force / FS if has_force else np.zeros((2, 1, 1)),
                  has_force, GX, GY, m_rho, m_vel, nx, goff, FS, VS)
        m_vel /= VS
        c_rho, c_v = K.reference_moments(ref, GX, GY, force, goff)
        assert np.max(np.abs(m_rho - c_rho)) <= 1e-12
        assert np.max(np.abs(m_vel[:, goff:goff + ny] - c_v)) <= 1e-12
    assert np.all(np.isnan(f[:, :, nx:])), "padding columns were written"


@pytest.mark.parametrize("walls", [0, 1])
def test_bench_mode_dummies(walls):
    """has_force = 0 / write_macro = 0: the (NaN-filled) dummies are neither read nor written,
    and the populations equal those of the write_macro = 1 run."""
    ny, nx = 7, 10
    rng = np.random.default_rng(RNG_SEED + 1)
    goff = 2 if walls else 0
    fs = random_state(ny, nx, rng)
    fa, fb = padded(fs), padded(fs)
    wp, wm = omegas("trt")
    pa = pb = 0
    for _ in range(4):
        pa, rho, vel = aa_step(fa, pa, None, 0, wp, wm, walls, UB, UT, nx, goff, write_macro=0)
        assert np.all(np.isnan(rho)) and np.all(np.isnan(vel))
        pb, _, _ = aa_step(fb, pb, None, 0, wp, wm, walls, UB, UT, nx, goff, write_macro=1)
    assert np.array_equal(fa[:, :, :nx], fb[:, :, :nx])
    assert np.all(np.isfinite(fa[:, :, :nx]))


@pytest.mark.parametrize("walls", [0, 1])
@pytest.mark.parametrize("has_force", [0, 1])
def test_mass_conservation(walls, has_force):
    ny, nx = 12, 16
    rng = np.random.default_rng(RNG_SEED + 2)
    goff = 2 if walls else 0
    fs = random_state(ny, nx, rng)
    force = 1e-3 * rng.standard_normal((2, ny + 2 * goff, nx)) if has_force else None
    f = padded(fs)
    m0 = K.total_mass(f, nx)
    assert abs(m0 - fs.sum()) < 1e-12
    wp, wm = omegas("trt")
    parity = 0
    for _ in range(41):
        parity, _, _ = aa_step(f, parity, force, has_force, wp, wm, walls, UB, UT, nx, goff)
        assert abs(K.total_mass(f, nx) - m0) <= 1e-13 * m0
    assert parity == 1   # an odd number of steps: the mass is also exact in the swapped layout


@pytest.mark.parametrize("walls", [0, 1])
def test_float32_agrees_with_float64(walls):
    ny, nx = 8, 12
    rng = np.random.default_rng(RNG_SEED + 3)
    goff = 2 if walls else 0
    fs = random_state(ny, nx, rng)
    force = 1e-3 * rng.standard_normal((2, ny + 2 * goff, nx))
    wp, wm = omegas("trt")
    out = {}
    for dt in (np.float64, np.float32):
        f = padded(fs, dt)
        fl = force.astype(dt)
        parity = 0
        for _ in range(6):    # an even number of steps: f ends in standard layout
            parity, rho, vel = aa_step(f, parity, fl, 1, wp, wm, walls, UB, UT, nx, goff)
        assert f.dtype == dt and rho.dtype == dt and vel.dtype == dt
        out[dt] = (f[:, :, :nx].astype(np.float64), rho.astype(np.float64),
                   vel[:, goff:goff + ny].astype(np.float64))
        out[str(dt) + "mass"] = K.total_mass(f, nx)
    for a, b in zip(out[np.float32], out[np.float64]):
        assert np.max(np.abs(a - b)) <= 1e-5 * max(np.max(np.abs(b)), 1e-2)
    m64 = out[str(np.float64) + "mass"]
    assert abs(out[str(np.float32) + "mass"] - m64) <= 1e-6 * m64


@pytest.fixture
def single_thread():
    """The long runs on tiny grids use one thread: with two threads every kernel launch has to
    wait for both, which on a loaded 2-core machine costs milliseconds per launch."""
    old = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(old)


def _run_channel(ny, nx, wp, wm, gx, ub, ut, steps):
    f = np.zeros((9, ny, K.padded_nx(nx)))
    f[:, :, :nx] = K.W[:, None, None]
    parity = 0
    for _ in range(steps):
        parity, rho, vel = aa_step(f, parity, None, 0, wp, wm, 1, ub, ut, nx, 2, gx=gx, gy=0.0)
    return rho, vel[:, 2:2 + ny]


def test_couette_profile(single_thread):
    """Halfway bounce-back with moving walls: the linear Couette profile (walls at y = 0, ny)."""
    ny, nx, U = 8, 4, 0.01
    rho, v = _run_channel(ny, nx, 1.0, 1.0, 0.0, 0.0, U, 1500)
    y = np.arange(ny) + 0.5
    assert np.max(np.abs(v[0] - U * y[:, None] / ny)) < 1e-9 * U
    assert np.max(np.abs(v[1])) < 1e-12
    assert np.max(np.abs(rho - 1.0)) < 1e-12


def test_poiseuille_trt_magic_exact(single_thread):
    """TRT with Lambda = 3/16, halfway bounce-back and Guo forcing: exact parabolic profile."""
    ny, nx, g = 8, 4, 1e-6
    wp, wm = omegas("trt")
    rho, v = _run_channel(ny, nx, wp, wm, g, 0.0, 0.0, 2500)
    nu = (TAU - 0.5) / 3.0
    y = np.arange(ny) + 0.5
    exact = g / (2 * nu) * y * (ny - y)
    assert np.max(np.abs(v[0] - exact[:, None])) < 1e-9 * exact.max()


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_guard_stats_match_numpy(dtype):
    """The guard's one-pass reductions (solvers.lbm._kernels.guard_stats, compiled without
    fast-math) against numpy: the count of non-finite nodes (NaN and inf in rho or either
    velocity component, ghost rows ignored), and max |rho - 1| and max |v|^2 over the others."""
    tol = 1e-12 if dtype == np.float64 else 1e-6   # float32 data: the squares may round
    rng = np.random.default_rng(21)
    ny, nx, goff = 37, 23, 2
    rho = (1 + 0.01 * rng.standard_normal((ny, nx))).astype(dtype)
    vel = (0.05 * rng.standard_normal((2, ny + 2 * goff, nx))).astype(dtype)
    vel[:, :goff] = np.nan                       # ghost rows: not looked at
    vel[:, ny + goff:] = np.inf
    assert K.guard_stats(rho, vel, goff) == pytest.approx(
        (0, np.max(np.abs(rho.astype(float) - 1)),
         np.max(vel[0, goff:ny + goff].astype(float) ** 2 + vel[1, goff:ny + goff].astype(float) ** 2)),
        rel=tol)
    rho[3, 4] = np.nan
    vel[0, goff + 5, 6] = np.inf
    vel[1, goff + 5, 6] = -np.inf                # same node: counted once
    vel[1, goff + 9, 1] = np.nan
    v = vel[:, goff:ny + goff].astype(float)
    ok = np.isfinite(rho) & np.isfinite(v[0]) & np.isfinite(v[1])
    bad, dev, u2 = K.guard_stats(rho, vel, goff)
    assert bad == int((~ok).sum()) == 3
    assert dev == pytest.approx(np.max(np.abs(rho[ok].astype(float) - 1)), rel=tol)
    assert u2 == pytest.approx(np.max((v[0] ** 2 + v[1] ** 2)[ok]), rel=tol)


_FRESH_OR_CACHED = """
import sys, warnings
import numpy as np
sys.path.insert(0, {root!r})
warnings.simplefilter("ignore")
from ibframe.scene import load_scene
from ibframe.simulation import build
sim = build(load_scene({{
    "name": "det", "solver": "lbm", "domain": {{"length": "12 um", "width": "10 um", "h": "0.5 um"}},
    "fluid": {{"viscosity": "1.2 cP"}},
    "flow": {{"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s"}},
    "time": {{"dt": "1e-7 s", "duration": "1e-6 s"}}, "machine": {{"threads": 1}},
    "lbm": {{"collision": "trt"}},
    "cells": [{{"kind": "rbc", "preset": "reduced", "center": ["6 um", "5 um"], "angle_deg": 20}}]}}))
sim.model.step(7)
np.save({out!r}, np.concatenate([np.asarray(sim.solver.velocity()).ravel(), sim.structures.X.ravel()]))
"""


def test_kernels_compiled_here_and_loaded_from_the_cache_agree_bit_for_bit(tmp_path):
    """A run in a process that compiles the kernels (an empty NUMBA_CACHE_DIR) and the same run
    in a process that loads them from that cache give the same velocity and markers, bit for
    bit: a resumed ensemble member on another worker depends on it. With the LLVM flag
    'reassoc' in the LBM kernels they differed in the last bit (module docstring)."""
    import os
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    outs = []
    for i in range(2):
        out = str(tmp_path / f"run{i}.npy")
        r = subprocess.run([sys.executable, "-c", _FRESH_OR_CACHED.format(root=root, out=out)],
                           env=env, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        outs.append(np.load(out))
    assert any((tmp_path / "cache").rglob("*.nbi"))      # the second run had a cache to load
    assert np.array_equal(outs[0], outs[1])


def test_each_test_process_keeps_its_own_kernel_cache():
    """The suite's workers do not share numba's cache (tests/conftest.py: two processes that
    compile different signatures of one kernel at once can leave an index that points at the
    other's code): this process's NUMBA_CACHE_DIR is the suite's base folder and its xdist
    worker id (not nested under the controller's), and numba's locator puts a kernel's cache
    files under it, not beside the source."""
    import os
    worker = os.environ.get("PYTEST_XDIST_WORKER", "main")
    d = os.environ["NUMBA_CACHE_DIR"]
    assert d == os.path.join(os.environ["IBFRAME_TEST_NUMBA_BASE"], worker)
    assert numba.config.CACHE_DIR == d
    where = K.guard_stats._cache._cache_path             # the folder numba's locator chose
    assert os.path.commonpath([where, d]) == d
