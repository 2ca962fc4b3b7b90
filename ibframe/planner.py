"""``ibframe plan SCENE``: what a scene will cost on each solver and IB scheme, and whether it is
stable, before any run.

For every registered solver and IB scheme (or those asked) the scene is built as it would run
(``--set`` overrides applied; the implicit scheme takes the FFT solver in Stokes mode, which it
needs, and says so) and the plan reports:

- the flow's numbers: the shear rate of the scene's developed profile (the walls' for a
  channel), the largest speed, Re = rho u_max W / mu, and per cell kind the capillary number
  Ca = mu gamma a / E_s (a: the cell's radius, E_s its in-plane shear modulus: Skalak G or
  Hooke S); the solver's own numbers (LBM: tau and Mach);
- marker counts, and the memory the build allocated (numpy's allocations, traced);
- every estimated dt limit (:meth:`ibframe.model.Model.stability_limits`: the explicit-IB limit
  c sqrt(rho h^3 / E) of the stiffest membrane with c measured per solver and scheme, the FFT
  solver's tethered walls, the implicit step's largest measured-stable dt as a lower bound),
  and whether the scene's dt is above one;
- a calibration: ``steps`` timed steps (after two untimed) at the dt the scene would run at, or
  at 0.7 of the smallest limit where the scene's dt is above it, and from it the wall time of
  the scene's duration at that dt on this machine.

The combination that reaches the scene's duration soonest among the stable ones is named.
Accuracy is measured, not modelled: given an accuracy target and the JSON of an ``ibframe
compare`` of the scene (every run's error against the analytic solution or the finest run,
and its wall time, on this machine), :func:`accuracy_plan` names per solver and scheme the
cheapest compared run whose error is within the target, the wall time the scene's duration
would take at its resolution and dt (the compared run's wall seconds per simulated second
times the duration), and the soonest of them. Without them the plan compares cost at the
stable dt only, and says so.
"""
from __future__ import annotations

import math
import time
import tracemalloc
import warnings

import numpy as np

from .errors import IbframeWarning, SceneError, SimulationError

#: the fraction of the smallest estimated limit a plan calibrates at when the scene's dt is above
SAFE_FRACTION = 0.7


def flow_numbers(scene) -> dict:
    """The scene's characteristic flow numbers (module docstring), SI: ``shear_rate_1_s``
    (largest |du/dy| of the developed profile; None without an analytic profile), ``u_max_m_s``
    (the drive's estimate), ``reynolds`` (rho u_max W / mu)."""
    from .flow import analytic_ux, drive_of
    dom, fl = scene.domain, scene.fluid
    u_max = drive_of(scene).u_max
    y = np.linspace(0.0, dom.width, 401)
    u = analytic_ux(scene, y, math.inf)           # the steady profile; None without walls
    gamma = None if u is None else float(np.max(np.abs(np.gradient(u, y))))
    return {"shear_rate_1_s": gamma, "u_max_m_s": float(u_max),
            "reynolds": float(fl.density * u_max * dom.width / fl.viscosity)}


def capillary_numbers(sim, shear_rate: "float | None") -> dict:
    """Per cell kind: count, in-plane modulus E_s [N/m] (the softest of the kind) and Ca = mu
    gamma a / E_s (a the cell's radius), None without a shear rate."""
    cells = getattr(sim.model.cells, "cells", None) or []
    mu = sim.scene.fluid.viscosity
    out: dict = {}
    for c in cells:
        Es = c.shear_modulus if c.tension_law == "skalak" else c.stiffness
        a = 0.5 * (c.diameter or (8e-6 if c.kind == "rbc" else 2e-6))
        if c.axes:
            a = max(c.axes)
        d = out.setdefault(c.kind, {"count": 0, "modulus_N_m": Es, "radius_m": a})
        d["count"] += 1
        d["modulus_N_m"] = min(d["modulus_N_m"], Es)
        d["radius_m"] = max(d["radius_m"], a)
    for d in out.values():
        d["capillary_number"] = (None if shear_rate is None or not d["modulus_N_m"]
                                 else mu * shear_rate * d["radius_m"] / d["modulus_N_m"])
    return out


