"""The tumbling transition of one red cell in shear (Crowl & Fogelson 2010, section 4.1): a map of
the regime (tank-treading or tumbling) over the bending modulus E_B and the shear rate, against
Sui et al.'s transition near E_B = 3e-11 dyn cm (at their shear rate).

    ibframe validate rbc-regimes --solver lbm --quick --json results/rbc_regimes_lbm_quick.json

Each run starts the cell at 45 degrees to the flow and runs for a fixed strain gamma t. It is
classified from its time series (:mod:`validation.cases._cell_motion`): **tumbling** when the
major axis has turned clockwise by more than 90 degrees (from 45 to below -45: through the
shear's compressional quadrant, where a tank-treading cell never goes); **tank-treading** when,
without that, the tracked marker has gone at least half-way round the cell (its phase about the
axis has fallen by pi); otherwise **undetermined** (a longer --strain decides).

The area modulus is scaled with the shear rate, K = K_1200 gamma / 1200 1/s (K_1200: the preset's
or --area-modulus), which keeps the area strain of the membrane (tension ~ mu gamma R over K) the
same in every run while the softer membranes at low shear rates take a larger stable dt; the
shear-rate-1200 runs have the modulus as given. Each run's K is in the result.
"""
from __future__ import annotations

import math

from structures.membrane import RBC_PRESETS

import dataclasses

from ..base import Case, Choice, Integer, OutputPath, Real, Reals, RunRows, SolverName, Switch, \
    Threads, options, plan_steps, solver_settings
from . import _cell_motion as cm
from . import rbc_shear as rs

#: Sui et al.'s transition (the seed quotes it, section 4.1) [dyn cm]
SUI_TRANSITION_EB = 3e-11
#: the full map and the quick one: bending moduli [dyn cm] and shear rates [1/s]
FULL = {"bending_moduli": (2e-12, 1e-11, 3e-11, 6e-11, 1e-10),
        "shear_rates": (50.0, 150.0, 400.0, 1200.0)}
