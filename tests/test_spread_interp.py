"""Tests of the numba stencil / spread / interpolate kernels (ibframe._kernels) against the
plain-numpy references (ibframe._kernels_reference).

Parametrised over the whole delta registry plus kernels a test registers for itself (the
``kernel`` fixture of tests/test_delta.py), and over periodic / non-periodic y.
"""

import math

import numba
import numpy as np
import pytest

from ibframe import _kernels as K
from ibframe import _kernels_reference as R
from ibframe.coupling import IBCoupling
from ibframe.delta import DELTA_KERNELS
from ibframe.errors import SimulationError
from ibframe.grid import IBGrid
from tests.test_delta import EXTRA_KERNELS, kernel, registered, seed  # noqa: F401 (fixture)

PERIODIC = [True, False]
PER_IDS = ["periodic_y", "walls_y"]

H = 0.37
X0 = -0.8
Y0 = 0.25


def _max_first_moment(kernel):
    """max over shifts r0 in [0, 1) of |sum_i (i - r0) phi(i - r0)| (measured)."""
    r0 = np.linspace(0.0, 1.0, 2001)[:-1]
    w = int(math.ceil(kernel.half_width)) + 2
    d = np.arange(-w, w + 2)[:, None] - r0[None, :]
    return float(np.max(np.abs((d * kernel.phi(d)).sum(axis=0))))


def _markers(rng, kernel, n, ny, nx, periodic_y):
    """Random markers; x spans several periods (both signs); y valid for walls."""
    X = np.empty((n, 2))
    X[:, 0] = X0 + H * rng.uniform(-2.0 * nx, 3.0 * nx, n)
    if periodic_y:
        X[:, 1] = Y0 + H * rng.uniform(-1.5 * ny, 2.5 * ny, n)
    else:
        lo = kernel.half_width - 1.0  # valid index range [S/2 - 1, ny - S/2)
        hi = ny - kernel.half_width
        X[:, 1] = Y0 + H * rng.uniform(lo, hi - 1e-9, n)
        assert R.support_rows_ok(X, H, Y0, ny, kernel.support)
    return X


def _spread(X, F, shape, kernel, periodic_y, dtype=np.float64, fn=R.spread):
    out = np.zeros(shape, dtype=dtype)
    fn(X, F, out, H, X0, Y0, kernel, periodic_y)
    return out


def _interp(u, X, kernel, periodic_y, fn=R.interpolate):
    out = np.zeros((X.shape[0], 2))
    fn(u, X, H, X0, Y0, kernel, periodic_y, out)
    return out


# ------------------------------------------------------ numba == numpy reference


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
@pytest.mark.parametrize("ny,nx", [(26, 30), (33, 17), (20, 24)])
def test_spread_matches_reference(kernel, periodic_y, ny, nx):
    rng = np.random.default_rng(1000 + 10 * seed(kernel) + ny)
    X = _markers(rng, kernel, 700, ny, nx, periodic_y)
    F = rng.normal(size=X.shape)
    got = _spread(X, F, (2, ny, nx), kernel, periodic_y)
    ref = _spread(X, F, (2, ny, nx), kernel, periodic_y, fn=R.spread_reference)
    scale = np.max(np.abs(ref))
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_interpolate_matches_reference(kernel, periodic_y):
    ny, nx = 26, 30
    rng = np.random.default_rng(2000 + seed(kernel))
    X = _markers(rng, kernel, 500, ny, nx, periodic_y)
    u = rng.normal(size=(2, ny, nx))
    got = _interp(u, X, kernel, periodic_y)
    ref = _interp(u, X, kernel, periodic_y, fn=R.interpolate_reference)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_float32_grids(kernel):
    ny, nx = 26, 30
    rng = np.random.default_rng(3000 + seed(kernel))
    X = _markers(rng, kernel, 300, ny, nx, True)
    F = rng.normal(size=X.shape)
    got = _spread(X, F, (2, ny, nx), kernel, True, dtype=np.float32)
    assert got.dtype == np.float32
    ref = _spread(X, F, (2, ny, nx), kernel, True, fn=R.spread_reference)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5 * np.max(np.abs(ref)))
    u = rng.normal(size=(2, ny, nx)).astype(np.float32)
    got_u = _interp(u, X, kernel, True)
    ref_u = _interp(u.astype(np.float64), X, kernel, True, fn=R.interpolate_reference)
    np.testing.assert_allclose(got_u, ref_u, rtol=0, atol=1e-12 * np.max(np.abs(ref_u)))


