"""One red cell in simple shear (Crowl & Fogelson 2010, section 4.1, Fig. 5): does it tank-tread,
at what inclination and axis ratio, with what period; against the seed's 17 deg and 5.3 : 1 and
Sui et al.'s about 15 deg and 5 : 1.

    ibframe validate rbc-shear --solver lbm --json results/rbc_shear_lbm.json
    ibframe validate rbc-shear --solver fftns --quick --json results/rbc_shear_fftns_quick.json

The cell has the biconcave rest shape (eq. 14-15) and the moduli of a named preset
(``structures.membrane.RBC_PRESETS``; each modulus can be set on its own), at the centre of a
Couette channel; how the time series are read is in :mod:`validation.cases._cell_motion`.
"""
from __future__ import annotations

import math
from typing import Annotated, Optional

from pydantic import BeforeValidator

from structures.membrane import DYN_CM, DYN_PER_CM, RBC_PRESETS

from ..base import (SOLVER_SETTINGS_ADDED, Case, Choice, Integer, OptionError, Real, SolverName,
                    Switch, Threads, Time, options, plan_steps)
from . import _cell_motion as cm
from ._common import check_scenes

#: what the cell is compared with (report; the cases do not tune to them)
REFERENCES = {
    "seed": {"inclination_deg": 17.0, "axis_ratio": 5.3,
             "source": "Crowl & Fogelson 2010, Fig. 5 (LBM-IB, ~40 points along the axis)"},
    "sui": {"inclination_deg": 15.0, "axis_ratio": 5.0,
            "source": "Sui et al. 2007 as the seed quotes them (no bending; 'about')"},
}

#: --quick: coarser, narrower and shorter than the default (26 points along the axis instead of
#: 40, walls 2.5 diameters apart instead of 5, 40 ms instead of 100 ms; at 24 points and below
#: the LBM's cell tumbles where at 25 and more it tank-treads: README, "One red cell")
QUICK = {"points": 26, "t_end": 0.04, "confinement": 2.5}
DEFAULT = {"points": 40, "t_end": 0.1, "confinement": 5.0}


def _optional(inner):
    """``inner`` (an Annotated option type) that also takes None: 'not given'."""
    validate = inner.__metadata__[0].func

    def _v(v):
        return None if v is None else validate(v)

    return Annotated[Optional[inner.__origin__], BeforeValidator(_v)]


def _delta_names():
    from ibframe.delta import DELTA_KERNELS
    return tuple(DELTA_KERNELS)


def _scheme_names() -> tuple:
    from ibframe.stepping import available_schemes
    return tuple(available_schemes())