def _variant(source, overrides, solver: str, scheme: str) -> "tuple[object, list[str]]":
    """The scene on ``solver`` with ``scheme``, and what had to change for it (the implicit
    scheme needs a fluid step linear in the force: the FFT solver in Stokes mode, the LBM in
    float64)."""
    from .registry import get_solver
    from .scene import load_scene
    from .stepping import needs_linear_fluid
    extra, changed = [], []
    if needs_linear_fluid(scheme):
        first = load_scene(source, overrides=list(overrides), solver=solver)
        if not get_solver(solver).linear_in_force(first.solver_options):
            if solver == "fftns":
                extra.append("fftns.advection=false")
                changed.append("fftns.advection = false (the implicit step needs Stokes flow)")
            elif solver == "lbm":
                extra.append("lbm.precision='float64'")
                changed.append("lbm.precision = 'float64' (the implicit step needs it)")
    scene = load_scene(source, overrides=list(overrides) + extra + [f"ib.scheme={scheme!r}"],
                       solver=solver)
    return scene, changed


def largest_planned_dt(limits: list[dict]) -> "float | None":
    """The dt a plan runs at to go fastest: SAFE_FRACTION of the smallest estimated limit, or
    the implicit step's measured lower bound itself (it was run there), whichever is smaller;
    None without limits."""
    cands = [(SAFE_FRACTION if d["kind"] == "estimate" else 1.0) * d["dt_s"] for d in limits]
    return min(cands) if cands else None


def _time_steps(sim, steps: int) -> float:
    """Seconds per step over ``steps`` steps after two untimed ones (compilation, caches)."""
    sim.model.step(2)
    t0 = time.perf_counter()
    sim.model.step(steps)
    return (time.perf_counter() - t0) / steps


def plan_one(source, overrides, solver: str, scheme: str, steps: int) -> dict:
    """One row of the plan (module docstring); a combination that cannot be built keeps its
    error in ``error``."""
    import dataclasses

    from .simulation import build
    row: dict = {"solver": solver, "scheme": scheme}
    try:
        scene, changed = _variant(source, overrides, solver, scheme)
        tracemalloc.start()
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(scene)
        row["build_seconds"] = time.perf_counter() - t0
        row["memory_bytes"] = int(tracemalloc.get_traced_memory()[1])
    except SceneError as e:
        return {**row, "error": str(e)}
    finally:
        if tracemalloc.is_tracing():
            tracemalloc.stop()
    sc = sim.scene
    head = sim.solver.headline()
    row.update(changed=changed, dt_s=sc.time.dt, steps=int(round(sc.time.duration / sc.time.dt)),
               solver_numbers={k: v for k, v in head.items() if k != "solver"},
               markers=int(sim.structures.n_markers), limits=sim.model.stability_limits())
    bad = sim.model.predicted_unstable()
    row["predicted_stable"] = bad is None
    if bad is not None:
        row["limited_by"] = bad["what"]
    fast = largest_planned_dt(row["limits"])
    row["largest_planned_dt_s"] = fast
    row["at"] = []
    dts = ([sc.time.dt] if bad is None else []) + (
        [fast] if fast is not None and not math.isclose(fast, sc.time.dt, rel_tol=1e-9) else [])
    for dt in dts:
        at = {"dt_s": dt, "why": ("the scene's" if dt == sc.time.dt else
                                  "the largest planned (0.7 of the smallest estimated limit, or "
                                  "the implicit step's measured bound)")}
        row["at"].append(at)
        try:
            if dt != sc.time.dt:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", IbframeWarning)
                    sim = build(dataclasses.replace(sc, time=dataclasses.replace(sc.time, dt=dt)))
            per_step = _time_steps(sim, steps)
        except (SceneError, SimulationError) as e:   # e.g. the LBM's tau at that dt; a blow-up
            at["error"] = str(e)
            continue
        at.update(calibration_steps=steps, seconds_per_step=per_step,
                  wall_seconds_for_duration=sc.time.duration / dt * per_step,
                  simulated_ms_per_wall_hour=dt * 1e3 * 3600.0 / per_step)
    return row


