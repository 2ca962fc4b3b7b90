"""Stability of tethered walls (FFT solver): the largest stable dt and the wall slip against the
tether stiffness, in start-up plane Poiseuille flow (1100 1/s, 50 um channel, Stokes).

    ibframe validate tether-stability --solver fftns --resolutions 16,32 --json results/tether.json
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ibframe.errors import IbframeWarning, SimulationError
from ibframe.scene import load_scene
from ibframe.simulation import IterationInterval, build
from solvers.fftns.solver import TETHER_DT_COEFF

from ..base import (Case, Choice, Integer, Integers, OptionError, Reals, options, plan_steps,
                    run_sim)
from ..plots import plot_tether_stability
from ._common import CF2010_SHEAR_RATE, MU, NU, RHO, WIDTH_UM, channel_scene, check_scenes

#: the bisection bracket of the largest stable dt [s]
DT_LO, DT_HI = 1e-10, 1e-4

#: the fewest steps of a stability trial: a shorter trial lets an unstable dt pass before the
#: wall markers stray by h/2 (measured with kappa = 1e10 N/m^3, 14 bisection steps: C = 5.66
#: at 50 steps, 3.278 at 100, 3.267 / 3.276 at 200 (16 / 32 rows), 3.264 from 800 on)
MIN_TRIAL_STEPS = 200


@options
class Options:
    solver: Choice("fftns") = "fftns"
    """Fluid solver: fftns (the solver whose walls are tethered markers; the default)."""
    resolutions: Integers(ge=4, example="16,32") = (32,)
    """Rows across the channel (>= 4, each once), e.g. 16,32; the slip study runs on the last.
    Default 32."""
    stiffnesses: Reals(gt=0, unit="N/m^3", example="1e8,1e9,1e10,1e11") = (1e8, 1e9, 1e10, 1e11)
    """Tether stiffnesses kappa [N/m^3], written without the unit, each once; each must put
    the expected limit 3.26 sqrt(rho h / kappa) inside the bracket [1e-10, 1e-4] s. Default
    1e8,1e9,1e10,1e11."""
    steps: Integer(ge=MIN_TRIAL_STEPS) = 1500
    """Steps of each stability trial (a trial is unstable when a wall marker strays by h/2),
    >= 200 (fewer let an unstable dt pass: C = 5.66 at 50 steps). Default 1500."""
    iterations: Integer(ge=1) = 14
    """Bisection steps in log dt between 1e-10 s and 1e-4 s per (grid, stiffness); the bracket
    shrinks to a ratio (1e6)^(2^-iterations): 1.0008 at 14. Default 14."""


def tether_raw(n, dt, steps, stiffness, solver="fftns") -> dict:
    """The scene dict of :func:`tether_scene`."""
    raw = channel_scene("poiseuille", n, solver, 1.0, "bgk", 0.1, 4, "float64")
    raw["time"] = {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"}
    raw["fftns"] = {"tether_stiffness": f"{stiffness!r} N/m^3", "advection": False}
    return raw


def tether_scene(n, dt, steps, stiffness, solver="fftns"):
    """Start-up Poiseuille flow in a channel of n rows with tethered walls of this stiffness
    [N/m^3], Stokes flow, ``steps`` steps of dt [s]."""
    return load_scene(tether_raw(n, dt, steps, stiffness, solver))


def _wall_displacement(sim) -> float:
    reps = sim.structures.reports(sim.solver.t)
    return max(r["max_displacement_m"] for r in reps.values())


def tether_run_is_stable(n, dt, stiffness, steps=1500, solver="fftns", label=None) -> bool:
    """Run ``steps`` steps of start-up Poiseuille flow; unstable if a wall marker ends up
    non-finite or displaced by more than h/2 from its target (checked every 50 steps and at the
    end), or if the run's guards stop it first (any SimulationError of the trial: a blow-up is
    what a trial looks for, so it never ends the case). ``label``: the run's name in a progress
    bar (:func:`validation.base.run_sim`)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)  # probing past the limit on purpose
        sim = build(tether_scene(n, dt, steps, stiffness, solver))
    h = sim.solver.ib_grid.h

    def strayed(s) -> bool:
        d = _wall_displacement(s)
        return not (np.isfinite(d) and d < 0.5 * h)

    def check(s):
        if strayed(s):
            s.stop("a wall marker left its target by h/2 or more")

    sim.add_callback(check, IterationInterval(50))
    with np.errstate(all="ignore"):
        try:
            res = run_sim(sim, label)
            return res.stopped is None and not strayed(sim)
        except SimulationError:   # the guards saw non-finite or stray markers or fluid first
            return False


def largest_stable_dt(n, stiffness, lo=DT_LO, hi=DT_HI, iterations=14, solver="fftns",
                      steps=1500, bracket=False):
    """Bisection in log dt for the largest stable time step (relative bracket (hi/lo)^(2^-it)):
    the largest dt found stable, or (that, the smallest found unstable or ``hi``) when
    ``bracket``."""
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        if tether_run_is_stable(n, mid, stiffness, steps=steps, solver=solver,
                                label=f"n={n} kappa={stiffness:.3g} dt={mid:.3g}"):
            lo = mid
        else:
            hi = mid
    return (lo, hi) if bracket else lo


def expected_dt_max(n: int, stiffness: float) -> float:
    """The solver's estimate C sqrt(rho h / kappa) [s] (``TETHER_DT_COEFF``) at n rows."""
    return TETHER_DT_COEFF * math.sqrt(RHO * (WIDTH_UM * 1e-6 / n) / stiffness)