#: settings added to Options after rows of the many-run cases (rbc-stiffness, rbc-regimes)
#: were first kept, with the value those rows ran at (validation.base.RunRows' ``added``)
ADDED_SETTINGS = {"scheme": "explicit", "advection": True, **SOLVER_SETTINGS_ADDED}


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    quick: Switch() = False
    """A coarser, narrower, shorter run: 26 points along the axis (h = 0.31 um), walls 2.5
    diameters apart and 40 ms instead of 40 points (h = 0.2 um), 5 diameters and 100 ms;
    --points, --confinement and --t-end, when given, win. Default false."""
    points: _optional(Integer(ge=10, le=200)) = None
    """Lattice points along the undeformed major axis (10..200): h = 8 um / points. Default 40
    (the seed's Fig. 5), 26 with --quick."""
    t_end: _optional(Time(gt=0)) = None
    """Simulated time, e.g. '100 ms'. Default 100 ms (40 ms with --quick)."""
    dt: _optional(Time(gt=0)) = None
    """Time step, e.g. '20 ns'. Default: 0.7 of the estimated explicit-IB limit c sqrt(rho h^3 / E),
    and on the LBM at most the seed's tau = 4.03, on the FFT solver a wall Courant number of
    0.1."""
    shear_rate: Real(gt=0, le=1e5) = 1200.0
    """Shear rate [1/s] of the walls (written without the unit). Default 1200."""
    confinement: _optional(Real(ge=1.5, le=20)) = None
    """Wall distance over the cell's diameter (8 um), 1.5..20. Default 5 (walls 40 um apart),
    2.5 with --quick."""
    preset: Choice(*RBC_PRESETS) = "reduced"
    """Red-cell moduli by name (structures.membrane.RBC_PRESETS): 'seed' is Table I, 'reduced'
    the same with a smaller K. Default reduced (with 'seed' the default run takes about 11x
    the steps: dt ~ 1 / sqrt(K))."""
    area_modulus: _optional(Real(gt=0)) = None
    """Skalak K [dyn/cm] instead of the preset's (written without the unit)."""
    shear_modulus: _optional(Real(gt=0)) = None
    """Skalak G [dyn/cm] instead of the preset's."""
    bending_modulus: _optional(Real(ge=0)) = None
    """Bending modulus E_B [dyn cm] instead of the preset's, e.g. 3e-11."""
    marker_spacing: Real(gt=0, le=2) = 0.5
    """Marker spacing in units of h (0 < s <= 2). Default 0.5 (the seed's rule)."""
    delta: Choice(*_delta_names()) = "peskin4"
    """Delta kernel (a registered one). Default peskin4 (the scenes' default; the seed's eq. 10
    is cosine4)."""
    angle_deg: Real(ge=-90, le=90) = 0.0
    """The cell's starting angle [deg] against the flow. Default 0."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""
    scheme: Choice(*_scheme_names()) = "explicit"
    """IB time scheme (a registered one). Default explicit; implicit (the FFT solver in Stokes
    mode, the LBM in float64) takes a --dt far above the explicit limit."""
    advection: Switch() = True
    """FFT solver: keep the advection term (true, the default) or solve Stokes flow (false;
    the implicit scheme always does, so compare it with an explicit run at false)."""


def settings(o: Options) -> dict:
    """The options with the --quick and automatic values filled in: points, t_end, the cell
    table, dt and what set it."""
    base = QUICK if o.quick else DEFAULT
    points = o.points if o.points is not None else base["points"]
    t_end = o.t_end if o.t_end is not None else base["t_end"]
    conf = o.confinement if o.confinement is not None else base["confinement"]
    cell = cell_table(o)
    if o.dt is not None:
        dt, why = o.dt, "--dt"
    else:
        dt, why = cm.auto_dt(o.solver, o.shear_rate, points, conf, cell, o.delta)
    return {"points": points, "t_end": t_end, "confinement": conf, "cell": cell, "dt": dt,
            "dt_rule": why}


def cell_table(o: Options) -> dict:
    """The scene's [[cells]] table (without its centre) of the options' red cell."""
    m = dict(RBC_PRESETS[o.preset])
    for key, unit in (("area_modulus", DYN_PER_CM), ("shear_modulus", DYN_PER_CM),
                      ("bending_modulus", DYN_CM)):
        v = getattr(o, key)
        if v is not None:
            m[key] = v * unit
    return {"kind": "rbc", "angle_deg": o.angle_deg, "marker_spacing": o.marker_spacing,
            "shear_modulus": f"{m['shear_modulus']!r} N/m",
            "area_modulus": f"{m['area_modulus']!r} N/m",
            "bending_modulus": f"{m['bending_modulus']!r} N*m"}


def scene(o: Options, s: "dict | None" = None) -> dict:
    from ._common import stokes_if_needed
    s = s or settings(o)
    raw = cm.shear_scene("rbc_shear", o.solver, o.shear_rate, s["points"], s["confinement"],
                         s["t_end"], s["dt"], s["cell"], o.delta, o.threads)
    raw["ib"] = dict(raw.get("ib", {}), scheme=o.scheme)
    if o.solver == "fftns" and not o.advection:
        raw["fftns"] = dict(raw.get("fftns", {}), advection=False)
    return stokes_if_needed(raw, o.solver, o.scheme)


def check(o: Options) -> None:
    """Refuse, before any work: a run shorter than a step, a dt above the cell's estimated
    explicit-IB limit, a scene the solver refuses (e.g. an LBM Mach number above 0.3)."""
    from ibframe.errors import SceneError
    try:
        s = settings(o)        # its automatic dt builds the scene once
    except SceneError as exc:
        base = QUICK if o.quick else DEFAULT
        raise OptionError(f"--points {o.points or base['points']}, --confinement "
                          f"{o.confinement or base['confinement']:g} (--solver {o.solver}): the "
                          f"run's scene is refused: {exc}") from None
    if s["t_end"] < s["dt"]:
        raise OptionError(f"--t-end {s['t_end']:g} s is shorter than one time step "
                          f"({s['dt']:g} s): --t-end must be >= the step")

    def stable(sim, flags):
        lim = sim.membrane_dt_limit()
        if lim is not None and s["dt"] > lim[0] and o.scheme == "implicit":
            raise OptionError(f"--dt {s['dt']:g} s is above the largest dt measured stable for "
                              f"the implicit IB step on {lim[1]}, {lim[0]:.3g} s: --dt must be "
                              f"<= {lim[0]:.3g} s")
        if lim is not None and s["dt"] > lim[0]:
            raise OptionError(f"--dt {s['dt']:g} s is above the estimated explicit-IB limit of "
                              f"the cell, {lim[0]:.3g} s (c sqrt(rho h^3 / E); the run would blow up): "
                              f"--dt must be <= {lim[0]:.3g} s (or lower --area-modulus, or "
                              f"--scheme implicit)")

    check_scenes([(scene(o, s), f"--points {s['points']}")],
                 f"--solver {o.solver}, --shear-rate {o.shear_rate:g}", inspect=stable)


def _decimate(series: dict, n: int = 1500) -> dict:
    k = max(1, math.ceil(len(series["t"]) / n))
    return {key: v[::k].tolist() for key, v in series.items()}


def run(o: Options) -> dict:
    """One run (module docstring); the result's keys are listed in ``RESULT_KEYS``."""
    s = settings(o)
    raw = scene(o, s)
    from ibframe.scene import load_scene, steps_of
    plan_steps(steps_of(load_scene(raw))[0])
    sim, series, wall, warns = cm.run_cell(raw, f"{o.solver} {s['points']} points",
                                           1.0 / (cm.SAMPLES_PER_STRAIN * o.shear_rate))
    res = run_result(o, s, sim, series, wall, warns)
    return res


