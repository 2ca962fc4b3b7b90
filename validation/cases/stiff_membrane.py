"""Stiff membranes: the largest stable dt of each IB time scheme with the red cell of Crowl &
Fogelson 2010 (Table I: Skalak G = 6e-3 dyn/cm, area modulus K = 5e2 dyn/cm) in shear (1100 1/s)
at the paper's h = 1/7 um, against the inertial scale sqrt(rho h^3 / E) (the law the solvers'
estimate uses) and the viscous one mu h / E, E = 2 (G + 2 K).

    ibframe validate stiff-membrane --solver lbm --json results/stiff_lbm.json
    ibframe validate stiff-membrane --solver fftns --schemes explicit,implicit \
        --area-moduli 500,100,20,4 --json results/stiff_fftns.json --png results/stiff.png
"""
from __future__ import annotations

import dataclasses
import math
import warnings


from ibframe.errors import IbframeWarning
from ibframe.scene import load_scene
from ibframe.simulation import build

from ..base import (Case, Integer, Reals, SchemeNames, SolverName, all_schemes, options,
                    plan_steps)
from .rbc_shear import _optional
from ._common import (CF2010_H, CF2010_SHEAR_RATE, check_scenes, log_bisect, shear_cell_scene,
                      stokes_if_needed, trial_outcome)

#: the bisection bracket [s]; its top is the dt of Crowl & Fogelson 2010, so "stable at the top"
#: means the paper's dt is stable
LO, CF2010_DT = 1e-12, 2e-8

#: a scheme stable at Crowl & Fogelson's dt is tried at UP x, UP^2 x ... that dt until a trial
#: fails or dt passes UP_MAX_DT [s] (then its dt_max_s is a lower bound: bracket [dt, None]);
#: the bisection then runs inside the last factor UP
UP, UP_MAX_DT = 4.0, 2e-5

#: the fewest steps of a stability trial: shorter trials let an unstable dt pass (measured,
#: explicit scheme, 10 bisection steps: the LBM's largest stable dt 1.91e-8 s at 10 steps,
#: 4.92e-9 at 100, 4.21e-9 at 200, 3.61e-9 at 500, 3.34e-9 at 1000, 3.22e-9 at 2000, 3.12e-9
#: at 4000; the FFT solver's 1.98e-8 at 10 steps, 9.87e-9 at 100, 9.59e-9 from 200 on). So
#: the LBM's figure still falls by 3 % from 2000 to 4000 steps: the default is not converged.
MIN_TRIAL_STEPS = 500


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    schemes: SchemeNames() = dataclasses.field(default_factory=all_schemes)
    """IB time schemes to measure, e.g. explicit,midpoint. Default: every registered scheme."""
    iterations: Integer(ge=1) = 10
    """Bisection steps in log dt between 1e-12 s and Crowl & Fogelson's 2e-8 s. Default 10."""
    steps: Integer(ge=MIN_TRIAL_STEPS) = 2000
    """Steps of each stability trial, >= 500 (shorter trials let an unstable dt pass: the
    LBM's limit measures 1.9e-8 s at 10 steps). Default 2000."""
    area_moduli: Reals(gt=0, unit="dyn/cm", example="500,100,20,4") = (500.0,)
    """Red-cell area moduli K [dyn/cm], one search each (the chart's curves), e.g.
    500,100,20,4. Default 500 (Crowl & Fogelson's Table I)."""
    shear_moduli: _optional(Reals(gt=0, unit="dyn/cm", example="6e-3,6,600")) = None
    """Red-cell shear moduli G [dyn/cm], one search each at Table I's K and E_B (the stability
    map over G). Default: none."""
    bending_moduli: _optional(Reals(gt=0, unit="dyn cm", example="2e-12,1e-9,1e-7")) = None
    """Red-cell bending moduli E_B [dyn cm], one search each at Table I's G and K (the map over
    E_B: where bending, left out of the estimate, takes over). Default: none."""
    platelet_stiffnesses: _optional(Reals(gt=0, unit="dyn/cm", example="0.1,10,1000")) = None
    """Platelet Hooke stiffnesses S [dyn/cm] (Table II's E_B), one search each with a platelet
    instead of the red cell. Default: none."""
    viscosities: _optional(Reals(gt=0, unit="cP", example="0.4,1.2,12")) = None
    """Fluid viscosities [cP], one search each with Table I's red cell (the map against the
    viscosity, and on the LBM against tau = 1/2 + 3 nu dt / h^2 at the limit). Default: none."""
    tether_stiffnesses: _optional(Reals(gt=0, unit="N/m^3", example="1e10,1e11,1e12")) = None
    """FFT solver: wall tether stiffnesses kappa [N/m^3] (``fftns.tether_stiffness``), one
    search each with Table II's platelet (whose own limit lies far above, so the tethered walls
    set it), against the law C sqrt(rho h / kappa). Default: none."""