QUICK = {"bending_moduli": (2e-12, 3e-11, 1e-10), "shear_rates": (600.0, 1200.0)}
#: the quick map's grid (the slow tests' reduced set-up, tests/test_rbc_cases.py)
QUICK_POINTS = 26
#: the strain gamma t of each run (enough for a tumbling cell to turn through 90 degrees, and
#: for a tank-treading membrane to go half-way round)
STRAIN = 20.0
#: the fall of the tracked marker's phase about the axis that counts as tank-treading [rad]
TT_PHASE = math.pi


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    quick: Switch() = False
    """The quick map: E_B 2e-12, 3e-11, 1e-10 dyn cm at 600 and 1200 1/s (6 runs) instead of
    5 x 4, on 26 points instead of 30. Default false."""
    bending_moduli: rs._optional(Reals(gt=0, unit="dyn cm", example="2e-12,3e-11,1e-10")) = None
    """E_B values [dyn cm], each once. Default 2e-12,1e-11,3e-11,6e-11,1e-10 (quick: 2e-12,
    3e-11,1e-10)."""
    shear_rates: rs._optional(Reals(gt=0, unit="1/s", example="300,1200")) = None
    """Shear rates [1/s], each once. Default 50,150,400,1200 (quick: 600,1200)."""
    strain: Real(gt=0) = STRAIN
    """Strain gamma t of each run. Default 20."""
    points: rs._optional(Integer(ge=10, le=200)) = None
    """Lattice points along the cell's axis. Default 30 (h = 0.27 um), 26 with --quick (h = 0.31
    um: at 24 the cell tumbles at the seed's E_B and 1200 1/s, at 25 and more it tank-treads;
    26 costs half of 30)."""
    confinement: Real(ge=1.5, le=20) = 2.5
    """Wall distance over the cell's diameter. Default 2.5 (walls 20 um apart: a quarter of
    rbc-shear's grid)."""
    preset: Choice(*RBC_PRESETS) = "reduced"
    """The red-cell moduli (structures.membrane.RBC_PRESETS) at 1200 1/s. Default reduced."""
    area_modulus: rs._optional(Real(gt=0)) = None
    """K [dyn/cm] at 1200 1/s instead of the preset's."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""
    rows: OutputPath() = None
    """JSON-lines file that keeps each run as it ends; rerun with the same file and the runs
    already in it are read back, not repeated. Default: none."""


def grid(o: Options) -> tuple[tuple, tuple]:
    base = QUICK if o.quick else FULL
    return (o.bending_moduli or base["bending_moduli"], o.shear_rates or base["shear_rates"])


def points_of(o: Options) -> int:
    """The runs' lattice points along the cell's axis (--points, or the default of the map)."""
    return o.points if o.points is not None else (QUICK_POINTS if o.quick else 30)


def _shear_options(o: Options, EB: float, g: float) -> rs.Options:
    K = o.area_modulus if o.area_modulus is not None else \
        RBC_PRESETS[o.preset]["area_modulus"] / 1e-3
    return rs.Options(solver=o.solver, points=points_of(o), t_end=o.strain / g, shear_rate=g,
                      preset=o.preset, area_modulus=K * g / 1200.0, bending_modulus=EB,
                      angle_deg=45.0, confinement=o.confinement, threads=o.threads)


def classify(series: dict) -> dict:
    """regime, turned_deg (clockwise turn of the axis), phase_turns (the tracked marker's fall
    about the axis, in turns) of one run (module docstring)."""
    import numpy as np
    theta = np.unwrap(2 * series["inclination"]) / 2
    psi = np.unwrap(series["marker_angle"]) - theta
    turned = float(theta[0] - theta.min())
    fell = float(psi[0] - psi.min())
    if turned > math.pi / 2:
        regime = "tumbling"
    elif fell >= TT_PHASE:
        regime = "tank-treading"
    else:
        regime = "undetermined"
    return {"regime": regime, "turned_deg": math.degrees(turned),
            "phase_turns": fell / (2 * math.pi)}


def check(o: Options) -> None:
    EBs, gs = grid(o)
    for EB in EBs:
        for g in gs:
            rs.check(_shear_options(o, EB, g))


def run(o: Options) -> dict:
    from ibframe.scene import load_scene, steps_of
    EBs, gs = grid(o)
    kept = RunRows(o.rows, added=rs.ADDED_SETTINGS)
    plans, rows = [], []
    for g in gs:
        for EB in EBs:
            so = _shear_options(o, EB, g)
            s = rs.settings(so)
            plans.append((EB, g, so, s, rs.scene(so, s)))
    todo = []
    for i, p in enumerate(plans):
        key = {**{k: v for k, v in dataclasses.asdict(p[2]).items() if k != "threads"},
               **solver_settings(o.solver)}
        row = kept.get(key)
        if row is None:
            todo.append((i, key, p))
        rows.append(row)
    plan_steps(sum(steps_of(load_scene(p[4]))[0] for _, _, p in todo))
    for i, key, (EB, g, so, s, raw) in todo:
        sim, series, wall, warns = cm.run_cell(raw, f"{o.solver} EB={EB:g} {g:g}/s",
                                               1.0 / (cm.SAMPLES_PER_STRAIN * g))
        c = classify(series)
        a = cm.analyse(series)
        rows[i] = kept.put(key, {
                     "bending_modulus_dyn_cm": EB, "shear_rate_1_s": g, **c,
                     "area_modulus_dyn_cm": so.area_modulus,
                     "final_inclination_deg": a["final_inclination_deg"],
                     "area_drift": a["area_drift"], "perimeter_drift": a["perimeter_drift"],
                     "dt_s": s["dt"], "steps": int(sim.solver.step_count),
                     "t_end_s": float(sim.solver.t), "wall_seconds": wall,
                     "simulated_ms_per_wall_hour": 1e3 * sim.solver.t / wall * 3600,
                     "warnings": warns})
    return {"case": "rbc-regimes", "solver": o.solver, "points": points_of(o), "strain": o.strain,
            "quick": o.quick, "bending_moduli_dyn_cm": list(EBs), "shear_rates_1_s": list(gs),
            "runs": rows, "transition": transition(rows),
            "sui_transition_dyn_cm": SUI_TRANSITION_EB,
            "wall_seconds": sum(r["wall_seconds"] for r in rows), "runs_read_back": kept.reused}


def transition(rows) -> dict:
    """Per shear rate: the largest E_B that tank-treads and the smallest that tumbles (their
    geometric mean: the transition's estimate), or null where the map does not bracket it."""
    out = {}
    for g in sorted({r["shear_rate_1_s"] for r in rows}):
        rr = [r for r in rows if r["shear_rate_1_s"] == g]
        tt = [r["bending_modulus_dyn_cm"] for r in rr if r["regime"] == "tank-treading"]
        tu = [r["bending_modulus_dyn_cm"] for r in rr if r["regime"] == "tumbling"]
        lo, hi = (max(tt) if tt else None), (min(tu) if tu else None)
        out[f"{g:g}"] = {"largest_tank_treading": lo, "smallest_tumbling": hi,
                         "estimate": math.sqrt(lo * hi) if lo and hi and lo < hi else None}
    return out


def summary(r: dict) -> list[str]:
    lines = [f"  {r['solver']}, {r['points']} points, strain {r['strain']:g}:"]
    for x in r["runs"]:
        lines.append(f"  E_B {x['bending_modulus_dyn_cm']:.3g} dyn cm, {x['shear_rate_1_s']:g} "
                     f"1/s (K {x['area_modulus_dyn_cm']:.3g} dyn/cm): {x['regime']} (axis turned "
                     f"{x['turned_deg']:.0f} deg, marker {x['phase_turns']:.2f} turns); "
                     f"{x['wall_seconds']:.0f} s wall")
    for g, t in r["transition"].items():
        lines.append(f"  {g} 1/s: tank-treads up to E_B {t['largest_tank_treading']}, tumbles "
                     f"from {t['smallest_tumbling']} (Sui et al.: {r['sui_transition_dyn_cm']:g})")
    lines.append(f"  total {r['wall_seconds']:.0f} s wall")
    return lines


def figure(result: dict, path) -> list:
    from ..plots import plot_rbc_regimes
    return [plot_rbc_regimes([result], path)]


CASE = Case("rbc-regimes", "the red cell's tank-treading / tumbling map over the bending "
            "modulus and the shear rate, against Sui et al.'s transition", Options, run, summary,
            figure, check)
