"""The LBM solver through the FluidSolver contract: exact invariants and analytic flows."""
import numpy as np
import pytest

import ibframe
from ibframe.coupling import IBCoupling
from ibframe.delta import DELTA_KERNELS
from tests.scenes import make_scene


def channel_scene(kind="channel", **sections):
    """The channel of tests.scenes (8 um by 16 um, walls, h = 1 um, dt = 1e-7 s, tau = 0.86, at
    rest), or its Couette flow (kind = "couette"), at rho = 1 g/cm^3."""
    return make_scene(kind, name="channel", fluid={"density": "1 g/cm^3"}, **sections)


@pytest.mark.parametrize("collision", ["bgk", "trt"])
def test_uniform_body_force_gives_F_t_over_rho_exactly(collision):
    sim = ibframe.build(make_scene("periodic", lbm={"collision": collision}))
    F = np.array([2e4, -1e4])
    rho = 1000.0
    # "exactly" = to the round-off of the populations (~1e-16 of order-one numbers), which in
    # velocity units is ~1e-16 * h / dt; 1e-14 * h / dt (= 1e-13 m/s here) is the tolerance
    atol = 1e-14 * 1e-6 / 1e-7
    for n in range(1, 41):
        sim.solver.step(None, want_velocity=True)
        # velocity the coupling sees: the Guo velocity of the step, at its start time t^{n-1}
        v = sim.solver.velocity()
        assert sim.solver.velocity_time == pytest.approx((n - 1) * 1e-7, rel=1e-12, abs=1e-20)
        for c in range(2):
            np.testing.assert_allclose(v[c], F[c] * sim.solver.velocity_time / rho, rtol=1e-12,
                                       atol=atol)
    u = sim.solver.fields()["velocity"]
    t = sim.solver.t
    for c in range(2):
        np.testing.assert_allclose(u[c], F[c] * t / rho, rtol=1e-12, atol=atol)