def run_result(o, s, sim, series, wall, warns) -> dict:
    """The JSON-ready result of one single-cell run (shared with the sweeps)."""
    a = cm.analyse(series)
    h = sim.solver.ib_grid.h
    t = float(sim.solver.t)
    c = sim.cells.cells[0]
    # the tracked marker's path over the last averaged period (or the last 10 % of the run)
    t_s = series["t"]
    t0 = a["window_s"][1] - (a["tank_treading_period_s"] or a["tumbling_period_s"] or 0) \
        if a["window_s"] else 0.9 * t_s[-1]
    m = t_s >= t0
    X = sim.cells.unwrapped(sim.structures.X, 0)
    res = {"case": "rbc-shear", "solver": o.solver, "quick": o.quick, "points": s["points"],
           "h_m": h, "confinement": s["confinement"], "width_m": sim.scene.domain.width,
           "length_m": sim.scene.domain.length, "shear_rate_1_s": o.shear_rate,
           "shear_rate_measured_1_s": cm.measured_shear_rate(sim),
           "delta": o.delta, "preset": o.preset, "marker_spacing": o.marker_spacing,
           "scheme": sim.scene.ib.scheme,
           "advection": bool(getattr(sim.solver.config, "advection", True)),
           "n_markers": int(sim.cells.n_markers),
           "moduli": {"shear_modulus_N_m": c.shear_modulus, "area_modulus_N_m": c.area_modulus,
                      "bending_modulus_N_m": c.bending_modulus,
                      "K_over_G": c.area_modulus / c.shear_modulus},
           "capillary_number": (sim.scene.fluid.viscosity * o.shear_rate * cm.RBC_DIAMETER / 2
                                / c.shear_modulus),
           "dt_s": s["dt"], "dt_rule": s["dt_rule"], "steps": int(sim.solver.step_count),
           "t_end_s": t, **a,
           "wall_seconds": wall, "threads": int(sim.threads),
           "simulated_ms_per_wall_hour": 1e3 * t / wall * 3600 if wall > 0 else None,
           "references": REFERENCES, "warnings": warns,
           "series": _decimate(series),
           "outline_m": [X[:, 0].tolist(), X[:, 1].tolist()],
           "marker_path_m": [(series["cx"][m] + series["mx"][m]).tolist(),
                             (series["cy"][m] + series["my"][m]).tolist()],
           "field": cm.field_sample(sim, o.shear_rate)}
    res["compared"] = compare(res)
    return res


