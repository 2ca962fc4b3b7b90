"""The FFT solver's staggered (MAC) grid: its kernels against numpy references and analytic
derivatives, its exact projection, the per-component IB coupling, and the flow it solves."""
import math

import numpy as np
import pytest

import ibframe
from ibframe.coupling import IBCoupling
from ibframe.grid import IBGrid
from solvers.fftns import _kernels
from tests.scenes import make_scene


def box_scene(n=32, grid="mac", advection=True, dt="2e-7 s", L=None):
    """Fluid at rest in a periodic box of n nodes a side (L um, default n um: h = 1 um), 1.2 cP,
    1 g/cm^3, 50 steps of 2e-7 s."""
    L = n if L is None else L
    return make_scene("periodic", "fftns", flow=None,
                      domain={"length": f"{L} um", "width": f"{L} um", "h": f"{L / n!r} um"},
                      time={"dt": dt, "duration": "1e-5 s"},
                      fftns={"advection": advection, "grid": grid})


def test_mac_advection_kernel_matches_numpy_reference():
    rng = np.random.default_rng(3)
    u = rng.normal(size=(2, 20, 24))
    f = rng.normal(size=(2, 20, 24))
    out = np.empty_like(u)
    _kernels.advection_mac(u, 0.7, out, f, False, 0.5)
    np.testing.assert_allclose(out, _kernels.advection_mac_reference(u, 0.7), rtol=1e-13,
                               atol=1e-13)
    _kernels.advection_mac(u, 0.7, out, f, True, 0.5)
    np.testing.assert_allclose(out, _kernels.advection_mac_reference(u, 0.7, f, 0.5),
                               rtol=1e-13, atol=1e-13)


def _faces(n):
    """The x-face and y-face coordinates of an n x n grid on [0, 2 pi)^2."""
    h = 2 * np.pi / n
    i = np.arange(n)
    xc = (i + 0.5) * h
    xf = i * h
    return h, np.meshgrid(xf, xc), np.meshgrid(xc, xf)       # (X, Y) of u_x's and u_y's nodes


@pytest.mark.parametrize("n", [16])
def test_mac_advection_is_second_order(n):
    """u = (sin x cos y, -cos x sin y) (divergence-free): (u . grad) u = (sin 2x, sin 2y) / 2
    exactly; the MAC skew-symmetric term converges to it at second order (observed >= 1.9)."""
    errs = []
    for m in (n, 2 * n, 4 * n):
        h, (Xx, Yx), (Xy, Yy) = _faces(m)
        u = np.stack([np.sin(Xx) * np.cos(Yx), -np.cos(Xy) * np.sin(Yy)])
        out = np.empty_like(u)
        _kernels.advection_mac(u, h, out, u, False, 0.0)
        exact = np.stack([0.5 * np.sin(2 * Xx), 0.5 * np.sin(2 * Yy)])
        errs.append(np.abs(out - exact).max())
    orders = [math.log2(errs[k] / errs[k + 1]) for k in range(2)]
    assert min(orders) > 1.9, (errs, orders)


def test_spectral_update_with_complex_differences_matches_reference():
    rng = np.random.default_rng(6)
    shp = (2, 12, 7)
    c = lambda *s: rng.normal(size=s) + 1j * rng.normal(size=s)  # noqa: E731
    uh, fh, bh, ah = c(*shp), c(*shp), c(*shp), c(*shp)
    sx, sy = c(*shp[1:]), c(*shp[1:])
    is2 = 1.0 / (np.abs(sx) ** 2 + np.abs(sy) ** 2)
    A, B = rng.uniform(0.5, 1, size=shp[1:]), rng.uniform(-1, 1, size=shp[1:])
    for half in (0, 1):
        out = np.empty_like(uh)
        _kernels.spectral_update(uh, fh, 1, 1e-3, bh, ah, 1, sx, sy, is2, A, B, 0.1, half, out)
        ref = _kernels.spectral_update_reference(uh, fh, 1, 1e-3, bh, ah, 1, sx, sy, is2, A, B,
                                                 0.1, half)
        np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13)
    # with the complex symbol the projection is orthogonal: d . P g = 0
    out = np.empty_like(uh)
    _kernels.spectral_update(uh, fh, 0, 0.0, bh, ah, 0, sx, sy, is2, A, np.zeros_like(B), 1.0, 0,
                             out)
    assert np.abs(sx * out[0] + sy * out[1]).max() < 1e-12 * np.abs(out).max()


