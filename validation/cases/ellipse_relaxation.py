"""An elliptical membrane relaxing to a circle in fluid at rest (10 um periodic box): enclosed-area
drift, final radius against the circle of equal area and its observed order, axis ratio over time.

    ibframe validate ellipse-relaxation --solver lbm --json results/ellipse_lbm.json
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from ibframe.scene import load_scene
from ibframe.simulation import TimeInterval, build
from structures.membrane import DYN_CM, DYN_PER_CM, PLATELET_DEFAULTS

from ..base import (Case, Integers, OptionError, Real, SchemeNames, SolverName, Time,
                    all_schemes, options, plan_steps, run_sim, scene_steps)
from ._common import DENSITY, VISCOSITY, check_scenes, convergence_figure, observed_orders, \
    stokes_if_needed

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

#: diameter [m] of the membrane's rest circle
REST_DIAMETER = RELAX_PRESTRETCH * 2 * math.sqrt(AXES[0] * AXES[1])

#: the fewest nodes across the box: the rest circle (3.44 um) must be at least as wide as the
#: cosine4 kernel's support 4 h (below it the framework warns that the grid cannot resolve the
#: cell; measured at 3 ms: final axis ratio 1.005 at 10 nodes, 1.05 at 8, 1.19 at 6, against
#: 1.002-1.003 from 12 on)
MIN_NODES = 12

#: the fewest markers a membrane gets (``structures.shapes``): a coarser spacing is not used
MIN_MARKERS = 8


def time_step(n: int) -> float:
    """dt [s] of the run with n nodes across the box: 4e-8 s x 20 / n (the explicit IB limit is
    proportional to h)."""
    return 4e-8 * 20 / n


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    schemes: SchemeNames() = dataclasses.field(default_factory=all_schemes)
    """IB time schemes, one study each, e.g. explicit,midpoint. Default: every registered
    scheme."""
    resolutions: Integers(ge=MIN_NODES, example="20,40,80", at_least=2,
                          purpose="resolutions for an observed order") = (20, 40, 80)
    """Nodes across the 10 um box (>= 12: the 3.44 um rest circle must span the delta kernel's
    support 4 h; at least two, each once), one run each, e.g. 20,40,80 (the default); dt =
    4e-8 s x 20 / n."""
    t_end: Time(gt=0) = 3e-3
    """Simulated time of each run, e.g. '3 ms' or 3e-3 (seconds). Default 3 ms."""
    marker_spacing: Real(gt=0, le=4) = 0.5
    """Membrane marker spacing in units of h, in (0, 4], coarse enough for at least 8 markers
    on the membrane at every grid. Default 0.5 (the rule of Crowl & Fogelson 2010: at most
    h/2)."""


def relax_scene(solver, scheme, h, dt, t_end, L=BOX, axes=AXES, spacing=0.5):
    """The scene dict of one run: the ellipse of semi-axes ``axes`` [m] (rest circle
    ``RELAX_PRESTRETCH`` x its equal-area diameter) at the centre of an L x L periodic box,
    grid spacing h [m], to t_end [s] at dt [s]; markers ``spacing`` h apart."""
    D = RELAX_PRESTRETCH * 2 * math.sqrt(axes[0] * axes[1])
    n = int(round(L / h))
    raw = {"name": "ellipse_relaxation", "solver": solver,
            "domain": {"length": f"{L!r} m", "width": f"{L!r} m", "h": f"{L / n!r} m",
                       "y_boundary": "periodic"},
            "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
            "time": {"dt": f"{dt!r} s", "duration": f"{t_end!r} s"},
            "lbm": {"collision": "trt"}, "ib": {"scheme": scheme},
            "output": {"profile_plot": False},
            "cells": [{"kind": "platelet", "diameter": f"{D!r} m", "center": [f"{L / 2!r} m", f"{L / 2!r} m"],
                       "initial_axes": [f"{axes[0]!r} m", f"{axes[1]!r} m"],
                       **PLATELET_MODULI, "marker_spacing": spacing}]}
    return stokes_if_needed(raw, solver, scheme)


def relax_measure(scene, label: str) -> dict:
    """Run one relaxation scene (a single membrane, :func:`relax_scene`) to its end and measure:
    ``radius_error`` (the final radius against the circle of the initial area), the area drift
    per unit time ``area_drift_per_s`` [1/s], ``final_axis_ratio``, the axis ratio at ten times
    ``axis_ratio_history`` [(t [s], ratio)], ``wall_seconds``, ``steps``, the largest speed left
    in the fluid ``max_speed_m_s`` [m/s], and ``cell`` (the membrane)."""
    t_end = scene.time.duration
    sim = build(scene)
    cell = sim.cells.cells[0]
    d0 = sim.cells.diagnostics(sim.structures.X)
    t0 = time.perf_counter()
    hist = [(0.0, float(d0["axis_ratio"][0]))]
    sim.add_callback(lambda s: hist.append(
        (s.solver.t, float(s.cells.diagnostics(s.structures.X)["axis_ratio"][0]))),
        TimeInterval(t_end / 10), "axis_ratio_history")
    res = run_sim(sim, label, until=t_end)
    wall = time.perf_counter() - t0
    d1 = sim.cells.diagnostics(sim.structures.X)
    A0, A1 = d0["area"][0], d1["area"][0]
    u = sim.solver.fields()["velocity"]
    return {"radius_error": abs(math.sqrt(A1 / A0) - 1), "area_drift_per_s": (A1 / A0 - 1) / sim.solver.t,
            "final_axis_ratio": float(d1["axis_ratio"][0]), "axis_ratio_history": hist,
            "wall_seconds": wall, "steps": int(res.steps),
            "max_speed_m_s": float(np.sqrt(u[0] ** 2 + u[1] ** 2).max()), "cell": cell}


def check(o: Options) -> None:
    """Refuse, before any work: a run shorter than its time step, a marker spacing too coarse
    for 8 markers on the rest circle at some grid (the membrane would take 8 at a finer
    spacing than asked), and a grid the solver cannot build."""
    n0 = min(o.resolutions)
    if o.t_end < time_step(n0):
        raise OptionError(f"--t-end {o.t_end:g} s is shorter than one time step at {n0} nodes "
                          f"(dt = 4e-8 s x 20 / n = {time_step(n0):.3g} s): --t-end must be >= "
                          f"{time_step(n0):.3g} s")
    perimeter = math.pi * REST_DIAMETER
    for n in o.resolutions:
        markers = math.ceil(perimeter / (o.marker_spacing * BOX / n))
        if markers < MIN_MARKERS:
            most = perimeter / ((MIN_MARKERS - 1) * BOX / n)
            raise OptionError(f"--marker-spacing {o.marker_spacing:g} at {n} nodes puts only "
                              f"{markers} markers on the {REST_DIAMETER * 1e6:.3g} um rest "
                              f"circle (a membrane takes at least {MIN_MARKERS}): "
                              f"--marker-spacing must be < {most:.3g} at {n} nodes")
    check_scenes(((relax_scene(o.solver, o.schemes[0], BOX / n, time_step(n), o.t_end,
                               spacing=o.marker_spacing), f"--resolutions {n}")
                  for n in o.resolutions), f"--solver {o.solver}")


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
    scenes = {(scheme, n): load_scene(relax_scene(solver, scheme, BOX / n, time_step(n), t_end,
                                                  spacing=marker_spacing))
              for scheme in schemes for n in o.resolutions}
    plan_steps(sum(scene_steps(sc) for sc in scenes.values()))
    for scheme in schemes:
        hs, errs, drift, ratio, walls, history = [], [], [], [], [], []
        for n in o.resolutions:
            m = relax_measure(scenes[scheme, n], f"{solver} {scheme} n={n}")
            cell = m.pop("cell")
            walls.append(m["wall_seconds"])
            history.append(m["axis_ratio_history"])
            hs.append(BOX / n)
            errs.append(m["radius_error"])
            drift.append(m["area_drift_per_s"])
            ratio.append(m["final_axis_ratio"])
        pair, fit = observed_orders(hs, errs)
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
            "drift, radius error and its order, per IB scheme", Options, run, summary, figure,
            check)