def check(o: Options) -> None:
    """Refuse, before any work: a stiffness whose expected limit C sqrt(rho h / kappa) lies
    outside the bisection's bracket [1e-10, 1e-4] s at some grid (the bisection would return
    the bracket's end, not a measurement), and a grid the solver cannot build."""
    for n in o.resolutions:
        h = WIDTH_UM * 1e-6 / n
        k_lo = RHO * h * (TETHER_DT_COEFF / DT_HI) ** 2
        k_hi = RHO * h * (TETHER_DT_COEFF / DT_LO) ** 2
        for k in o.stiffnesses:
            if not k_lo < k < k_hi:
                raise OptionError(
                    f"--stiffnesses {k:g} at {n} rows puts the expected largest stable dt, "
                    f"{TETHER_DT_COEFF} sqrt(rho h / kappa) = {expected_dt_max(n, k):.3g} s, "
                    f"outside the bisection's bracket [{DT_LO:g}, {DT_HI:g}] s: at {n} rows "
                    f"--stiffnesses must be in ({k_lo:.3g}, {k_hi:.3g}) N/m^3")
    check_scenes(((tether_raw(n, 1e-7, o.steps, o.stiffnesses[0], o.solver),
                   f"--resolutions {n}") for n in o.resolutions), f"--solver {o.solver}")


def run(o: Options) -> dict:
    """For each grid and tether stiffness kappa, the largest stable dt (bisection) and its ratio
    to sqrt(rho h / kappa); then, at a dt stable for every kappa, the steady profile error, the
    wall markers' displacement and slip velocity against kappa (expected displacement: the wall
    traction mu gamma over kappa). A slip run that blows up is reported (its ``error``), not
    raised."""
    solver, resolutions, stiffnesses = o.solver, tuple(o.resolutions), tuple(o.stiffnesses)
    plan_steps(len(resolutions) * len(stiffnesses) * o.iterations * o.steps)
    rows = []
    for n in resolutions:
        h = WIDTH_UM * 1e-6 / n
        for k in stiffnesses:
            dtmax, dt_unstable = largest_stable_dt(n, k, iterations=o.iterations, solver=solver,
                                                   steps=o.steps, bracket=True)
            rows.append({"n": n, "h_m": h, "stiffness_N_m3": k, "dt_max_s": dtmax,
                         "dt_unstable_s": dt_unstable,
                         "coefficient": dtmax / math.sqrt(RHO * h / k)})
    coeffs = [r["coefficient"] for r in rows]
    # slip and error against stiffness, finest grid, dt = half the smallest limit
    n = resolutions[-1]
    dt = 0.5 * min(r["dt_max_s"] for r in rows if r["n"] == n)
    W = WIDTH_UM * 1e-6
    steps = int(round(2.0 * W * W / NU / dt))
    plan_steps(len(stiffnesses) * steps)
    slip = []
    for k in stiffnesses:
        sim = build(tether_scene(n, dt, steps, k, solver))
        row = {"stiffness_N_m3": k, "expected_displacement_m": MU * CF2010_SHEAR_RATE / k}
        try:
            with np.errstate(all="ignore"):
                run_sim(sim, f"slip n={n} kappa={k:.3g}")
            reps = sim.structures.reports(sim.solver.t)
            row.update({"profile_error": sim.profile_error(),
                        "max_displacement_m": max(r["max_displacement_m"] for r in reps.values()),
                        "max_slip_velocity_m_s": max(r["max_slip_velocity_m_s"]
                                                     for r in reps.values())})
        except SimulationError as exc:
            row.update({"profile_error": float("nan"), "max_displacement_m": float("nan"),
                        "max_slip_velocity_m_s": float("nan"), "error": str(exc)})
        slip.append(row)
    return {"case": "tether-stability", "solver": solver, "stability": rows,
            "dt_coefficient_min": min(coeffs), "dt_coefficient_max": max(coeffs),
            "law": "dt_max = C sqrt(rho h / kappa)", "slip": slip, "slip_dt_s": dt,
            "parameters": {"wall_shear_rate_1_s": CF2010_SHEAR_RATE, "width_m": W,
                           "delta": sim.scene.ib.delta,
                           "marker_spacing_h": sim.scene.solver_options.marker_spacing,
                           "advection": sim.scene.solver_options.advection,
                           "steps_per_trial": o.steps, "iterations": o.iterations,
                           "bracket_s": [DT_LO, DT_HI]}}


def summary(result: dict) -> list[str]:
    lines = [f"  {r['n']} rows, kappa = {r['stiffness_N_m3']:.3g} N/m^3: largest stable dt "
             f"= {r['dt_max_s']:.3g} s = {r['coefficient']:.3f} sqrt(rho h / kappa)"
             for r in result["stability"]]
    lines.append(f"  C = {result['dt_coefficient_min']:.4g} - {result['dt_coefficient_max']:.4g} "
                 f"in {result['law']}")
    lines += [f"  kappa = {r['stiffness_N_m3']:.3g} N/m^3: " + (
              f"slip run at dt = {result['slip_dt_s']:.3g} s stopped: {r['error']}" if "error" in r
              else f"profile error {r['profile_error']:.3e}, wall displacement "
                   f"{r['max_displacement_m']:.3e} m, slip velocity "
                   f"{r['max_slip_velocity_m_s']:.3e} m/s") for r in result["slip"]]
    return lines


def figure(result: dict, path) -> list:
    return [plot_tether_stability(result, path)]


CASE = Case("tether-stability", "tethered walls (FFT solver): largest stable dt and wall slip "
            "against the tether stiffness", Options, run, summary, figure, check)