def stiff_scene(solver, scheme, dt, steps, area_modulus=None, cell=None, sections=None):
    """The red cell of Crowl & Fogelson 2010 in a 10 um Couette box at 1100 1/s, ``steps`` steps
    of dt [s]. ``area_modulus``: a scene string, e.g. '1e-1 dyn/cm'; None (the default): the
    paper's Table I value, as ``structures.membrane.RBC_DEFAULTS`` gives every rbc; ``cell``: the
    cell's scene table instead of the red cell (e.g. a platelet with its stiffness);
    ``sections``: scene tables merged key by key (e.g. {"fluid": {"viscosity": "12 cP"}}). A
    scheme that needs a fluid step linear in the force (``implicit``) gets the FFT solver in
    Stokes mode (the explicit schemes keep the case's Navier-Stokes set-up)."""
    cell = dict(cell) if cell is not None else {"kind": "rbc"}
    if area_modulus is not None:
        cell["area_modulus"] = area_modulus
    raw = shear_cell_scene("stiff_rbc", solver, CF2010_SHEAR_RATE, dt, steps * dt, cell,
                           ib={"scheme": scheme, "guard_interval": 10})
    for name, table in (sections or {}).items():
        raw[name] = {**raw.get(name, {}), **table}
    return stokes_if_needed(raw, solver, scheme)


def _build(scene: dict):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)   # the limit is what is measured
        return build(load_scene(scene))


def stiff_run_is_stable(solver, scheme, dt, steps=2000, area_modulus=None, label=None,
                        why=None, cell=None, sections=None) -> bool:
    """A single red cell (:func:`stiff_scene`) in shear (1100 1/s) at h = 1/7 um: stable if
    ``steps`` steps pass the blow-up guards and the cell's area changes by less than 10 %
    (:func:`validation.cases._common.trial_outcome`). ``why``: a dict that gets, at key dt, the
    reason a trial failed."""
    reason = trial_outcome(stiff_scene(solver, scheme, dt, steps, area_modulus, cell, sections),
                           label)
    if reason is not None and why is not None:
        why[dt] = reason
    return reason is None


def check(o: Options) -> None:
    """Refuse, before any work, tether stiffnesses without tethered walls (the LBM) and a solver
    that cannot build the case's scenes (each scheme's and sweep's, at the top of the
    bracket)."""
    if o.tether_stiffnesses and o.solver != "fftns":
        from ..base import OptionError
        raise OptionError(f"--tether-stiffnesses: the solver '{o.solver}' has no tethered walls "
                          "(they are the FFT solver's): use --solver fftns")
    check_scenes(((stiff_scene(o.solver, scheme, CF2010_DT, o.steps, cell=cell,
                               sections=sections), f"--schemes {scheme}")
                  for scheme in o.schemes for _, _, cell, sections in _sweeps(o)),
                 f"--solver {o.solver}")