def test_uniform_ib_force_field_gives_F_t_over_rho_exactly():
    sim = ibframe.build(make_scene("periodic", flow={"body_force": ["0 N/m^3", "0 N/m^3"]}))
    g = sim.solver.ib_grid
    force = g.zeros()
    force[0] = 3e4
    sim.solver.initialize(force=force)
    for _ in range(25):
        sim.solver.step(force)
    u = sim.solver.fields()["velocity"]
    np.testing.assert_allclose(u[0], 3e4 * sim.solver.t / 1000.0, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(u[1], 0.0, atol=1e-13)  # round-off of populations, see above


@pytest.mark.parametrize("periodic", [True, False])
def test_mass_conserved_to_round_off(periodic):
    if periodic:
        scene = make_scene("periodic")
    else:
        scene = channel_scene("couette", flow={"top_wall_velocity": "2 mm/s",
                                               "bottom_wall_velocity": "-1 mm/s"})
    sim = ibframe.build(scene)
    g = sim.solver.ib_grid
    rng = np.random.default_rng(1)
    m0 = sim.solver.total_mass()
    for _ in range(101):  # odd count: ends in the AA "odd" layout
        sim.solver.step(rng.normal(0.0, 1e5, size=(2, g.ny, g.nx)), want_velocity=False)
    m1 = sim.solver.total_mass()
    assert abs(m1 - m0) / m0 < 1e-13
    assert abs(sim.solver.fields()["density"].sum() * g.h ** 2 - m1) / m1 < 1e-12


@pytest.mark.parametrize("delta", sorted(DELTA_KERNELS))
def test_ghost_rows_give_wall_velocity_at_the_wall(delta):
    scene = channel_scene("couette", flow={"top_wall_velocity": "3 mm/s",
                                           "bottom_wall_velocity": "-1 mm/s"})
    sim = ibframe.build(scene)
    rng = np.random.default_rng(3)
    g = sim.solver.ib_grid
    for _ in range(30):
        sim.solver.step(rng.normal(0, 1e4, size=(2, g.ny, g.nx)))  # a non-trivial flow
    cpl = IBCoupling(g, delta)
    xs = rng.uniform(0, 8e-6, 20)
    Xb = np.stack([xs, np.zeros(20)], axis=1)
    Xt = np.stack([xs, np.full(20, 16e-6)], axis=1)
    Ub = cpl.interpolate(sim.solver.velocity(), Xb)
    Ut = cpl.interpolate(sim.solver.velocity(), Xt)
    np.testing.assert_allclose(Ub[:, 0], -1e-3, rtol=1e-12)
    np.testing.assert_allclose(Ut[:, 0], 3e-3, rtol=1e-12)
    np.testing.assert_allclose(Ub[:, 1], 0.0, atol=1e-15)
    np.testing.assert_allclose(Ut[:, 1], 0.0, atol=1e-15)
    # just inside, the interpolated velocity differs from the wall's (the test is not vacuous)
    Xin = Xb + [0, 1.5e-6]
    assert np.max(np.abs(cpl.interpolate(sim.solver.velocity(), Xin)[:, 0] + 1e-3)) > 1e-6


def test_marker_outside_channel_is_an_error():
    sim = ibframe.build(channel_scene())
    cpl = sim.coupling
    with pytest.raises(ibframe.SimulationError, match="marker 1: y = .* outside the channel"):
        cpl.spread(np.array([[1e-6, 5e-6], [1e-6, 16.5e-6]]), np.zeros((2, 2)))


def test_float32_matches_float64():
    r = {}
    for prec in ("float64", "float32"):
        sim = ibframe.build(channel_scene(lbm={"precision": prec},
                                          flow={"drive": "wall_shear_rate",
                                                "wall_shear_rate": "1100 1/s"}))
        for _ in range(200):
            sim.solver.step(None, want_velocity=False)
        r[prec] = sim.solver.fields()["velocity"]
    scale = np.max(np.abs(r["float64"]))
    # populations ~0.1 stored with eps32 = 6e-8 against a lattice velocity of 2.6e-4: a relative
    # velocity round-off of ~2e-4 per step, measured 1.7e-3 after 200 steps
    assert np.max(np.abs(r["float32"] - r["float64"])) / scale < 3e-3


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_fill_ghosts_odd_is_the_row_by_row_reflection(dtype):
    """solvers.lbm.solver.fill_ghosts_odd (one call per side when the channel has >= ghost interior
    rows) gives the same bits as the definition, ghost row g-1-k = 2 U_wall - row g+k filled row
    by row with the sides alternating -- also for channels thinner than the ghost rows (then
    the outer ghosts reflect inner ghosts) -- and pairs average to the wall velocity."""
    from solvers.lbm.solver import fill_ghosts_odd
    rng = np.random.default_rng(3)
    wb, wt = (0.1, -0.2), (0.3, 0.05)
    for ghost in (1, 2, 3):
        for ny in range(2 * ghost + 1, 4 * ghost + 3):
            u = rng.standard_normal((2, ny, 5)).astype(dtype)
            ref = u.copy()
            for c in range(2):
                for k in range(ghost):
                    ref[c, ghost - 1 - k] = 2.0 * wb[c] - ref[c, ghost + k]
                    ref[c, ny - ghost + k] = 2.0 * wt[c] - ref[c, ny - ghost - 1 - k]
            fill_ghosts_odd(u, ghost, wb, wt)
            assert u.dtype == dtype and np.array_equal(u, ref), (ghost, ny)
            if ny >= 3 * ghost:
                tol = 1e-6 if dtype == np.float32 else 1e-15
                for c in range(2):
                    assert np.allclose((u[c, ghost - 1] + u[c, ghost]) / 2, wb[c], atol=tol)
                    assert np.allclose((u[c, ny - ghost] + u[c, ny - ghost - 1]) / 2, wt[c],
                                       atol=tol)