def test_tiny_periodic_grid(kernel):
    """Grids smaller than the stencil: nodes repeat (periodic images add up)."""
    ny, nx = 5, 3  # fewer rows than threads' parts may ask for; nx < support
    rng = np.random.default_rng(4000 + seed(kernel))
    X = _markers(rng, kernel, 50, ny, nx, True)
    F = rng.normal(size=X.shape)
    got = _spread(X, F, (2, ny, nx), kernel, True)
    ref = _spread(X, F, (2, ny, nx), kernel, True, fn=R.spread_reference)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    np.testing.assert_allclose(got.sum(axis=(1, 2)) * H * H, F.sum(axis=0), rtol=1e-12)


# ------------------------------------------------------------- exact identities


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_adjoint(kernel, periodic_y):
    """<S F, u>_grid h^2 == <F, S* u>_markers."""
    ny, nx = 26, 30
    rng = np.random.default_rng(5000 + seed(kernel))
    X = _markers(rng, kernel, 400, ny, nx, periodic_y)
    F = rng.normal(size=X.shape)
    u = rng.normal(size=(2, ny, nx))
    lhs = np.sum(_spread(X, F, u.shape, kernel, periodic_y) * u) * H * H
    rhs = np.sum(F * _interp(u, X, kernel, periodic_y))
    scale = np.sum(np.abs(F))  # |u| ~ 1, weights sum to 1
    assert abs(lhs - rhs) <= 1e-12 * scale


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_total_force_conserved(kernel, periodic_y):
    ny, nx = 26, 30
    rng = np.random.default_rng(6000 + seed(kernel))
    X = _markers(rng, kernel, 600, ny, nx, periodic_y)
    F = rng.normal(size=X.shape)
    out = _spread(X, F, (2, ny, nx), kernel, periodic_y)
    total = out.sum(axis=(1, 2)) * H * H
    np.testing.assert_allclose(total, F.sum(axis=0), rtol=0, atol=1e-12 * np.sum(np.abs(F)))


def test_spread_adds_into_out(kernel):
    ny, nx = 20, 24
    rng = np.random.default_rng(7000 + seed(kernel))
    X = _markers(rng, kernel, 100, ny, nx, True)
    F = rng.normal(size=X.shape)
    base = rng.normal(size=(2, ny, nx))
    out = base.copy()
    R.spread(X, F, out, H, X0, Y0, kernel, True)
    fresh = _spread(X, F, (2, ny, nx), kernel, True)
    np.testing.assert_allclose(out - base, fresh, rtol=0, atol=1e-13 * np.max(np.abs(out)))


def test_x_period_shift_invariance(kernel):
    ny, nx = 20, 24
    rng = np.random.default_rng(8000 + seed(kernel))
    X = _markers(rng, kernel, 100, ny, nx, False)
    F = rng.normal(size=X.shape)
    Xs = X.copy()
    Xs[:, 0] += 3 * nx * H
    a = _spread(X, F, (2, ny, nx), kernel, False)
    b = _spread(Xs, F, (2, ny, nx), kernel, False)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-11 * np.max(np.abs(a)))


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_interpolate_constant_exact(kernel, periodic_y):
    ny, nx = 20, 24
    rng = np.random.default_rng(9000 + seed(kernel))
    X = _markers(rng, kernel, 300, ny, nx, periodic_y)
    u = np.empty((2, ny, nx))
    u[0] = 1.7
    u[1] = -0.3
    U = _interp(u, X, kernel, periodic_y)
    np.testing.assert_allclose(U[:, 0], 1.7, rtol=0, atol=1e-14)
    np.testing.assert_allclose(U[:, 1], -0.3, rtol=0, atol=1e-14)


