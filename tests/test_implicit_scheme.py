"""The linearly implicit IB scheme (ibframe.stepping.LinearlyImplicitScheme) and the fluid
solvers' one-step responses it runs on: the FFT solver's preview and response against its own
step, the LBM's linearised response against its own step, the implicit step against the explicit
one where both are stable (first order in dt apart), a stiff red cell that the explicit step blows
up at a dt the implicit one runs (both solvers), the mobility preconditioner's blocks against the
dense system and its iteration counts, its re-assembly when it goes stale, the Krylov residual,
the stiff-membrane case's search above the seed's dt, the planner's warning, and the scenes that
cannot run it."""
import math
import warnings

import numpy as np
import pytest

from ibframe.errors import IbframeWarning, SceneError, SimulationError
from ibframe.scene import load_scene
from ibframe.simulation import build
from validation.cases.ellipse_relaxation import relax_scene
from validation.cases.stiff_membrane import stiff_scene


def _build(raw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        return build(load_scene(raw))


def _run_steps(sim, n):
    """(GMRES iterations of each of n implicit steps, the largest true residual)."""
    its, worst = [], 0.0
    for _ in range(n):
        sim.model.step(1)
        its.append(sim.scheme.last_iterations)
        worst = max(worst, sim.scheme.last_residual)
    return its, worst


def _stokes(raw):
    raw = dict(raw)
    raw["fftns"] = {"advection": False}
    return raw


def test_the_fft_solvers_preview_and_response_are_its_step_and_leave_the_state():
    """Stokes mode, a random force on a 20 x 20 periodic box with a body force: the preview is
    the velocity step(f) gives (1e-12 of its size), the response is linear, preview(f + g) -
    preview(f) = response(g) (1e-12), and neither changes the state."""
    raw = _stokes(relax_scene("fftns", "explicit", 0.5e-6, 1e-6, 1e-5))
    raw["flow"] = {"drive": "body_force", "body_force": ["2e4 N/m^3", "0 N/m^3"]}
    S = _build(raw).solver
    rng = np.random.default_rng(3)
    f = rng.normal(size=(2,) + S.ib_grid.shape) * 1e5
    g = rng.normal(size=f.shape) * 1e5
    u0 = S.velocity().copy()
    pf = S.preview_velocity(f).copy()
    pfg = S.preview_velocity(f + g).copy()
    rg = S.force_response(g).copy()
    assert np.array_equal(S.velocity(), u0)
    scale = np.abs(pf).max()
    assert np.abs(pfg - pf - rg).max() <= 1e-12 * scale
    S.step(f)
    assert np.abs(S.velocity() - pf).max() <= 1e-12 * scale


def _relax(scheme, dt, steps):
    sim = _build(_stokes(relax_scene("fftns", scheme, 0.5e-6, dt, steps * dt)))
    X0 = sim.structures.X.copy()
    sim.model.step(steps)
    return X0, sim.structures.X.copy(), sim


def test_the_implicit_step_approaches_the_explicit_one_at_first_order_in_dt():
    """The relaxing ellipse (20 x 20 box, Crowl & Fogelson's platelet membrane, Stokes), 0.3 ms
    at dt = 1 us and 0.25 us (the explicit limit is about 6 us here): the schemes' markers
    differ by less than 0.5 % of the markers' largest displacement (0.5 um) at 1 us (measured
    0.196 %), and the difference falls with dt at an observed order between 0.9 and 1.1
    (measured 0.999: both schemes are first order, with different error constants)."""
    diffs = []
    for dt, steps in ((1e-6, 300), (0.25e-6, 1200)):
        X0, Xe, _ = _relax("explicit", dt, steps)
        _, Xi, sim = _relax("implicit", dt, steps)
        moved = np.abs(Xe - X0).max()
        diffs.append(np.abs(Xi - Xe).max() / moved)
        assert sim.scheme.last_residual <= sim.scene.ib.krylov_tolerance
    assert diffs[0] < 0.005
    order = np.log(diffs[0] / diffs[1]) / np.log(4.0)
    assert 0.9 <= order <= 1.1, (diffs, order)


def test_the_seeds_red_cell_blows_up_explicitly_at_the_seeds_dt_and_runs_implicitly():
    """Crowl & Fogelson's Table I red cell (K = 5e2 dyn/cm) at h = 1/7 um in 1100 1/s shear,
    Stokes, dt = 2e-8 s (their dt; the explicit limit here is about 9e-9 s): the explicit step
    fails within 100 steps; the implicit one runs them with the cell's area within 1e-6 and each
    step's Krylov residual below the tolerance (1e-8)."""
    raw = _stokes(stiff_scene("fftns", "explicit", 2e-8, 100))
    sim = _build(raw)
    with pytest.raises(SimulationError):
        for _ in range(10):
            sim.model.step(10)
            sim.model.guard()
    raw["ib"] = dict(raw["ib"], scheme="implicit")
    sim = _build(raw)
    a0 = sim.cells.areas(sim.structures.X)[0]
    worst = 0.0
    for _ in range(100):
        sim.model.step(1)
        worst = max(worst, sim.scheme.last_residual)
    sim.model.guard()
    assert abs(sim.cells.areas(sim.structures.X)[0] / a0 - 1) < 1e-6
    assert 0 < worst <= 1e-8
    assert sim.scheme.last_iterations >= 1
    assert sim.scheme.applications >= 100 * sim.scheme.last_iterations // 2


def test_a_krylov_solve_that_runs_out_of_iterations_stops_the_run_with_the_key():
    """One GMRES iteration cannot solve the stiff cell's system to 1e-8: the step raises a
    SimulationError naming ib.krylov_max_iterations."""
    raw = _stokes(stiff_scene("fftns", "implicit", 1e-7, 10))
    raw["ib"] = dict(raw["ib"], krylov_max_iterations=1, preconditioner="none")
    sim = _build(raw)
    with pytest.raises(SimulationError, match="ib.krylov_max_iterations"):
        sim.model.step(1)


@pytest.mark.parametrize("change,message", [
    ({"solver": "lbm", "lbm": {"precision": "float32"}},
     "ib.scheme = 'implicit': needs a fluid step that is linear in the force"),
    ({"fftns": {"advection": True}}, "ib.scheme = 'implicit': needs a fluid step that is linear"),
    ({"ib": {"scheme": "implicit", "krylov_tolerance": 0}}, "ib.krylov_tolerance"),
    ({"ib": {"scheme": "explicit", "krylov_tolerance": 1e-6}},
     "ib.krylov_tolerance: used only with ib.scheme = 'implicit'"),
    ({"ib": {"scheme": "implicit", "preconditioner": "jacobi"}},
     "ib.preconditioner = \"jacobi\": Input should be 'mobility' or 'none'"),
    ({"ib": {"scheme": "implicit", "preconditioner_refresh": 0}},
     "ib.preconditioner_refresh = 0: must be >= 1"),
    ({"ib": {"scheme": "explicit", "preconditioner": "none"}},
     "ib.preconditioner: used only with ib.scheme = 'implicit'"),
])
def test_scenes_that_cannot_run_the_implicit_scheme_are_refused_on_loading(change, message):
    raw = _stokes(relax_scene("fftns", "implicit", 0.5e-6, 1e-6, 1e-5))
    raw.update(change)
    with pytest.raises(SceneError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load_scene(raw)


def test_the_cases_give_the_implicit_scheme_stokes_flow_and_leave_it_out_of_their_defaults():
    """relax_scene / stiff_scene put the FFT solver in Stokes mode for the implicit scheme only
    (the LBM scene is left as it is: the LBM linearises its own step), and the cases' default scheme list holds the
    schemes every solver runs."""
    from validation.base import all_schemes
    assert relax_scene("fftns", "implicit", 0.5e-6, 1e-6, 1e-5)["fftns"] == {"advection": False}
    assert "fftns" not in relax_scene("fftns", "explicit", 0.5e-6, 1e-6, 1e-5)
    assert stiff_scene("fftns", "implicit", 2e-8, 10)["fftns"]["advection"] is False
    assert stiff_scene("fftns", "explicit", 2e-8, 10)["fftns"].get("advection", True)
    assert "advection" not in stiff_scene("lbm", "implicit", 2e-8, 10).get("fftns", {})
    assert all_schemes() == ("explicit", "midpoint")


def _dense_system(sim):
    """The implicit step's exact matrices at the current markers, column by column: the
    mobility M = S* L S (2N, 2N) [m/s per N/m] and the forces' Jacobian J (central differences,
    the scheme's own step) [N/m^2]."""
    S, cp, sol = sim.structures, sim.coupling, sim.solver
    X = S.X.copy()
    st = cp.stencil(X)
    e = sim.scheme.JACOBIAN_STEP * cp.grid.h
    M, J = [], []
    for v in np.eye(X.size):
        V = v.reshape(X.shape)
        g = cp.spread(X, V, stencil=st)
        M.append(cp.interpolate(sol.force_response(g), X, stencil=st).ravel())
        Fp = S.forces(X + e * V, sol.t).copy()   # the forces come back in a reused buffer
        J.append(((Fp - S.forces(X - e * V, sol.t)) / (2 * e)).ravel())
    return X, st, np.array(M).T, np.array(J).T


@pytest.mark.parametrize("grid", ["collocated", "mac"])
def test_the_mobility_preconditioners_blocks_are_the_exact_systems_blocks(grid):
    """The seed's red cell between tethered walls (70 x 70 box, Stokes), after 3 implicit
    steps: each body's mobility block from the grid Green's function (two fluid responses in all)
    equals the block of S* L S built column by column (1e-12 of its largest entry: it is exact,
    not an approximation), and the coloured-difference Jacobian blocks equal J's blocks built
    column by column (1e-9); J couples no two bodies. On the FFT solver's collocated grid and
    on its staggered one (each component's stencils on its own faces)."""
    from ibframe.preconditioner import BlockMobilityPreconditioner, GridMobility, body_ranges
    raw = stiff_scene("fftns", "implicit", 1e-7, 3)
    raw["fftns"] = dict(raw.get("fftns", {}), grid=grid)
    sim = _build(raw)
    assert sim.solver.staggered == (grid == "mac")
    sim.model.step(3)
    X, st, M, J = _dense_system(sim)
    ranges = body_ranges(sim.structures)
    assert len(ranges) == 3 and ranges[-1][1] == X.shape[0]
    pc = BlockMobilityPreconditioner(GridMobility(sim.coupling, sim.solver.force_response),
                                     ranges)
    f = lambda Y: sim.structures.forces(Y, sim.solver.t).copy()   # noqa: E731
    Jb = pc.jacobian_blocks(X, f, sim.scheme.JACOBIAN_STEP * sim.coupling.grid.h)
    inside = np.zeros_like(J, dtype=bool)
    for (a, b), B in zip(ranges, Jb):
        sl = slice(2 * a, 2 * b)
        Mb = pc.mobility.block(st, a, b)
        assert np.abs(Mb - M[sl, sl]).max() <= 1e-12 * np.abs(M[sl, sl]).max()
        assert np.abs(B - J[sl, sl]).max() <= 1e-9 * np.abs(J[sl, sl]).max()
        inside[sl, sl] = True
    assert np.abs(J[~inside]).max() == 0.0


def test_the_preconditioned_step_solves_the_same_system_in_a_fraction_of_the_iterations():
    """The seed's red cell (K = 5e2 dyn/cm) at dt = 1e-7 s (11x its explicit limit), 30 steps,
    preconditioner refreshed every 10: the markers match the unpreconditioned run's to 1e-6 of
    their largest displacement (both solve to 1e-8), every residual is below the tolerance, and
    GMRES needs at most a quarter of the iterations (measured 1.8 against 43.2 a step)."""
    runs = {}
    for pc in ("none", "mobility"):
        raw = stiff_scene("fftns", "implicit", 1e-7, 30)
        raw["ib"] = dict(raw["ib"], preconditioner=pc, preconditioner_refresh=10)
        sim = _build(raw)
        X0 = sim.structures.X.copy()
        its, worst = _run_steps(sim, 30)
        assert worst <= 1e-8
        runs[pc] = (sim.structures.X.copy(), float(np.mean(its)))
    moved = np.abs(runs["none"][0] - X0).max()
    assert np.abs(runs["mobility"][0] - runs["none"][0]).max() <= 1e-6 * moved
    assert runs["mobility"][1] <= 0.25 * runs["none"][1], runs


def test_a_preconditioner_that_goes_stale_is_reassembled_and_the_large_step_runs():
    """The seed's red cell at dt = 1e-6 s (110x its explicit limit), 40 steps, the fixed
    refresh switched off (every 1e6 steps): a solve that needs more than 3x the iterations of
    the first one after the last assembly, plus 10, re-assembles the preconditioner at the next
    step, so the run passes with every residual below the tolerance and no step above
    3 (base) + 10 + the growth of one step (measured: at most 29 iterations; with the fixed
    refresh every 50 steps and no trigger the iterations grew from 4 to 123 and the run
    failed); the cell's area changes by less than 1e-4 (measured 6e-6 in 200 steps)."""
    from ibframe import preconditioner as pcm
    raw = stiff_scene("fftns", "implicit", 1e-6, 40)
    raw["ib"] = dict(raw["ib"], preconditioner_refresh=10 ** 6)
    sim = _build(raw)
    a0 = sim.cells.areas(sim.structures.X)[0]
    assemblies = [0]
    update = pcm.BlockMobilityPreconditioner.update

    def counted(self, *a, **k):
        assemblies[0] += 1
        return update(self, *a, **k)
    pcm.BlockMobilityPreconditioner.update = counted
    try:
        its, worst = _run_steps(sim, 40)
    finally:
        pcm.BlockMobilityPreconditioner.update = update
    assert worst <= 1e-8
    assert max(its) <= 40, its
    assert assemblies[0] >= 2, its
    assert abs(sim.cells.areas(sim.structures.X)[0] / a0 - 1) < 1e-4


def test_the_lbms_force_response_is_its_steps_linearisation_and_leaves_the_state():
    """The LBM (float64, the stiff-membrane scene, one step taken so the fluid moves): the
    preview under a force f0 is the velocity of the real step under f0 (1e-12 of its largest
    value); the response to g is (u(f0 + s g) - u(f0)) / s for s g small (1e-6 of the response's
    size at s = 1e-3 of f0's scale: the step is affine up to the equilibrium's u^2 terms) and
    linear (response(2 g) = 2 response(g) to 1e-9); the populations are unchanged."""
    sim = _build(stiff_scene("lbm", "implicit", 2e-8, 10))
    S = sim.solver
    sim.model.step(1)
    rng = np.random.default_rng(3)
    shape = S._force_own.shape
    scale = 1e-3 / S._fs                      # a lattice force density of 1e-3, in N/m^3
    f0 = scale * rng.standard_normal(shape)
    g = scale * rng.standard_normal(shape)
    f_before = S._f.copy()
    u0 = S.preview_velocity(f0).copy()
    r = S.force_response(g).copy()
    r2 = S.force_response(2 * g).copy()
    assert np.array_equal(S._f, f_before)
    s = 1e-3
    u1 = S.preview_velocity(f0 + s * g).copy()
    assert np.abs((u1 - u0) / s - r).max() <= 1e-6 * np.abs(r).max()
    assert np.abs(r2 - 2 * r).max() <= 1e-9 * np.abs(r).max()
    S.step(f0.copy())
    assert np.abs(S.velocity() - u0).max() <= 1e-12 * np.abs(u0).max()


def test_the_seeds_red_cell_runs_implicitly_on_the_lbm_at_six_times_its_explicit_limit():
    """The seed's red cell on the LBM (h = 1/7 um, K = 5e2 dyn/cm) at the seed's dt = 2e-8 s,
    6.4x the LBM's measured explicit limit (3.1e-9 s; the explicit step blows up within 100
    steps there): 300 implicit steps with every residual below the tolerance, the area within
    1e-5 (measured -5.1e-7) and GMRES at most 4 iterations a step with the mobility
    preconditioner (measured 1-2)."""
    raw = stiff_scene("lbm", "explicit", 2e-8, 100)
    exp = _build(raw)
    with pytest.raises(SimulationError):
        with np.errstate(all="ignore"):
            exp.run(progress=False, output=False)
    sim = _build(stiff_scene("lbm", "implicit", 2e-8, 300))
    a0 = sim.cells.areas(sim.structures.X)[0]
    its, worst = _run_steps(sim, 300)
    assert worst <= 1e-8
    assert max(its) <= 4, its
    assert abs(sim.cells.areas(sim.structures.X)[0] / a0 - 1) < 1e-5


@pytest.mark.parametrize("limit", [3e-7, 1e-3])
def test_stiff_membrane_steps_up_above_the_seeds_dt_for_a_scheme_stable_there(monkeypatch,
                                                                                limit, tmp_path):
    """stiff-membrane with a stand-in trial (stable iff dt <= limit, failing with a reason):
    a scheme stable at the seed's 2e-8 s is tried at 4x steps until a trial fails, then
    bisected, so the bracket holds the limit within 4^(1/2^iterations) and the failure's reason
    is kept; a limit above UP_MAX_DT gives a lower bound (bracket [dt, None]) at the largest
    4^k x 2e-8 s not above it. Each area modulus asked (500, 20 dyn/cm) is a row with its own
    E = 2 (G + 2 K), and the chart of dt against K is drawn."""
    from validation.cases import stiff_membrane as sm
    tried = []

    def fake(solver, scheme, dt, steps=2000, area_modulus=None, label=None, why=None, cell=None,
             sections=None):
        tried.append(dt)
        if dt > limit and why is not None:
            why[dt] = "GMRES did not reach"
        return dt <= limit
    monkeypatch.setattr(sm, "stiff_run_is_stable", fake)
    r = sm.run(sm.Options(solver="fftns", schemes=("implicit",), iterations=4, steps=500,
                          area_moduli=(500.0, 20.0)))
    assert [x["K_dyn_cm"] for x in r["results"]] == [500.0, 20.0]
    # E = 2 (G + 2 K) per row, G = 6e-3 dyn/cm (Table I)
    assert [x["E_N_m"] for x in r["results"]] == [
        pytest.approx(2 * (6e-6 + 2 * K * 1e-3), rel=1e-12) for K in (500.0, 20.0)]
    png = sm.figure(r, tmp_path / "stiff.png")[0]
    assert png.stat().st_size > 10_000
    row = r["results"][0]
    assert row["seed_dt_stable"] is True
    if limit < sm.UP_MAX_DT:
        a, b = row["bracket"]
        assert a <= limit < b and b / a == pytest.approx(4 ** (1 / 16), rel=1e-9)
        assert row["failure_at_bracket_top"] == "GMRES did not reach"
    else:
        k = int(math.floor(math.log(sm.UP_MAX_DT / 2e-8 * (1 + 1e-9), 4)))
        assert row["bracket"] == [pytest.approx(2e-8 * 4 ** k), None]
        assert row["failure_at_bracket_top"] is None
    assert row["dt_max_over_seed_dt"] == pytest.approx(row["dt_max_s"] / 2e-8)


def test_the_planners_warning_knows_the_implicit_schemes_measured_limit():
    """The seed's red cell on the FFT solver: the implicit scheme at 2e-6 s (220x the explicit
    limit) loads without a dt warning, its limit the measured 5.12e-6 s; at 1e-5 s it warns
    naming the scheme and that the figure is a lower bound; on the LBM the implicit limit is
    the measured 2.52e-7 s; the explicit scheme at 2e-8 s warns with the explicit limit
    (9.06e-9 s)."""
    def warned(solver, scheme, dt):
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always", IbframeWarning)
            sim = build(load_scene(_stokes(stiff_scene(solver, scheme, dt, 10))
                                   if solver == "fftns" else stiff_scene(solver, scheme, dt, 10)))
        return sim, [str(x.message) for x in w if "exceeds" in str(x.message)]
    sim, w = warned("fftns", "implicit", 2e-6)
    assert w == [] and sim.membrane_dt_limit()[0] == 5.12e-6
    _, w = warned("fftns", "implicit", 1e-5)
    assert len(w) == 1 and "implicit IB step was measured stable" in w[0] and "lower bound" in w[0]
    sim, _ = warned("lbm", "implicit", 2e-8)
    assert sim.membrane_dt_limit()[0] == 2.52e-7
    _, w = warned("fftns", "explicit", 2e-8)
    assert len(w) == 1 and "explicit-IB limit" in w[0] and "9.06e-09 s" in w[0]


def test_a_stability_trial_at_a_dt_the_solver_refuses_is_not_stable_and_says_why():
    """The stiff-membrane scene on the LBM at 2e-5 s: lattice Mach number 1.33 for the walls'
    speed, above the cases' lbm.max_mach = 0.3, so the scene is refused on loading; the trial
    reports that (not stable, with the reason) instead of ending the search."""
    from validation.cases._common import trial_is_stable, trial_outcome
    raw = stiff_scene("lbm", "implicit", 2e-5, 10)
    why = trial_outcome(raw)
    assert why.startswith("the scene is refused at this dt") and "lbm.max_mach = 0.3" in why
    assert trial_is_stable(raw) is False


def test_a_restarted_implicit_run_matches_the_uninterrupted_one_to_the_krylov_tolerance(tmp_path):
    """The seed's red cell at 1e-7 s, 40 implicit steps in one go against 20, a checkpoint, and
    20 more from it: the restart re-assembles the preconditioner at its first step, so the two
    runs' iterates differ and the markers agree to 1e-8 of their motion, not bit for bit
    (measured: 7e-19 m against 2.1e-8 m moved, 3e-11)."""
    def make(n):
        raw = stiff_scene("fftns", "implicit", 1e-7, n)
        raw["output"] = {"profile_plot": False, "interval": "1e-6 s"}
        return _build(raw)
    whole = make(40)
    X0 = whole.structures.X.copy()
    whole.run(progress=False, directory=tmp_path / "whole")
    half = make(20)
    half.run(progress=False, directory=tmp_path / "part")
    ckpt = sorted((tmp_path / "part").glob("*.ckpt.h5"))[-1]
    rest = make(40)
    rest.run(progress=False, directory=tmp_path / "part", restart=ckpt)
    moved = np.abs(whole.structures.X - X0).max()
    assert np.abs(rest.structures.X - whole.structures.X).max() <= 1e-8 * moved