def plan(source, overrides=(), solvers=None, schemes=None, steps: int = 10,
         target: "float | None" = None, compared: "dict | None" = None) -> dict:
    """The plan of a scene (module docstring): ``{"scene", "flow", "cells", "rows",
    "soonest", "accuracy"}``. ``source``: a scene path or dict; ``solvers``/``schemes``: names
    (default all registered); ``target`` and ``compared`` (an ``ibframe compare`` JSON of the
    scene): the accuracy plan (:func:`accuracy_plan`)."""
    from .registry import available_solvers
    from .scene import load_scene
    from .simulation import build
    from .stepping import available_schemes
    base = load_scene(source, overrides=list(overrides))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        probe = build(base)
    flow = flow_numbers(base)
    rows = [plan_one(source, overrides, s, k, steps)
            for s in (solvers or available_solvers()) for k in (schemes or available_schemes())]
    ok = [(a, r) for r in rows for a in r.get("at", ()) if "wall_seconds_for_duration" in a]
    best = min(ok, key=lambda ar: ar[0]["wall_seconds_for_duration"]) if ok else None
    return {"scene": base.name, "solver_of_scene": base.solver, "scheme_of_scene": base.ib.scheme,
            "domain_m": [base.domain.length, base.domain.width], "h_m": base.domain.h,
            "dt_s": base.time.dt, "duration_s": base.time.duration, "flow": flow,
            "cells": capillary_numbers(probe, flow["shear_rate_1_s"]), "rows": rows,
            "soonest": None if best is None else {
                "solver": best[1]["solver"], "scheme": best[1]["scheme"],
                "dt_s": best[0]["dt_s"],
                "wall_seconds_for_duration": best[0]["wall_seconds_for_duration"]},
            "accuracy": (accuracy_plan(compared, target, base.time.duration)
                         if compared is not None and target is not None else
                         "not asked (--target ERR --accuracy COMPARE.json): rows compare cost "
                         "at a dt predicted stable")}


def accuracy_plan(compared: dict, target: float, duration: float) -> dict:
    """Which solver and scheme reach an accuracy ``target`` soonest, from the JSON of ``ibframe
    compare`` (``compared``: its ``points``, each with the run's error, wall seconds, steps and
    dt) for a scene of ``duration`` [s]: per (solver, scheme) the compared run within the
    target that costs least per simulated second, with ``wall_seconds_for_duration`` = its wall
    seconds per simulated second x duration; ``soonest`` the fastest of those (None when no run
    is within the target); ``best_error`` per (solver, scheme) the smallest error compared."""
    rows, best = {}, {}
    for p in compared.get("points", []):
        if p.get("outcome") != "ran" or p.get("error") is None or p.get("is_reference"):
            continue
        key = (p["solver"], p["scheme"])
        best[key] = min(best.get(key, math.inf), p["error"])
        if p["error"] > target:
            continue
        rate = p["wall_seconds"] / (p["steps"] * p["dt_s"])
        if key not in rows or rate < rows[key]["wall_seconds_per_simulated_s"]:
            rows[key] = {"solver": p["solver"], "scheme": p["scheme"],
                         "n_across": p["n_across"], "dt_s": p["dt_s"], "error": p["error"],
                         "wall_seconds_per_simulated_s": rate,
                         "wall_seconds_for_duration": rate * duration}
    out = sorted(rows.values(), key=lambda r: r["wall_seconds_for_duration"])
    return {"target": target, "metric": compared.get("metric"),
            "reference": compared.get("reference"), "rows": out,
            "soonest": out[0] if out else None,
            "best_error": [{"solver": k[0], "scheme": k[1], "error": e}
                           for k, e in sorted(best.items())]}


def _hours(s: float) -> str:
    return f"{s:.3g} s" if s < 120 else (f"{s / 60:.3g} min" if s < 7200 else f"{s / 3600:.3g} h")


