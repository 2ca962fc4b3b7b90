"""How stiff is stiff enough: the single red cell in shear (``rbc-shear``) over a range of area
moduli K (the seed's Table I has K = 5e2 dyn/cm, K/G = 8.3e4), with the largest stable dt of
each beside it; then the marker spacing (h/2, the seed's rule, against h) at one K.

    ibframe validate rbc-stiffness --solver lbm --json results/rbc_stiffness_lbm.json

For each K: the inclination, axis ratio, tank-treading period and perimeter strain of the run,
their differences from the stiffest run, and the largest stable dt measured by bisection (short
trials, as ``stiff-membrane`` does) beside the estimate c sqrt(rho h^3 / E). The smallest K whose
inclination, axis ratio and period are all within 2 % of the stiffest run's is the candidate for
the 'reduced' preset (``structures.membrane.RBC_PRESETS``).
"""
from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from ibframe.errors import IbframeWarning

from ..base import Case, Integer, OutputPath, Reals, Real, RunRows, SolverName, Switch, Threads, \
    options, plan_steps, solver_settings
from . import _cell_motion as cm
from ._common import log_bisect, trial_is_stable
from . import rbc_shear as rs

#: the tolerance [relative] within which a softer cell counts as converged (the issue's 2 %)
TOLERANCE = 0.02
#: the quantities compared with the stiffest run
COMPARED = ("inclination_deg", "axis_ratio", "tank_treading_period_s")


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    area_moduli: Reals(gt=0, unit="dyn/cm", example="500,100,20,4,0.8", at_least=2,
                       purpose="area moduli to compare") = (20.0, 4.0, 0.8, 0.16, 0.03)
    """Skalak K values [dyn/cm], written without the unit, at least two, each once: one run
    each. Default 20,4,0.8,0.16,0.03 (K/G = 3333 down to 5, where the perimeter strain passes
    a few percent; the seed's 500, K/G = 8.3e4, takes 5x the steps of K = 20: dt ~ 1 /
    sqrt(K))."""
    marker_spacings: Reals(gt=0, example="0.5,1") = (0.5, 1.0)
    """Marker spacings (units of h) compared at --spacing-modulus; the first is the one the K
    sweep uses. Default 0.5,1."""
    spacing_modulus: Real(gt=0) = 4.0
    """K [dyn/cm] of the marker-spacing runs (a run of the K sweep with the same K and the
    first spacing is reused). Default 4."""
    points: Integer(ge=10, le=200) = 30
    """Lattice points along the cell's axis (h = 8 um / points). Default 30 (at 20 the cell
    tumbles where at 30 and 40 it tank-treads)."""
    confinement: Real(ge=1.5, le=20) = 5.0
    """Wall distance in cell diameters (rbc-shear's --confinement). Default 5."""
    t_end: rs._optional(rs.Time(gt=0)) = None
    """Simulated time of each run. Default 60 ms."""
    dt: rs._optional(rs.Time(gt=0)) = None
    """One time step for every run, e.g. '20 ns' (it must be below the stiffest K's limit), so
    that the runs differ in K alone. Default: each K's own automatic dt (rbc-shear's: 0.7 of
    its explicit-IB limit, at most the seed's tau), what a run with that K would use."""
    shear_rate: Real(gt=0, le=1e5) = 1200.0
    """Shear rate [1/s]. Default 1200."""
    stability_steps: Integer(ge=100) = 2000
    """Steps of each stability trial of the dt bisection. Default 2000."""
    measure_stability: Switch() = True
    """Measure each K's largest stable dt by bisection (8 trials). Default true."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""
    rows: OutputPath() = None
    """JSON-lines file that keeps each run as it ends; rerun with the same file and the runs
    already in it are read back, not repeated (what a killed sweep resumes from). Default:
    none."""


def _shear_options(o: Options, K: float, spacing: float) -> rs.Options:
    return rs.Options(solver=o.solver, points=o.points, t_end=o.t_end or 0.06,
                      confinement=o.confinement,
                      shear_rate=o.shear_rate, area_modulus=K, marker_spacing=spacing,
                      dt=o.dt, threads=o.threads)


def largest_stable_dt(so: rs.Options, steps: int, iterations: int = 8) -> dict:
    """Bisection in log dt between 1/30 and 3 times the estimate c sqrt(rho h^3 / E) with
    ``steps``-step trials (stable: no guard trips and the area changes by less than 10 %)."""
    from ibframe.scene import load_scene
    from ibframe.simulation import build

    s = rs.settings(so)
    raw = rs.scene(so, s)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        est = build(load_scene(raw)).membrane_dt_limit()[0]

    def stable(dt):
        trial = cm.shear_scene("trial", so.solver, so.shear_rate, s["points"], s["confinement"],
                               steps * dt, dt, s["cell"], so.delta, so.threads)
        trial.setdefault("ib", {})["guard_interval"] = 10
        return trial_is_stable(trial, f"stability dt={dt:.3g}")

    a, b = log_bisect(stable, est / 30, est * 3, iterations)
    return {"dt_max_s": a, "bracket": [a, b], "estimate_s": est, "trial_steps": steps}


def run(o: Options) -> dict:
    rows, spacing_rows = [], []
    kept = RunRows(o.rows, added=rs.ADDED_SETTINGS)
    Ks = sorted(o.area_moduli, reverse=True)
    for K in Ks:
        rows.append(_one(o, K, o.marker_spacings[0], o.measure_stability, kept))
    ref = rows[0]
    for r in rows:
        r["relative_to_stiffest"] = {k: _rel(r[k], ref[k]) for k in COMPARED}
        r["within_tolerance"] = all(v is not None and abs(v) <= TOLERANCE
                                    for v in r["relative_to_stiffest"].values())
    converged = [r for r in rows if r["within_tolerance"]]
    softest = min(converged, key=lambda r: r["K_dyn_cm"]) if converged else None
    for sp in o.marker_spacings:
        same = [r for r in rows if r["K_dyn_cm"] == o.spacing_modulus
                and sp == o.marker_spacings[0]]
        spacing_rows.append(dict(same[0]) if same else _one(o, o.spacing_modulus, sp, False,
                                                                kept))
    base = spacing_rows[0]
    for r in spacing_rows:
        r["relative_to_first"] = {k: _rel(r[k], base[k]) for k in COMPARED}
    return {"case": "rbc-stiffness", "solver": o.solver, "points": o.points,
            "confinement": o.confinement, "t_end_s": o.t_end or 0.06,
            "shear_rate_1_s": o.shear_rate, "tolerance": TOLERANCE, "runs": rows,
            "softest_within_tolerance_dyn_cm": softest["K_dyn_cm"] if softest else None,
            "spacing_runs": spacing_rows, "spacing_modulus_dyn_cm": o.spacing_modulus,
            "runs_read_back": kept.reused}


def _rel(a, b):
    if a is None or b is None or b == 0:
        return None
    return (a - b) / abs(b)


_KEEP = ("regime", "inclination_deg", "swing_deg", "axis_ratio", "axis_ratio_moments",
         "tank_treading_period_s", "tumbling_period_s", "periods_averaged", "area_drift",
         "perimeter_drift", "dt_s", "dt_rule", "steps", "t_end_s", "wall_seconds",
         "simulated_ms_per_wall_hour", "n_markers", "marker_spacing", "h_m", "moduli",
         "shear_rate_measured_1_s", "warnings", "turned_deg", "per_period", "series")


def _one(o: Options, K: float, spacing: float, stability: bool, kept: RunRows) -> dict:
    so = _shear_options(o, K, spacing)
    key = {"run": {k: v for k, v in dataclasses.asdict(so).items() if k != "threads"},
           "stability_steps": o.stability_steps if stability else None,
           **solver_settings(o.solver)}
    row = kept.get(key)
    if row is not None:
        return dict(row)
    s = rs.settings(so)
    raw = rs.scene(so, s)
    from ibframe.scene import load_scene, steps_of
    plan_steps(steps_of(load_scene(raw))[0])
    sim, series, wall, warns = cm.run_cell(raw, f"{o.solver} K={K:g} s={spacing:g}",
                                           1.0 / (cm.SAMPLES_PER_STRAIN * o.shear_rate))
    full = rs.run_result(so, s, sim, series, wall, warns)
    row = {k: full[k] for k in _KEEP}
    row["K_dyn_cm"] = K
    row["K_over_G"] = full["moduli"]["K_over_G"]
    row["perimeter_strain_mean"] = float(np.mean(np.abs(series["perimeter"]
                                                         / series["perimeter"][0] - 1)))
    if stability:
        row["stability"] = largest_stable_dt(so, o.stability_steps)
    return dict(kept.put(key, row))


def check(o: Options) -> None:
    """Refuse, before any work, what rbc-shear would refuse for any of the runs (a --dt above
    the stiffest K's limit, a grid the solver cannot plan, ...)."""
    for K in o.area_moduli:
        rs.check(_shear_options(o, K, o.marker_spacings[0]))
    for sp in o.marker_spacings[1:]:
        rs.check(_shear_options(o, o.spacing_modulus, sp))


def _scatter(x: dict) -> str:
    """'; one period's scatter ...': the standard deviation of the single periods' means
    relative to their mean (inclination, axis ratio), where two or more periods were averaged."""
    pp = x.get("per_period") or {}
    if len(pp.get("period_s") or []) < 2 or not pp.get("inclination_deg"):
        return ""
    rel = [float(np.std(pp[k], ddof=1) / abs(np.mean(pp[k])))
           for k in ("inclination_deg", "axis_ratio", "period_s")]
    return ("; one period's scatter: inclination {:.2g} %, axis ratio {:.2g} %, period {:.2g} %"
            .format(*(100 * v for v in rel)))


def summary(r: dict) -> list[str]:
    lines = [f"  {r['solver']}, {r['points']} points, walls {r.get('confinement', 5.0):g} "
             f"diameters apart, {r['shear_rate_1_s']:g} 1/s:"]
    for x in r["runs"]:
        rel = x["relative_to_stiffest"]
        st = x.get("stability")
        lines.append(
            f"  K = {x['K_dyn_cm']:g} dyn/cm (K/G {x['K_over_G']:.3g}): {rs.describe(x)}; "
            f"perimeter strain max {100 * x['perimeter_drift']:.3g} %; vs stiffest: "
            + ", ".join(f"{k.split('_')[0]} {100 * v:+.2f} %" if v is not None else f"{k} -"
                        for k, v in rel.items())
            + _scatter(x)
            + (f"; stable dt {st['dt_max_s']:.3g} s (estimate {st['estimate_s']:.3g})"
               if st else "") + f"; run dt {x['dt_s']:.3g} s, {x['wall_seconds']:.0f} s wall")
    lines.append(f"  softest K within {100 * r['tolerance']:g} % of the stiffest: "
                 f"{r['softest_within_tolerance_dyn_cm']} dyn/cm")
    for x in r["spacing_runs"]:
        rel = x["relative_to_first"]
        lines.append(f"  marker spacing {x['marker_spacing']:g} h ({x['n_markers']} markers): "
                     f"{rs.describe(x)}; vs first: "
                     + ", ".join(f"{k.split('_')[0]} {100 * v:+.2f} %" if v is not None
                                 else f"{k} -" for k, v in rel.items())
                     + f"; {x['wall_seconds']:.0f} s wall")
    return lines


def figure(result: dict, path) -> list:
    from ..plots import plot_rbc_stiffness
    return [plot_rbc_stiffness(result, path)]


CASE = Case("rbc-stiffness", "the single red cell over the area modulus K (and the marker "
            "spacing): how the answer converges as K/G grows, beside each K's stable dt",
            Options, run, summary, figure, check)
