"""An elliptical membrane relaxing to a circle in fluid at rest (10 um periodic box): enclosed-area
drift, final radius against the circle of equal area and its observed order, axis ratio over time.

    ibframe validate ellipse-relaxation --solver lbm --json results/ellipse_lbm.json
"""
from __future__ import annotations

import dataclasses
import math
import time

from ibframe.scene import load_scene
from ibframe.simulation import TimeInterval, build
from structures.membrane import DYN_CM, DYN_PER_CM, PLATELET_DEFAULTS

from ..base import Case, Integers, Real, SchemeNames, SolverName, Time, all_schemes, options
from ._common import DENSITY, VISCOSITY, convergence_figure, observed_orders

#: the periodic box [m] and the initial semi-axes of the ellipse [m]
BOX = 10e-6
AXES = (2.6e-6, 1.4e-6)

#: the membrane's moduli: the platelet's of Crowl & Fogelson 2010, Table II
#: (``structures.membrane.PLATELET_DEFAULTS``), written in the paper's units to 15 digits, i.e. as
#: the paper prints them. Left to the scene's defaults they would differ in the last bit (the
#: defaults compute 2e-11 * 1e-7 = 1.9999999999999998e-18 N m; the scene reads '2e-11 dyn*cm' as
#: 2e-18), and so would every result.
PLATELET_MODULI = {
    "stiffness": f"{PLATELET_DEFAULTS['stiffness'] / DYN_PER_CM:.15g} dyn/cm",
    "bending_modulus": f"{PLATELET_DEFAULTS['bending_modulus'] / DYN_CM:.15g} dyn*cm"}

#: rest diameter of the relaxing membrane over the diameter of the ellipse's equal-area circle:
#: below 1 the membrane stays stretched (uniform tension S (1/0.81 - 1) = 0.23 S on the final
#: circle), so a perturbation of the circle feels a restoring force linear in its size. With the
#: equal-area circle as the rest shape the tension vanishes on the circle, the restoring force is
#: quadratic and the ellipse stalls (measured: axis ratio 1.021 after 40 ms).
RELAX_PRESTRETCH = 0.9


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    schemes: SchemeNames() = dataclasses.field(default_factory=all_schemes)
    """IB time schemes, one study each, e.g. explicit,midpoint. Default: every registered
    scheme."""
    resolutions: Integers(ge=4, example="20,40,80") = (20, 40, 80)
    """Nodes across the 10 um box, one run each, e.g. 20,40,80 (the default); dt = 4e-8 s x
    20 / n."""
    t_end: Time(gt=0) = 3e-3
    """Simulated time of each run, e.g. '3 ms' or 3e-3 (seconds). Default 3 ms."""
    marker_spacing: Real(gt=0, le=4) = 0.5
    """Membrane marker spacing in units of h, in (0, 4]. Default 0.5 (the rule of Crowl &
    Fogelson 2010: at most h/2)."""


def relax_scene(solver, scheme, h, dt, t_end, L=BOX, axes=AXES, spacing=0.5):
    D = RELAX_PRESTRETCH * 2 * math.sqrt(axes[0] * axes[1])
    n = int(round(L / h))
    return {"name": "ellipse_relaxation", "solver": solver,
            "domain": {"length": f"{L!r} m", "width": f"{L!r} m", "h": f"{L / n!r} m",
                       "y_boundary": "periodic"},
            "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
            "time": {"dt": f"{dt!r} s", "duration": f"{t_end!r} s"},
            "lbm": {"collision": "trt"}, "ib": {"scheme": scheme},
            "output": {"profile_plot": False},
            "cells": [{"kind": "platelet", "diameter": f"{D!r} m", "center": [f"{L / 2!r} m", f"{L / 2!r} m"],
                       "initial_axes": [f"{axes[0]!r} m", f"{axes[1]!r} m"],
                       **PLATELET_MODULI, "marker_spacing": spacing}]}