def run(o: Options) -> dict:
    """Largest stable dt per scheme (bisection in log dt between 1e-12 s and Crowl & Fogelson's
    2e-8 s; for a scheme stable at 2e-8 s, steps up by ``UP`` to the first unstable dt, at most
    ``UP_MAX_DT``, then bisection inside the last step), compared with sqrt(rho h^3 / E) and mu h / E: rho and mu the scene's, E the linearised stiffness of its
    cell (``MembraneSet.stiffness``: 2 (G + 2 K) for Table I's moduli); results keyed by the
    scheme's name."""
    solver, steps = o.solver, o.steps
    rows = []
    sweeps = list(_sweeps(o))
    plan_steps(len(sweeps) * len(o.schemes) * (1 + o.iterations) * steps)
    for modulus, value, cell, sections in sweeps:
        rows += _search(o, solver, steps, modulus, value, cell, sections)
    first = rows[0]
    # the keys seed_dt_* name Crowl & Fogelson's dt (kept: the README and earlier outputs use them)
    return {"case": "stiff-membrane", "solver": solver, "h_m": CF2010_H, "seed_dt_s": CF2010_DT,
            "E_N_m": first["E_N_m"], "mu_h_over_E_s": first["mu_h_over_E_s"],
            "sqrt_rho_h3_over_E_s": first["sqrt_rho_h3_over_E_s"],
            "steps_per_trial": steps, "results": rows,
            "law": "dt_max = c_inertial sqrt(rho h^3 / E) (c: the same dt over mu h / E)",
            "parameters": {"shear_rate_1_s": CF2010_SHEAR_RATE,
                           "area_moduli_dyn_cm": list(o.area_moduli)}}


#: the moduli a search can vary: option -> (row name, scene key, unit, cell kind); a key with a
#: dot is a key of another scene table (the cell keeps its defaults)
SWEEPS = {"area_moduli": ("area", "area_modulus", "dyn/cm", "rbc"),
          "shear_moduli": ("shear", "shear_modulus", "dyn/cm", "rbc"),
          "bending_moduli": ("bending", "bending_modulus", "dyn*cm", "rbc"),
          "platelet_stiffnesses": ("platelet", "stiffness", "dyn/cm", "platelet"),
          "viscosities": ("viscosity", "fluid.viscosity", "cP", "rbc"),
          "tether_stiffnesses": ("tether", "fftns.tether_stiffness", "N/m^3", "platelet")}


def _sweeps(o: Options):
    """(modulus name, value, the cell's scene table, other scene tables) of every search, the
    area moduli first."""
    for opt, (name, key, unit, kind) in SWEEPS.items():
        for v in getattr(o, opt) or ():
            if "." in key:
                table, k = key.split(".")
                yield name, v, {"kind": kind}, {table: {k: f"{v!r} {unit}"}}
            else:
                yield name, v, {"kind": kind, key: f"{v!r} {unit}"}, None


def _search(o: Options, solver: str, steps: int, modulus: str, value: float, cell: dict,
            sections=None) -> list:
    """The rows of one cell (``modulus`` = ``value``, the rest Table I / II), one per scheme;
    each row's ``tau_at_limit`` (the LBM: 1/2 + 3 nu dt_max / h^2) and, for a tether search,
    ``c_tether`` = dt_max / sqrt(rho h / kappa)."""
    sim = _build(stiff_scene(solver, o.schemes[0], CF2010_DT, steps, cell=cell,
                             sections=sections))
    E = float(sim.cells.stiffness()[0])
    c0 = sim.cells.cells[0]
    ds = c0.spacing
    bending = float(c0.bending_modulus * math.pi ** 2 / ds ** 2)
    scale = sim.scene.fluid.viscosity * CF2010_H / E
    inertial = math.sqrt(sim.scene.fluid.density * CF2010_H ** 3 / E)
    common = {"modulus": modulus, "value": value, "cell": cell, "E_N_m": E,
              "bending_N_m": bending, "mu_h_over_E_s": scale, "sqrt_rho_h3_over_E_s": inertial}
    if modulus == "area":
        common["K_dyn_cm"] = value
    nu = sim.scene.fluid.viscosity / sim.scene.fluid.density
    common["viscosity_Pa_s"] = sim.scene.fluid.viscosity
    tether = (math.sqrt(sim.scene.fluid.density * CF2010_H / sim.scene.solver_options.tether_stiffness)
              if modulus == "tether" else None)
    label = f"{modulus}={value:g}"
    rows = []
    for scheme in o.schemes:
        why = {}

        def stable(dt, scheme=scheme, why=why):
            return stiff_run_is_stable(solver, scheme, dt, steps, cell=cell, sections=sections,
                                       label=f"{solver} {scheme} {label} dt={dt:.3g}", why=why)

        def extra(a):
            out = {"tau_at_limit": 0.5 + 3 * nu * a / CF2010_H ** 2 if solver == "lbm" else None}
            if tether is not None:
                out["c_tether"] = a / tether
            return out
        if stable(CF2010_DT):
            a, b = CF2010_DT, None
            while a * UP <= UP_MAX_DT * (1 + 1e-9):
                plan_steps(steps)
                if not stable(a * UP):
                    b = a * UP
                    break
                a *= UP
            if b is None:
                plan_steps(-o.iterations * steps)
            else:
                a, b = log_bisect(stable, a, b, o.iterations)
            rows.append({"scheme": scheme, **common, "dt_max_s": a, "bracket": [a, b],
                         "c": a / scale, "c_inertial": a / inertial, "seed_dt_stable": True,
                         "dt_max_over_seed_dt": a / CF2010_DT,
                         "failure_at_bracket_top": why.get(b), **extra(a)})
            continue
        a, b = log_bisect(stable, LO, CF2010_DT, o.iterations)
        rows.append({"scheme": scheme, **common, "dt_max_s": a, "bracket": [a, b],
                     "c": a / scale, "c_inertial": a / inertial, "seed_dt_stable": False,
                     "seed_dt_over_limit": CF2010_DT / a, "failure_at_bracket_top": why.get(b),
                     **extra(a)})
    return rows