def test_interpolate_linear(kernel):
    """Linear fields are interpolated exactly iff the first moment vanishes."""
    ny, nx = 20, 24
    rng = np.random.default_rng(9500 + seed(kernel))
    hw = kernel.half_width
    n = 300
    X = np.empty((n, 2))  # keep stencils away from the x seam: no wrap
    X[:, 0] = X0 + H * rng.uniform(hw, nx - hw - 1.0, n)
    X[:, 1] = Y0 + H * rng.uniform(hw - 1.0, ny - hw - 1e-9, n)
    xg = X0 + H * np.arange(nx)
    yg = Y0 + H * np.arange(ny)
    u = np.empty((2, ny, nx))
    u[0] = 0.4 + 2.0 * xg[None, :] - 1.5 * yg[:, None]
    u[1] = -1.0 + 0.5 * xg[None, :] + 3.0 * yg[:, None]
    U = _interp(u, X, kernel, False)
    exact = np.stack([0.4 + 2.0 * X[:, 0] - 1.5 * X[:, 1],
                      -1.0 + 0.5 * X[:, 0] + 3.0 * X[:, 1]], axis=1)
    err = np.max(np.abs(U - exact))
    m1 = _max_first_moment(kernel)  # peskin4, roma3: ~1e-16; cosine4: 0.0211
    if m1 < 1e-13:
        assert err < 1e-12 * np.max(np.abs(exact))
    else:
        # error = h * (m1(rx) du/dx + m1(ry) du/dy) per component
        assert 1e-4 < err <= 1.0001 * m1 * H * max(2.0 + 1.5, 0.5 + 3.0)