def compare(res: dict) -> dict:
    """How far the run is from each reference: inclination [deg] and axis ratio, differences
    (ours - theirs); null where the run did not tank-tread."""
    out = {}
    for key, ref in REFERENCES.items():
        inc = res["inclination_deg"]
        out[key] = {"inclination_deg": None if inc is None else inc - ref["inclination_deg"],
                    "axis_ratio": (res["axis_ratio"] - ref["axis_ratio"]
                                   if res["regime"] == "tank-treading" else None)}
    return out


def describe(r: dict) -> str:
    """One line: regime and the numbers that matter."""
    if r["regime"] == "tank-treading":
        return (f"tank-treading, inclination {r['inclination_deg']:.1f} deg (swing "
                f"{r['swing_deg']:.1f}), axis ratio {r['axis_ratio']:.2f} : 1 (moments "
                f"{r['axis_ratio_moments']:.2f}), period {1e3 * r['tank_treading_period_s']:.2f}"
                f" ms over {r['periods_averaged']}")
    if r["regime"] == "tumbling" and r["tumbling_period_s"] is None:
        return (f"tumbling (the axis turned {r['turned_deg']:.0f} deg, no whole half-turn after "
                f"the transient: run longer for its period), axis ratio {r['axis_ratio']:.2f}")
    if r["regime"] == "tumbling":
        return (f"tumbling, half-turn period {1e3 * r['tumbling_period_s']:.2f} ms over "
                f"{r['periods_averaged']}, axis ratio {r['axis_ratio']:.2f}")
    return (f"undetermined (the axis turned {r['turned_deg']:.0f} deg and the marker did not go "
            "round: run longer)")


def summary(r: dict) -> list[str]:
    lines = [f"  {r['solver']}, h = {r['h_m'] * 1e6:.3g} um ({r['points']} points), walls "
             f"{r['confinement']:g} diameters apart, {r['shear_rate_1_s']:g} 1/s (measured "
             f"{r['shear_rate_measured_1_s']:.4g}), K/G = {r['moduli']['K_over_G']:.3g}, "
             f"dt = {r['dt_s']:.3g} s ({r['dt_rule']}), {r['steps']} steps",
             f"  {describe(r)}",
             f"  area drift {100 * r['area_drift']:.3g} %, perimeter drift "
             f"{100 * r['perimeter_drift']:.3g} %; {r['wall_seconds']:.0f} s wall, "
             f"{r['simulated_ms_per_wall_hour']:.4g} simulated ms per wall hour"]
    for key, ref in REFERENCES.items():
        d = r["compared"][key]
        if d["inclination_deg"] is not None:
            lines.append(f"  vs {key} ({ref['inclination_deg']:g} deg, {ref['axis_ratio']:g} : 1):"
                         f" inclination {d['inclination_deg']:+.1f} deg, axis ratio "
                         f"{d['axis_ratio']:+.2f}")
    return lines


def figure(result: dict, path) -> list:
    from ..plots import plot_cell_shear
    return plot_cell_shear(result, path)


CASE = Case("rbc-shear", "one red cell in simple shear (the seed's Fig. 5): regime, inclination, "
            "axis ratio, tank-treading period against the seed and Sui et al.", Options, run,
            summary, figure, check)
