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

from ..base import Case, Choice, Integer, Integers, Reals, options
from ..plots import plot_tether_stability
from ._common import CF2010_SHEAR_RATE, MU, NU, RHO, WIDTH_UM, channel_scene


@options
class Options:
    solver: Choice("fftns") = "fftns"
    """Fluid solver: fftns (the solver whose walls are tethered markers; the default)."""
    resolutions: Integers(ge=4, example="16,32") = (32,)
    """Rows across the channel, e.g. 16,32; the slip study runs on the last. Default 32."""
    stiffnesses: Reals(gt=0, unit="N/m^3", example="1e8,1e9,1e10,1e11") = (1e8, 1e9, 1e10, 1e11)
    """Tether stiffnesses kappa [N/m^3], written without the unit. Default 1e8,1e9,1e10,1e11."""
    steps: Integer(ge=50) = 1500
    """Steps of each stability trial (a trial is unstable when a wall marker strays by h/2).
    Default 1500."""
    iterations: Integer(ge=1) = 14
    """Bisection steps in log dt between 1e-10 s and 1e-4 s per (grid, stiffness). Default 14."""


def tether_scene(n, dt, steps, stiffness, solver="fftns"):
    """Start-up Poiseuille flow in a channel of n rows with tethered walls of this stiffness
    [N/m^3], Stokes flow, ``steps`` steps of dt [s]."""
    raw = channel_scene("poiseuille", n, solver, 1.0, "bgk", 0.1, 4, "float64")
    raw["time"] = {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"}
    raw["fftns"] = {"tether_stiffness": f"{stiffness!r} N/m^3", "advection": False}
    return load_scene(raw)


def _wall_displacement(sim) -> float:
    reps = sim.structures.reports(sim.solver.t)
    return max(r["max_displacement_m"] for r in reps.values())


def tether_run_is_stable(n, dt, stiffness, steps=1500, solver="fftns") -> bool:
    """Run ``steps`` steps of start-up Poiseuille flow; unstable if a wall marker ends up
    non-finite or displaced by more than h/2 from its target."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)  # probing past the limit on purpose
        sim = build(tether_scene(n, dt, steps, stiffness, solver))
    h = sim.solver.ib_grid.h

    def check(s):
        d = _wall_displacement(s)
        if not (np.isfinite(d) and d < 0.5 * h):
            s.stop("a wall marker left its target by h/2 or more")

    sim.add_callback(check, IterationInterval(50))
    with np.errstate(all="ignore"):
        try:
            res = sim.run(progress=False, output=False)
        except SimulationError:          # the guard saw non-finite markers or fluid first
            return False
    return res.stopped is None


def largest_stable_dt(n, stiffness, lo=1e-10, hi=1e-4, iterations=14, solver="fftns",
                      steps=1500) -> float:
    """Bisection in log dt for the largest stable time step (relative bracket (hi/lo)^(2^-it))."""
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        if tether_run_is_stable(n, mid, stiffness, steps=steps, solver=solver):
            lo = mid
        else:
            hi = mid
    return lo


def run(o: Options) -> dict:
    """For each grid and tether stiffness kappa, the largest stable dt (bisection) and its ratio
    to sqrt(rho h / kappa); then, at a dt stable for every kappa, the steady profile error, the
    wall markers' displacement and slip velocity against kappa (expected displacement: the wall
    traction mu gamma over kappa)."""
    solver, resolutions, stiffnesses = o.solver, tuple(o.resolutions), tuple(o.stiffnesses)
    rows = []
    for n in resolutions:
        h = WIDTH_UM * 1e-6 / n
        for k in stiffnesses:
            dtmax = largest_stable_dt(n, k, iterations=o.iterations, solver=solver, steps=o.steps)
            rows.append({"n": n, "h_m": h, "stiffness_N_m3": k, "dt_max_s": dtmax,
                         "coefficient": dtmax / math.sqrt(RHO * h / k)})
    coeffs = [r["coefficient"] for r in rows]
    # slip and error against stiffness, finest grid, dt = half the smallest limit
    n = resolutions[-1]
    dt = 0.5 * min(r["dt_max_s"] for r in rows if r["n"] == n)
    W = WIDTH_UM * 1e-6
    steps = int(round(2.0 * W * W / NU / dt))
    slip = []
    for k in stiffnesses:
        sim = build(tether_scene(n, dt, steps, k, solver))
        sim.run(progress=False, output=False)
        reps = sim.structures.reports(sim.solver.t)
        slip.append({"stiffness_N_m3": k, "profile_error": sim.profile_error(),
                     "max_displacement_m": max(r["max_displacement_m"] for r in reps.values()),
                     "max_slip_velocity_m_s": max(r["max_slip_velocity_m_s"] for r in reps.values()),
                     "expected_displacement_m": MU * CF2010_SHEAR_RATE / k})
    return {"case": "tether-stability", "solver": solver, "stability": rows,
            "dt_coefficient_min": min(coeffs), "dt_coefficient_max": max(coeffs),
            "law": "dt_max = C sqrt(rho h / kappa)", "slip": slip, "slip_dt_s": dt,
            "parameters": {"wall_shear_rate_1_s": CF2010_SHEAR_RATE, "width_m": W,
                           "delta": sim.scene.ib.delta,
                           "marker_spacing_h": sim.scene.solver_options.marker_spacing,
                           "advection": sim.scene.solver_options.advection,
                           "steps_per_trial": o.steps}}


def summary(result: dict) -> list[str]:
    lines = [f"  {r['n']} rows, kappa = {r['stiffness_N_m3']:.3g} N/m^3: largest stable dt "
             f"= {r['dt_max_s']:.3g} s = {r['coefficient']:.3f} sqrt(rho h / kappa)"
             for r in result["stability"]]
    lines += [f"  kappa = {r['stiffness_N_m3']:.3g} N/m^3: profile error {r['profile_error']:.3e}, "
              f"wall displacement {r['max_displacement_m']:.3e} m, slip velocity "
              f"{r['max_slip_velocity_m_s']:.3e} m/s" for r in result["slip"]]
    return lines


def figure(result: dict, path) -> list:
    return [plot_tether_stability(result, path)]


CASE = Case("tether-stability", "tethered walls (FFT solver): largest stable dt and wall slip "
            "against the tether stiffness", Options, run, summary, figure)