def test_mac_velocity_has_no_divergent_mode_left():
    """After random forcing, the compact divergence vanishes on every mode (round-off), the
    checkerboard included -- the collocated grid's D0 projection leaves it divergent under the
    compact divergence."""
    rng = np.random.default_rng(2)
    forces = rng.normal(0, 1e5, size=(5, 2, 32, 32))
    divs = {}
    for grid in ("mac", "collocated"):
        sim = ibframe.build(box_scene(grid=grid))
        assert sim.solver.staggered == (grid == "mac")
        for f in forces:
            sim.solver.step(f)
        u, h = sim.solver.velocity(), 1e-6
        compact = ((np.roll(u[0], -1, 1) - u[0]) + (np.roll(u[1], -1, 0) - u[1])) / h
        divs[grid] = np.abs(compact).max() / (np.abs(u).max() / h)
        if grid == "mac":
            np.testing.assert_allclose(sim.solver.divergence(), compact, rtol=0, atol=1e-30)
    assert divs["mac"] < 1e-12
    assert divs["collocated"] > 1e-3        # D0-free is not compact-free: the test can fail


def test_mac_taylor_green_decays_at_second_order():
    """A Taylor-Green vortex (Navier-Stokes) on the MAC grid: the cell-centred velocity after
    1e-5 s against u0 exp(-2 nu k^2 t), k = 2 pi / L, at 16 and 32 nodes; observed order > 1.8
    (measured 1.95, 1.98 to 64). The error, 2.6e-3 of u0 at 32 (collocated: 1.2e-3), is mostly
    the two averages between centres and faces (initial condition, output): k^2 h^2 / 8 each."""
    errs = []
    for n in (16, 32):
        sc = box_scene(n=n, L=32, dt="1e-7 s")
        sim = ibframe.build(sc)
        g = sim.solver.ib_grid
        L, U0 = 32e-6, 1e-2
        k = 2 * np.pi / L
        X, Y = np.meshgrid(g.x, g.y)
        u0 = np.stack([U0 * np.sin(k * X) * np.cos(k * Y), -U0 * np.cos(k * X) * np.sin(k * Y)])
        sim.solver.initialize(velocity=u0)
        for _ in range(100):
            sim.solver.step()
        nu = 1.2e-3 / 1000.0
        exact = u0 * math.exp(-2 * nu * k * k * sim.solver.t)
        u = sim.solver.fields()["velocity"]
        errs.append(np.abs(u - exact).max() / U0)
    order = math.log2(errs[0] / errs[1])
    assert order > 1.8, (errs, order)
    assert errs[1] < 3e-3


def _staggered_coupling(delta="peskin4", n=24, h=0.5e-6):
    grid = IBGrid(nx=n, ny=n, h=h, x0=0.5 * h, y0=0.5 * h, periodic_y=True)
    return grid, IBCoupling(grid, delta, staggered=True)


@pytest.mark.parametrize("delta", ["peskin4", "cosine4"])
def test_staggered_spread_and_interpolate_are_adjoint(delta):
    """sum_ij f . u h^2 = sum_k F_k . U_k per component on the two face grids."""
    grid, C = _staggered_coupling(delta)
    rng = np.random.default_rng(7)
    X = rng.uniform(0, grid.nx * grid.h, size=(40, 2))
    F = rng.normal(size=(40, 2))
    u = rng.normal(size=(2, grid.ny, grid.nx))
    f = C.spread(X, F).copy()
    U = C.interpolate(u, X)
    lhs = np.sum(f * u) * grid.h ** 2
    assert lhs == pytest.approx(np.sum(F * U), rel=1e-12)


