"""The same physical checks on every registered fluid solver, so each check is a comparison."""
import numpy as np
import pytest

import ibframe
from ibframe.delta import DELTA_KERNELS
from ibframe.registry import available_solvers, get_solver, register_solver, unregister_solver
from ibframe.structure import Structure, StructureSet
from tests.minimal_solver import SpectralStokesSolver
from tests.scenes import make_scene
from validation.cases import couette, poiseuille

#: a solver written inside the test suite (tests/minimal_solver.py), registered for this module
THIRD = "spectral_stokes"
#: every installed solver, and the third one
SOLVERS = available_solvers() + [THIRD]


@pytest.fixture(autouse=True, scope="module")
def third_solver():
    register_solver(THIRD, SpectralStokesSolver)
    yield
    unregister_solver(THIRD)


def needs_walls(solver):
    if not get_solver(solver).supports_walls:
        pytest.skip(f"{solver} has no walls (supports_walls = False)")


@pytest.mark.parametrize("solver", SOLVERS)
def test_uniform_force_on_periodic_box_gives_F_t_over_rho(solver):
    sim = ibframe.build(make_scene("periodic", solver))     # F = (2e4, -1e4) N/m^3
    for _ in range(30):
        sim.solver.step(None, want_velocity=False)
    u = sim.solver.fields()["velocity"]
    t = sim.solver.t
    # exact up to round-off of the state (populations ~1 for the LBM: 1e-14 * h / dt)
    for c, F in enumerate((2e4, -1e4)):
        np.testing.assert_allclose(u[c], F * t / 1000.0, rtol=1e-12, atol=1e-13)


class SyntheticMarkers(Structure):
    """Markers that carry fixed forces (a stand-in for a membrane in coupling tests)."""

    name = "synthetic"

    def __init__(self, X, F):
        self._X, self._F = np.asarray(X, float), np.asarray(F, float)

    @property
    def n_markers(self):
        return len(self._X)

    def initial_positions(self):
        return self._X.copy()

    def forces(self, X, t, out=None):
        if out is None:
            return self._F
        out[...] = self._F
        return out


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("delta", sorted(DELTA_KERNELS))
def test_marker_forces_give_momentum_sum_F_t(solver, delta):
    """Synthetic marker forces on a periodic box: total momentum grows at exactly sum_k F_k
    (the spread force integrates to the Lagrangian sum, seed after eq. 8)."""
    scene = make_scene("periodic", solver, flow={"body_force": ["0 N/m^3", "0 N/m^3"]},
                       ib={"delta": delta})
    rng = np.random.default_rng(2)
    X = rng.uniform([0, 0], [16e-6, 12e-6], size=(30, 2))
    F = rng.normal(0, 1e-6, size=(30, 2))  # N/m
    sim = ibframe.build(scene, StructureSet([SyntheticMarkers(X, F)]))
    for _ in range(20):
        sim.scheme.step(sim.solver, sim.coupling, sim.structures)
    fld = sim.solver.fields()
    mom = (fld["density"] * fld["velocity"]).sum(axis=(1, 2)) * (1e-6) ** 2  # kg/s per depth
    np.testing.assert_allclose(mom, F.sum(axis=0) * sim.solver.t, rtol=1e-10)
    assert np.all(np.isfinite(sim.structures.X))
    assert np.max(np.abs(sim.structures.X - X)) > 0  # the markers moved with the fluid


# observed orders measured with `ibframe validate poiseuille|couette --solver S` (16, 32, 64 rows):
# LBM BGK tau = 4.03: 2.00; FFT with tethered walls: 0.97 (Poiseuille), 1.00 (Couette)
ORDER = {"lbm": (1.8, 2.3), "fftns": (0.8, 1.2)}


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("case", ["poiseuille", "couette"])
def test_channel_flow_observed_order(solver, case):
    needs_walls(solver)
    tau = 4.03 if case == "poiseuille" else 1.0
    m = {"poiseuille": poiseuille, "couette": couette}[case]
    r = m.measure(m.Options(solver=solver, resolutions=(8, 16, 32), tau=tau, collision="bgk"))
    lo, hi = ORDER.get(solver, (0.8, 3.0))     # a solver not measured yet: at least first order
    assert lo <= r.observed_order <= hi, (r.errors, r.pairwise_orders)


@pytest.mark.parametrize("solver", SOLVERS)
def test_walls_move_the_fluid_at_the_wall_velocity(solver):
    """LBM: ghost rows make the interpolated velocity at the wall equal the wall's. FFT: the
    tethered wall markers move with the wall velocity (slip velocity ~ 0 at steady state)."""
    needs_walls(solver)
    scene = make_scene("couette", solver, time={"duration": "1e-4 s"},
                       flow={"top_wall_velocity": "3 mm/s", "bottom_wall_velocity": "-1 mm/s"})
    sim = ibframe.build(scene)
    sim.run(progress=False, output=False)
    if not sim.solver.wall_markers():             # walls of its own (the LBM's ghost rows)
        X = np.array([[1e-6, 0.0], [5e-6, 16e-6]])
        sim.solver.step()
        U = sim.coupling.interpolate(sim.solver.velocity(), X)
        np.testing.assert_allclose(U[:, 0], [-1e-3, 3e-3], rtol=1e-12)
    else:
        reps = sim.structures.reports(sim.solver.t)
        assert set(reps) == {"bottom_wall", "top_wall"}
        for r in reps.values():
            # the markers lag their targets by traction / kappa, which still changes slowly at
            # t = 0.5 W^2/nu: measured 1.3e-8 m/s = 4e-6 of the wall speed
            assert r["max_slip_velocity_m_s"] < 1e-4 * 3e-3
    # and the flow in between is the Couette profile to the solver's accuracy
    y = sim.solver.ib_grid.y[sim.solver.ib_grid.interior]
    ux = sim.solver.fields()["velocity"][0].mean(axis=1)
    assert np.max(np.abs(ux - (-1e-3 + 4e-3 * y / 16e-6))) < 0.15 * 4e-3