# ------------------------------------------------------------------ parallelism


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_spread_thread_count_independent(kernel, periodic_y):
    nmax = numba.config.NUMBA_NUM_THREADS
    if nmax < 2:
        pytest.skip("numba has a single thread")
    ny, nx = 64, 40
    rng = np.random.default_rng(10_000 + seed(kernel))
    X = _markers(rng, kernel, 3000, ny, nx, periodic_y)
    # cluster half the markers on the boundaries of 2, 4 and 8 row parts to provoke any race
    X[:1500, 1] = Y0 + H * (8 * rng.integers(1, 7, 1500) + rng.uniform(-2.5, 0.5, 1500))
    if not periodic_y:
        assert R.support_rows_ok(X, H, Y0, ny, kernel.support)
    F = rng.normal(size=X.shape)
    old = numba.get_num_threads()
    try:
        results = []
        for nt in (1, min(2, nmax), nmax):
            numba.set_num_threads(nt)
            results.append(_spread(X, F, (2, ny, nx), kernel, periodic_y))
    finally:
        numba.set_num_threads(old)
    scale = np.max(np.abs(results[0]))
    for r in results[1:]:
        np.testing.assert_allclose(r, results[0], rtol=0, atol=1e-13 * scale)
    ref = _spread(X, F, (2, ny, nx), kernel, periodic_y, fn=R.spread_reference)
    np.testing.assert_allclose(results[-1], ref, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize("ny", [8, 9, 12, 16, 20, 22, 27, 36, 44])
def test_periodic_seam_heights(ny):
    """Stencils across the periodic y seam, for even, odd and short grid heights, agree with the
    reference."""
    kernel = DELTA_KERNELS["peskin4"]
    nx = 12
    rng = np.random.default_rng(11_000 + ny)
    X = _markers(rng, kernel, 400, ny, nx, True)
    # markers straddling the wrap
    X[:100, 1] = Y0 + H * rng.uniform(ny - 2.5, ny + 0.5, 100)
    F = rng.normal(size=X.shape)
    got = _spread(X, F, (2, ny, nx), kernel, True)
    ref = _spread(X, F, (2, ny, nx), kernel, True, fn=R.spread_reference)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


# ------------------------------------------------------------- misc / helpers


def test_support_rows_ok_limits(kernel):
    ny = 20
    S = kernel.support
    lo, hi = S / 2 - 1.0, ny - S / 2  # valid index range [lo, hi)

    def ok(s):
        X = np.array([[0.0, Y0 + H * s]])
        return R.support_rows_ok(X, H, Y0, ny, S)

    assert ok(lo + 1e-9) and ok(hi - 1e-9) and ok(0.5 * ny)
    assert not ok(lo - 1e-9)
    assert not ok(hi + 1e-9)
    assert R.support_rows_ok(np.empty((0, 2)), H, Y0, ny, S)
    assert not R.support_rows_ok(np.array([[0.0, np.nan]]), H, Y0, ny, S)
    # consistency with the stencil actually used
    s = np.linspace(-3, ny + 3, 2001)
    first = R.stencil_first(s, S)
    for si, fi in zip(s, first):
        assert ok(si) == (fi >= 0 and fi + S - 1 <= ny - 1)


def test_empty_markers_noop(kernel):
    out = np.ones((2, 8, 8))
    R.spread(np.empty((0, 2)), np.empty((0, 2)), out, H, X0, Y0, kernel, True)
    assert np.all(out == 1.0)
    U = np.empty((0, 2))
    R.interpolate(out, np.empty((0, 2)), H, X0, Y0, kernel, True, U)
    assert U.shape == (0, 2)


def test_stencil_rejects_an_empty_grid():
    X = np.zeros((1, 2))
    W, I = K.stencil_buffers(1, 4)
    for ny, nx in [(0, 8), (8, 0)]:
        with pytest.raises(ValueError, match="at least one node"):
            K.stencil_kernel(DELTA_KERNELS["cosine4"])(X, H, X0, Y0, True, nx, ny, W, I)


def test_single_marker_weights():
    """One marker: spread values equal phi(rx) phi(ry) F / h^2 at the right nodes."""
    kernel = DELTA_KERNELS["peskin4"]
    ny, nx = 10, 10
    sx, sy = 4.3, 5.75
    X = np.array([[X0 + H * sx, Y0 + H * sy]])
    F = np.array([[2.0, -1.0]])
    out = _spread(X, F, (2, ny, nx), kernel, False)
    assert np.count_nonzero(out[0]) == 16
    for j in range(ny):
        for i in range(nx):
            w = kernel.phi(np.array(sx - i)) * kernel.phi(np.array(sy - j)) / H**2
            assert math.isclose(out[0, j, i], 2.0 * w, rel_tol=1e-14, abs_tol=1e-300)
            assert math.isclose(out[1, j, i], -1.0 * w, rel_tol=1e-14, abs_tol=1e-300)


def test_stencil_weights_equal_phi(kernel):
    """The compiled stencil's weights (the kernel's ``weights`` inlined, under the stencil's
    fast-math flags) equal phi node by node, at offsets covering integers and halves."""
    S = kernel.support
    s_all = np.concatenate([np.linspace(-4.0, 4.0, 3201),
                            np.random.default_rng(12_000).uniform(-50, 50, 2000)])
    X = np.stack([s_all, s_all[::-1]], axis=1)            # h = 1, node (0, 0) at the origin
    W, I = K.stencil_buffers(len(X), S)
    assert K.stencil_kernel(kernel)(X, 1.0, 0.0, 0.0, True, 1000, 1000, W, I) == -1
    for c in range(2):
        first = R.stencil_first(X[:, c], S)
        ref = kernel.phi(X[:, c, None] - (first[:, None] + np.arange(S)))
        np.testing.assert_allclose(W[c * S:(c + 1) * S].T, ref, rtol=0, atol=2e-15)
        np.testing.assert_array_equal(I[c], first % 1000)


def test_coupling_up_to_the_walls_with_wall_rows(kernel):
    """An IBCoupling built by kernel name on a walled grid with ``kernel.wall_rows`` rows beyond
    each wall (a wall-bounded solver's layout: the wall half a spacing beyond the last node)
    accepts markers anywhere from wall to wall, walls included, and its spread and interpolation
    there equal the references; with one row fewer the marker on the upper wall is rejected (and
    for an even support the one on the lower wall too)."""
    h, nch, nx, n = 0.25, 9, 12, 400                  # h a power of two: the walls are exact

    def grid(rows):                                   # rows beyond each wall (the 7th field)
        return IBGrid(nx, nch + 2 * rows, h, 0.0, (0.5 - rows) * h, False, rows)

    g = grid(kernel.wall_rows)
    lo, hi = g.y_range
    assert (lo, hi) == (0.0, nch * h)
    rng = np.random.default_rng(17_000 + seed(kernel))
    X = np.stack([rng.uniform(0.0, nx * h, n),
                  np.concatenate([[lo, hi], rng.uniform(lo, hi, n - 2)])], axis=1)
    C = IBCoupling(g, kernel.name)
    F = rng.normal(size=X.shape)
    f = C.spread(X, F)
    ref = np.zeros_like(f)
    R.spread_reference(X, F, ref, h, g.x0, g.y0, kernel, False)
    np.testing.assert_allclose(f, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    u = rng.normal(size=f.shape)
    U = C.interpolate(u, X)
    ref_u = np.empty_like(U)
    R.interpolate_reference(u, X, h, g.x0, g.y0, kernel, False, ref_u)
    np.testing.assert_allclose(U, ref_u, rtol=0, atol=1e-12 * np.max(np.abs(u)))
    fewer = IBCoupling(grid(kernel.wall_rows - 1), kernel.name)
    with pytest.raises(SimulationError, match="marker 0: y = 2.25 m is outside"):
        fewer.stencil(X[1:2])
    if kernel.support % 2 == 0:
        with pytest.raises(SimulationError, match="marker 0: y = 0 m is outside"):
            fewer.stencil(X[0:1])
    else:
        fewer.stencil(X[0:1])              # odd support: the lower wall needs one row fewer


def test_row_parts_partition_the_rows_by_load():
    """The spread's row parts (ibframe._kernels._row_parts) cover [0, ny) in order, and hold about
    equal numbers of stencils (here to the sampling and one row's worth), for every grid height
    and part count, with rejected markers not counted."""
    rng = np.random.default_rng(13_000)
    for ny in range(1, 90):
        for nparts in (1, 2, 3, 4, 7, 16):
            n = int(rng.integers(0, 20_000))
            I = np.stack([rng.integers(-1, 5, n), rng.integers(0, ny, n)])
            b = K._row_parts(I, ny, nparts)
            assert b.shape == (nparts + 1,) and b[0] == 0 and b[-1] == ny
            assert np.all(np.diff(b) >= 0)
            ok = I[0] >= 0
            if nparts > 1 and ok.sum() > 5000 and ny >= 4 * nparts:
                counts = np.histogram(I[1, ok], bins=b)[0]
                row = np.bincount(I[1, ok], minlength=ny).max()
                assert counts.max() <= ok.sum() / nparts + row + 0.06 * ok.sum(), (ny, nparts, b)


@pytest.mark.parametrize("periodic_y", PERIODIC, ids=PER_IDS)
def test_spread_bitwise_independent_of_parts(kernel, periodic_y):
    """The row-parallel spread gives the same bits for any number of row parts (each node gets its
    contributions in marker order, on either path), also with the markers crowded onto the part
    boundaries and across the periodic seam, for 1 and all threads; and equals the reference."""
    ny, nx = 40, 33
    rng = np.random.default_rng(16_000 + seed(kernel))
    X = _markers(rng, kernel, 4000, ny, nx, periodic_y)
    edge = rng.integers(1, 8, 2000) * ny // 8          # boundaries of 2, 4 and 8 parts
    X[:2000, 1] = Y0 + H * (edge + rng.uniform(-2.5, 0.5, 2000))
    if periodic_y:
        X[2000:2500, 1] = Y0 + H * rng.uniform(ny - 2.5, ny + 0.5, 500)
    W, I = K.stencil_buffers(len(X), kernel.support)
    if K.stencil_kernel(kernel)(X, H, X0, Y0, periodic_y, nx, ny, W, I) != -1:
        keep = I[0] >= 0
        X = X[keep]
        W, I = K.stencil_buffers(len(X), kernel.support)
        assert K.stencil_kernel(kernel)(X, H, X0, Y0, periodic_y, nx, ny, W, I) == -1
    F = rng.normal(size=X.shape)
    old = numba.get_num_threads()
    outs = []
    try:
        for nt in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(nt)
            for nparts in (1, 2, 3, 4, 8, 13, ny, 5 * ny):
                out = rng.normal(size=(2, ny, nx))          # garbage: must be overwritten
                K.spread_stencil(W, I, F, out, 1 / H ** 2, kernel.support, False, nparts)
                outs.append(out)
    finally:
        numba.set_num_threads(old)
    for o in outs[1:]:
        assert np.array_equal(o, outs[0])
    ref = _spread(X, F, (2, ny, nx), kernel, periodic_y, fn=R.spread_reference)
    np.testing.assert_allclose(outs[0], ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))


def test_stencil_rejects_exactly_the_invalid_markers(kernel):
    """The stencil pass flags non-finite markers and (walls) stencils leaving [0, ny), returns the
    first one, and the spread / interpolation skip exactly those."""
    ny, nx = 20, 24
    rng = np.random.default_rng(14_000 + seed(kernel))
    X = _markers(rng, kernel, 200, ny, nx, False)
    bad = [17, 40, 41, 150]
    X[17, 1] = Y0 - 3 * H
    X[40, 0] = np.nan
    X[41, 1] = np.inf
    X[150, 1] = Y0 + (ny + 0.5) * H
    W, I = K.stencil_buffers(len(X), kernel.support)
    first = K.stencil_kernel(kernel)(X, H, X0, Y0, False, nx, ny, W, I)
    assert first == 17
    assert sorted(np.flatnonzero(I[0] < 0)) == bad
    good = np.setdiff1d(np.arange(len(X)), bad)
    assert np.all([R.support_rows_ok(X[k:k + 1], H, Y0, ny, kernel.support) for k in good])
    F = rng.normal(size=X.shape)
    out = np.zeros((2, ny, nx))
    K.spread_stencil(W, I, F, out, 1 / H ** 2, kernel.support, False, 2)
    ref = _spread(X[good], F[good], (2, ny, nx), kernel, False, fn=R.spread_reference)
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    u = rng.normal(size=(2, ny, nx))
    U = np.full(X.shape, np.nan)
    K.interpolate_stencil(W, I, u, kernel.support, U)
    assert np.all(U[bad] == 0.0)
    np.testing.assert_allclose(U[good],
                               _interp(u, X[good], kernel, False, fn=R.interpolate_reference),
                               rtol=0, atol=1e-12 * np.max(np.abs(u)))
    # periodic y: only the non-finite ones
    first = K.stencil_kernel(kernel)(X, H, X0, Y0, True, nx, ny, W, I)
    assert first == 40 and sorted(np.flatnonzero(I[0] < 0)) == [40, 41]


def test_advance_markers_matches_numpy():
    rng = np.random.default_rng(16_000)
    Lx = 3.7
    X = rng.uniform(-0.5, Lx + 0.5, (1000, 2))
    U = rng.normal(size=X.shape)
    X[0] = [Lx - 1e-17, 0.0]
    U[0] = 0.0
    out = np.empty_like(X)
    K.advance_markers(X, U, 0.3, Lx, out)
    exp = X + 0.3 * U
    exp[:, 0] = np.mod(exp[:, 0], Lx)
    np.testing.assert_allclose(out, exp, rtol=0, atol=1e-15)
    assert np.all((out[:, 0] >= 0) & (out[:, 0] < Lx))
