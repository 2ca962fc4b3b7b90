"""A platelet in shear: its largest deviation from a circle at several shear rates against the
< 1 % of Crowl & Fogelson 2010, section 3.2.

    ibframe validate platelet-shear --solver lbm --json results/platelet_lbm.json
"""
from __future__ import annotations

import math
import time
import warnings

import numpy as np

from ibframe.errors import IbframeWarning
from ibframe.scene import load_scene
from ibframe.simulation import TimeInterval, build

from ..base import Case, OptionError, Reals, SolverName, Time, options, plan_steps, run_sim
from ._common import CASE_MAX_MACH, CF2010_H, check_scenes, shear_cell_scene

#: radius R [m] of the platelet the scene builds (a cell of kind 'platelet' without a diameter:
#: a 2 um circle, ``structures.shapes.rest_shape``)
PLATELET_RADIUS = 1e-6


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    shear_rates: Reals(gt=0, unit="1/s", example="100,600,1200") = (100.0, 600.0, 1200.0)
    """Shear rates [1/s], written without the unit, each once, one run each (LBM: the walls'
    lattice Mach number at --dt must stay <= 0.3). Default 100,600,1200."""
    t_end: Time(gt=0) = 2e-4
    """Simulated time of each run, e.g. '0.2 ms' or 2e-4 (seconds). Default 2e-4 s (about 17
    membrane relaxation times mu R / S)."""
    dt: Time(gt=0) = 2e-8
    """Time step, e.g. '20 ns' or 2e-8 (seconds), <= --t-end and <= the platelet's estimated
    explicit-IB limit. Default 2e-8 s (Crowl & Fogelson's)."""


def shape_deviation(sim) -> tuple[float, float]:
    """(max |r_k - r_mean| / r_mean over the markers, axis ratio - 1) of the platelet now."""
    X = sim.cells.unwrapped(sim.structures.X, 0)
    r = np.hypot(X[:, 0] - X[:, 0].mean(), X[:, 1] - X[:, 1].mean())
    return (float(np.max(np.abs(r / r.mean() - 1))),
            float(sim.cells.diagnostics(sim.structures.X)["axis_ratio"][0] - 1))


def _scene(o: Options, g: float) -> dict:
    return shear_cell_scene("platelet_shear", o.solver, g, o.dt, o.t_end, {"kind": "platelet"})


def check(o: Options) -> None:
    """Refuse, before any work: a run shorter than one step; a shear rate whose walls move
    the LBM at a lattice Mach number above 0.3; a dt above the platelet's estimated explicit-IB
    limit c sqrt(rho h^3 / E) (the run would blow up); a scene the solver cannot build."""
    from ibframe.flow import drive_of
    from ibframe.scene import load_scene

    if o.t_end < o.dt:
        raise OptionError(f"--t-end {o.t_end:g} s is shorter than one time step (--dt "
                          f"{o.dt:g} s): --t-end must be >= --dt")
    if o.solver == "lbm":
        for g in o.shear_rates:
            u = drive_of(load_scene(_scene(o, g))).u_max
            ma = u * o.dt * math.sqrt(3.0) / CF2010_H
            if ma > CASE_MAX_MACH:
                raise OptionError(
                    f"--shear-rates {g:g} with --dt {o.dt:g} s moves the walls at {u:.3g} m/s, a "
                    f"lattice Mach number {ma:.3g} for the LBM (Ma = u dt sqrt(3) / h): must "
                    f"be <= {CASE_MAX_MACH:g}, so --shear-rates must be <= "
                    f"{g * CASE_MAX_MACH / ma:.4g} 1/s at this --dt (or use a smaller --dt)")

    def stable(sim, flags):
        limit = sim.membrane_dt_limit()
        if limit is not None and o.dt > limit[0]:
            raise OptionError(f"--dt {o.dt:g} s is above the estimated explicit-IB limit of "
                              f"the platelet, {limit[0]:.3g} s (c sqrt(rho h^3 / E); the run would blow "
                              f"up): --dt must be <= {limit[0]:.3g} s")

    check_scenes(((_scene(o, g), f"--shear-rates {g:g}") for g in o.shear_rates),
                 f"--solver {o.solver}, --dt {o.dt:g} s", inspect=stable)


def run(o: Options) -> dict:
    """A platelet (2 um circle, Crowl & Fogelson 2010, Table II: S = 1e-1 dyn/cm, EB = 2e-11
    dyn cm, which every platelet takes from ``structures.membrane.PLATELET_DEFAULTS``) at the
    centre of a 10 um Couette channel at the paper's h = 1/7 um (and dt = 2e-8 s), for each shear
    rate: the largest deviation from a circle over the run (:func:`shape_deviation`, measured
    every t_end / 20 and at the end), against the paper's < 1 % (section 3.2); the final values
    are those at the end of the run. t_end = 2e-4 s is about 17 membrane relaxation times
    mu R / S; the capillary number mu gamma R / S takes mu and S from the built scene."""
    solver, t_end, dt = o.solver, o.t_end, o.dt
    plan_steps(len(o.shear_rates) * max(1, math.ceil(t_end / dt - 1e-9)))
    rows = []
    for g in o.shear_rates:
        raw = _scene(o, g)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(load_scene(raw))
        seen = []           # (step, radial deviation, axis ratio - 1)

        def sample(s):
            seen.append((s.solver.step_count, *shape_deviation(s)))

        sim.add_callback(sample, TimeInterval(t_end / 20))
        t0 = time.perf_counter()
        run_sim(sim, f"{solver} {g:g} 1/s", until=t_end)
        if not seen or seen[-1][0] != sim.solver.step_count:
            sample(sim)     # the schedule's period need not divide the run's steps
        dev = max(0.0, max(v[1] for v in seen))
        ar = max(0.0, max(v[2] for v in seen))
        rows.append({"shear_rate_1_s": g, "max_radial_deviation": dev,
                     "max_axis_ratio_minus_1": ar,
                     "final_radial_deviation": seen[-1][1],
                     "final_axis_ratio_minus_1": seen[-1][2],
                     "capillary_number": (sim.scene.fluid.viscosity * g * PLATELET_RADIUS
                                          / sim.cells.cells[0].stiffness),
                     "below_1_percent": bool(dev < 0.01),
                     "wall_seconds": time.perf_counter() - t0, "steps": sim.solver.step_count})
    return {"case": "platelet-shear", "solver": solver, "h_m": CF2010_H, "dt_s": dt,
            "t_end_s": t_end, "results": rows,
            "criterion": "deviation from a circle < 1 % (Crowl & Fogelson 2010, section 3.2)"}


def summary(result: dict) -> list[str]:
    return [f"  {r['shear_rate_1_s']:g} 1/s: largest deviation from a circle "
            f"{100 * r['max_radial_deviation']:.3f} % (axis ratio - 1: "
            f"{100 * r['max_axis_ratio_minus_1']:.3f} %; at the end "
            f"{100 * r['final_radial_deviation']:.3f} %; "
            f"Ca = mu gamma R / S = {r['capillary_number']:.3g}), "
            + ("below" if r["below_1_percent"] else "ABOVE") + " Crowl & Fogelson's 1 %"
            for r in result["results"]]


def figure(result: dict, path) -> list:
    return []   # the result is a table (printed and in the JSON)


CASE = Case("platelet-shear", "a platelet in Couette shear at Crowl & Fogelson's h and dt: "
            "largest deviation from a circle against the paper's 1 %", Options, run, summary,
            figure, check)