def _what(r: dict) -> str:
    m = r.get("modulus", "area")
    unit = SWEEPS[next(k for k, v in SWEEPS.items() if v[0] == m)][2]
    sym = {"area": "K", "shear": "G", "bending": "E_B", "platelet": "platelet S",
           "viscosity": "mu", "tether": "tether kappa"}[m]
    return f"{sym} = {r.get('value', r.get('K_dyn_cm', 500.0)):g} {unit.replace('*', ' ')}"


def summary(result: dict) -> list[str]:
    return [f"  {result['solver']}, {_what(r)}, scheme "
            f"{r['scheme']}: largest stable dt "
            + ("at least " if r["bracket"][1] is None else "")
            + f"{r['dt_max_s']:.3g} s = {r['c_inertial']:.3g} sqrt(rho h^3 / E) = {r['c']:.3g} "
            f"mu h / E; Crowl & Fogelson's dt = 2e-8 s is "
            + (f"stable ({r['dt_max_over_seed_dt']:.3g}x it is)" if r["seed_dt_stable"]
               else f"{r['seed_dt_over_limit']:.3g}x over the limit")
            + (f"; tau {r['tau_at_limit']:.3g} at the limit" if r.get("tau_at_limit") else "")
            + (f"; {r['c_tether']:.3g} sqrt(rho h / kappa)" if r.get("c_tether") else "")
            for r in result["results"]]


def figure(result: dict, path) -> list:
    """The largest stable dt against the area modulus, one curve per scheme (a lower bound, a
    triangle up, where every trial up to the search's cap was stable), beside Crowl & Fogelson's
    dt and the explicit law's slope K^-1/2."""
    from pathlib import Path

    from ..plots import plot_stability_limits, plot_stability_map, plot_stiff_membrane
    rows = result["results"]
    p = Path(path)
    out = []
    if any(r.get("modulus", "area") == "area" for r in rows):
        out.append(plot_stiff_membrane({**result, "results": [
            r for r in rows if r.get("modulus", "area") == "area"]}, path))
    cells = [r for r in rows if r.get("modulus", "area") not in ("viscosity", "tether")]
    if any(r.get("modulus", "area") != "area" for r in cells) or (cells and not out):
        out.append(plot_stability_map({**result, "results": cells},
                                      p.with_name(p.stem + "_map.png") if out else p))
    if len(cells) < len(rows):
        out.append(plot_stability_limits(result, p.with_name(p.stem + "_limits.png")
                                         if out else p))
    return out


CASE = Case("stiff-membrane", "largest stable dt per IB scheme with Crowl & Fogelson's stiff "
            "red cell at h = 1/7 um, against sqrt(rho h^3 / E) and mu h / E", Options, run, summary, figure, check)