def test_staggered_interpolation_reads_each_component_on_its_faces():
    """Peskin's 4-point kernel interpolates a linear field exactly: u_x = a + b x + c y given at
    the x-faces (x = i h, y = (j + 1/2) h) and u_y likewise at the y-faces give the exact values
    at markers away from the seams; read at the cell centres instead they would be off by b h / 2."""
    grid, C = _staggered_coupling("peskin4")
    h = grid.h
    i = np.arange(grid.nx)
    xc, xf = (i + 0.5) * h, i * h
    a, b, c = 1.0, 3e5, -2e5
    Xx, Yx = np.meshgrid(xf, xc)
    Xy, Yy = np.meshgrid(xc, xf)
    u = np.stack([a + b * Xx + c * Yx, -a + c * Xy + b * Yy])
    rng = np.random.default_rng(8)
    X = rng.uniform(8 * h, (grid.nx - 8) * h, size=(30, 2))
    U = C.interpolate(u, X)
    np.testing.assert_allclose(U[:, 0], a + b * X[:, 0] + c * X[:, 1], rtol=1e-12)
    np.testing.assert_allclose(U[:, 1], -a + c * X[:, 0] + b * X[:, 1], rtol=1e-12)


@pytest.mark.parametrize("delta", ["peskin4", "cosine4", "roma3"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_staggered_kernels_match_the_numpy_reference_and_two_collocated_calls(delta, dtype):
    """spread_stencil_staggered and interpolate_stencil_staggered (one pass, each component
    with its own faces' stencils) against the plain-numpy references (1e-12), and bitwise
    against two calls of the collocated kernels, one per face grid, each component kept from
    its own -- for markers anywhere, the periodic seams included, and any number of parts."""
    from ibframe import _kernels as K
    from ibframe import _kernels_reference as R
    from ibframe.delta import get_delta
    grid, C = _staggered_coupling(delta, n=20)
    kern = get_delta(delta)
    h = grid.h
    rng = np.random.default_rng(9)
    X = rng.uniform(0, grid.nx * h, size=(300, 2))
    X[:20, 0] = rng.uniform(-0.5, 0.5, 20) * h          # across the x seam
    X[20:40, 1] = rng.uniform(-0.5, 0.5, 20) * h + grid.ny * h * (rng.random(20) < 0.5)
    X %= grid.nx * h
    F = rng.normal(size=X.shape)
    st = C.stencil(X)
    ref = np.zeros((2, grid.ny, grid.nx), dtype=dtype)
    R.spread_staggered_reference(X, F, ref, h, grid.x0, grid.y0, kern)
    two = np.zeros_like(ref)
    for c, s in enumerate((st.x, st.y)):
        one = np.zeros_like(ref)
        K.spread_stencil(s.W, s.I, F, one, 1 / h ** 2, kern.support, False, 1)
        two[c] = one[c]
    for parts in (1, 2, 3):
        got = np.full_like(ref, np.nan)
        K.spread_stencil_staggered(st.x.W, st.x.I, st.y.W, st.y.I, F, got, 1 / h ** 2,
                                   kern.support, False, parts)
        np.testing.assert_array_equal(got, two)
    tol = 1e-12 if dtype == np.float64 else 1e-6
    np.testing.assert_allclose(two, ref, rtol=0, atol=tol * np.abs(ref).max())
    u = rng.normal(size=(2, grid.ny, grid.nx)).astype(dtype)
    got = np.empty_like(F)
    K.interpolate_stencil_staggered(st.x.W, st.x.I, st.y.W, st.y.I, u, kern.support, got)
    two = np.empty_like(F)
    tmp = np.empty_like(F)
    K.interpolate_stencil(st.x.W, st.x.I, u, kern.support, tmp)
    two[:, 0] = tmp[:, 0]
    K.interpolate_stencil(st.y.W, st.y.I, u, kern.support, tmp)
    two[:, 1] = tmp[:, 1]
    np.testing.assert_array_equal(got, two)
    ref = np.empty_like(F)
    R.interpolate_staggered_reference(u, X, h, grid.x0, grid.y0, kern, ref)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())