def run(o: Options) -> dict:
    """An elliptical membrane (semi-axes 2.6 x 1.4 um) whose rest shape is a circle 0.9 times the
    diameter of equal area (3.44 um, so the membrane stays stretched: ``RELAX_PRESTRETCH``; the
    platelet moduli of Crowl & Fogelson 2010, Table II: S = 1e-1 dyn/cm, EB = 2e-11 dyn cm,
    ``PLATELET_MODULI``) relaxes to a circle in fluid at rest on a 10 um periodic box. Reported
    per grid: the enclosed-area drift per unit time, the final radius against the circle of the
    initial area, the final axis ratio; the observed order of the radius error per scheme (keyed
    by the scheme's name), and the axis ratio at ten times (t, ratio) per run. dt is refined
    with h (the explicit IB limit is proportional to h): dt = 4e-8 s x 20 / n.
    ``marker_spacing`` in units of h.

    With markers closer than h the membrane has modes the grid cannot see: an alternation of
    long and short edges (wavelength two markers) is filtered out by the delta kernel, so the
    fluid does not relax it and its tension noise holds a small residual deformation (measured
    at 40 rows and 3 ms: axis ratio 1.0066 at spacing h/2, 1.024 at h/4, 1.00002 at h).
    ``final_axis_ratio`` reports it."""
    solver, schemes, t_end, marker_spacing = o.solver, tuple(o.schemes), o.t_end, o.marker_spacing
    out = {"case": "ellipse-relaxation", "solver": solver, "t_end_s": t_end, "schemes": {}}
    for scheme in schemes:
        hs, errs, drift, ratio, walls, history = [], [], [], [], [], []
        for n in o.resolutions:
            h = BOX / n
            dt = 4e-8 * 20 / n
            sim = build(load_scene(relax_scene(solver, scheme, h, dt, t_end,
                                               spacing=marker_spacing)))
            cell = sim.cells.cells[0]
            d0 = sim.cells.diagnostics(sim.structures.X)
            t0 = time.perf_counter()
            hist = [(0.0, float(d0["axis_ratio"][0]))]
            sim.add_callback(lambda s: hist.append(
                (s.solver.t, float(s.cells.diagnostics(s.structures.X)["axis_ratio"][0]))),
                TimeInterval(t_end / 10), "axis_ratio_history")
            sim.run(until=t_end, progress=False, output=False)
            walls.append(time.perf_counter() - t0)
            history.append(hist)
            d1 = sim.cells.diagnostics(sim.structures.X)
            A0, A1 = d0["area"][0], d1["area"][0]
            r_eq = math.sqrt(A0 / math.pi)
            r_fin = math.sqrt(A1 / math.pi)
            hs.append(h)
            errs.append(abs(r_fin / r_eq - 1))
            drift.append((A1 / A0 - 1) / sim.solver.t)
            ratio.append(float(d1["axis_ratio"][0]))
        pair, fit = observed_orders(hs, errs) if len(hs) > 1 else ([float("nan")], float("nan"))
        out["schemes"][scheme] = {"h": hs, "errors": errs, "radius_error": errs,
                                  "area_drift_per_s": drift, "final_axis_ratio": ratio,
                                  "axis_ratio_history": history,
                                  "observed_order": pair[-1], "pairwise_orders": pair,
                                  "wall_seconds": walls}
    first = out["schemes"][schemes[0]]
    out.update({"h": first["h"], "errors": first["errors"],
                "observed_order": first["observed_order"],
                "pairwise_orders": first["pairwise_orders"],
                "parameters": {"initial_axes_m": list(AXES),
                               "rest_diameter_m": (RELAX_PRESTRETCH * 2
                                                   * math.sqrt(AXES[0] * AXES[1])),
                               "box_m": BOX,
                               "S_N_m": cell.stiffness, "EB_N_m": cell.bending_modulus,
                               "marker_spacing_h": marker_spacing}})
    return out


def summary(result: dict) -> list[str]:
    lines = []
    for scheme, r in result["schemes"].items():
        for h, e, d, q in zip(r["h"], r["radius_error"], r["area_drift_per_s"],
                              r["final_axis_ratio"]):
            lines.append(f"  {scheme:8s} h = {h:.4g} m: final radius vs equal-area circle "
                         f"{e:.3e}, area drift {d:.3e} /s, final axis ratio {q:.4f}")
        lines.append(f"  {scheme}: observed order of the radius error {r['observed_order']:.3f}")
    return lines


def figure(result: dict, path) -> list:
    """The radius error of the first scheme against h."""
    return convergence_figure(result, path)


CASE = Case("ellipse-relaxation", "an elliptical membrane relaxing to a circle at rest: area "
            "drift, radius error and its order, per IB scheme", Options, run, summary, figure)