def lines(p: dict) -> list[str]:
    """The plan as text (``ibframe plan`` prints it)."""
    f = p["flow"]
    L, W = p["domain_m"]
    out = [f"scene '{p['scene']}': {L * 1e6:.4g} x {W * 1e6:.4g} um, h = {p['h_m'] * 1e6:.4g} um, "
           f"{p['duration_s']:.4g} s at dt = {p['dt_s']:.3g} s "
           f"({p['duration_s'] / p['dt_s']:.3g} steps); as written: {p['solver_of_scene']}, "
           f"{p['scheme_of_scene']}"]
    g = f["shear_rate_1_s"]
    out.append("flow: " + (f"shear rate {g:.4g} 1/s, " if g is not None else "")
               + f"u_max {f['u_max_m_s'] * 1e3:.4g} mm/s, Re = {f['reynolds']:.3g} "
               "(rho u_max W / mu)")
    for kind, d in p["cells"].items():
        ca = d["capillary_number"]
        out.append(f"cells: {d['count']} {kind}, in-plane modulus {d['modulus_N_m'] * 1e3:.3g} "
                   f"dyn/cm, radius {d['radius_m'] * 1e6:.3g} um"
                   + (f", Ca = mu gamma a / E_s = {ca:.3g}" if ca is not None else ""))
    for r in p["rows"]:
        tag = f"{r['solver']}, {r['scheme']}"
        if r.get("dt_s") is None:
            out.append(f"{tag}: cannot run: {r['error']}")
            continue
        nums = ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                         for k, v in r["solver_numbers"].items() if v is not None)
        out.append(f"{tag}: {nums}; {r['markers']} markers; memory {r['memory_bytes'] / 1e6:.4g} MB"
                   + ("; " + "; ".join(r["changed"]) if r["changed"] else ""))
        for lim in r["limits"]:
            mark = "EXCEEDED" if lim["exceeded"] else "ok"
            out.append(f"    dt limit {lim['dt_s']:.3g} s ({lim['kind']}) set by {lim['what']}: "
                       f"{mark}")
        if not r["limits"]:
            out.append("    no estimated dt limit applies")
        verdict = ("stable at the scene's dt (predicted)" if r["predicted_stable"]
                   else f"UNSTABLE at the scene's dt (predicted; limited by {r['limited_by']})")
        out.append(f"    {verdict}")
        for a in r["at"]:
            if "error" in a:
                out.append(f"    at {a['dt_s']:.3g} s ({a['why']}): {a['error']}")
                continue
            out.append(f"    at {a['dt_s']:.3g} s ({a['why']}): {a['seconds_per_step'] * 1e3:.3g} "
                       f"ms per step ({a['calibration_steps']} steps timed), "
                       f"{a['simulated_ms_per_wall_hour']:.3g} simulated ms per wall hour, "
                       f"{_hours(a['wall_seconds_for_duration'])} for {p['duration_s']:.4g} s")
    b = p["soonest"]
    acc = p["accuracy"]
    out.append("soonest to the scene's duration: " + (
        f"{b['solver']}, {b['scheme']} at dt = {b['dt_s']:.3g} s "
        f"({_hours(b['wall_seconds_for_duration'])})" if b else "none can run")
        + (f"; accuracy {acc}" if isinstance(acc, str) else ""))
    if isinstance(acc, dict):
        for r in acc["rows"]:
            out.append(f"within {acc['metric']} error {acc['target']:.3g}: {r['solver']}, "
                       f"{r['scheme']} at {r['n_across']} across, dt {r['dt_s']:.3g} s (error "
                       f"{r['error']:.3g}): {_hours(r['wall_seconds_for_duration'])} for "
                       f"{p['duration_s']:.4g} s")
        s = acc["soonest"]
        out.append(f"soonest within the accuracy target {acc['target']:.3g}: " + (
            f"{s['solver']}, {s['scheme']} at {s['n_across']} across "
            f"({_hours(s['wall_seconds_for_duration'])})" if s else
            "none of the compared runs (smallest errors: " + ", ".join(
                f"{e['solver']} {e['scheme']} {e['error']:.3g}" for e in acc["best_error"])
            + "): compare finer resolutions or smaller dts"))
    return out
