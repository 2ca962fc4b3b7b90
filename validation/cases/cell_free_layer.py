"""The cell-free layer of whole blood in the seed's channel against the grid: which resolution a
whole-blood study needs (Crowl & Fogelson 2010, section 4.2: 5-6 um at 20 % hematocrit, 2-3 um
at 40 %, at 1100 1/s in a 50 um channel, h = 1/7 um).

    ibframe validate cell-free-layer --solver lbm --resolutions 100,150,200 --json results/cfl.json

The red cells (and platelets, if asked) are packed once, on the coarsest grid, with the gap
h of that grid (at h/2 the cells next to the walls reach the ghost rows and the walls hold them:
README, "The first ensembles"; h suits every finer grid), and the same cells run on every grid:
the runs differ in h alone, not in their placement. Each sample also records the flow (mean
velocity and the wall shear rate at both walls, :func:`ibframe.blood.scene_wall_shear_rates`),
so a run whose cells jam the channel shows it. Each run starts from the developed Poiseuille profile
(driven by the pressure drop that gives 1100 1/s at the walls) and samples the layer every
--sample of simulated time by both of the seed's definitions (outermost red-cell membrane point
and red-cell centroids; :func:`ibframe.blood.cell_free_layer`, 1 um x-slabs), at both walls;
the layer of a run is its mean over the later half (the window) and both walls. The coarsest
grid whose membrane-definition layer is within 0.5 um of the finest run's, and whose mean
velocity (the flow rate) is within 10 % of the finest's, is the candidate for the whole-blood
quick preset: the layer alone can agree while the flow does not.
"""
from __future__ import annotations

import dataclasses
import time
import warnings

import numpy as np

from ibframe.errors import IbframeWarning

from ..base import SOLVER_SETTINGS_ADDED, Case, Choice, Integer, Integers, OutputPath, Real, \
    RunRows, SolverName, Threads, Time, options, plan_steps, run_sim, solver_settings
from . import _cell_motion as cm
from ._common import DENSITY, VISCOSITY

#: the issue's tolerance [um] on the layer thickness against the finest run
TOLERANCE_UM = 0.5
#: the tolerance on the mean velocity (the flow rate) against the finest run, relative: the layer
#: can agree while the suspension's flow does not (measured 2026-12-18: 40 %, 0.73 mm/s on
#: h = 0.5 um against 2.97 mm/s on h = 1/3 um, the layers 1.69 and 1.65 um)
FLOW_TOLERANCE = 0.1
#: the seed's wall shear rate [1/s]
WALL_SHEAR_RATE = 1100.0


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    resolutions: Integers(ge=20, at_least=2, example="100,150,200",
                          purpose="resolutions to compare") = (100, 150, 200)
    """Grid nodes across the channel's width, at least two, each once, one run each (the seed:
    350, h = 1/7 um). Default 100,150,200 (h = 0.5, 0.33, 0.25 um)."""
    hematocrit: Real(gt=0, lt=0.6) = 0.4
    """Red-cell area fraction (2D hematocrit). Default 0.4."""
    platelets: Integer(ge=0) = 0
    """Platelets packed with the red cells. Default 0 (the layer is the red cells')."""
    arrangement: Choice("structured", "random") = "structured"
    """How the cells start (``packing.arrangement``): the seed's structured lattice with jitter,
    or random sequential addition (jams near 37 % on grids of h = 0.5 um). Default structured."""
    preset: Choice("reduced", "seed") = "reduced"
    """Red-cell moduli: reduced (K = 4 dyn/cm) or seed (Table I). Default reduced."""
    width: Real(gt=0) = 50.0
    """Channel width [um], written without the unit. Default 50 (the seed's)."""
    length: Real(gt=0) = 50.0
    """Periodic channel length [um], written without the unit. Default 50 (the seed's is 100:
    half the cells for half the cost)."""
    t_end: Time(gt=0) = 0.02
    """Simulated time of each run, e.g. '20 ms'. Default 20 ms."""
    sample: Time(gt=0) = 5e-4
    """Simulated time between samples of the layer. Default 0.5 ms."""
    seed: Integer(ge=0) = 1
    """Seed of the packing. Default 1."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""
    rows: OutputPath() = None
    """JSON-lines file that keeps each run as it ends; rerun with the same file and the runs
    already in it are read back. Default: none."""


def channel_scene(o: Options, n: int, dt: float, cells: "list | None" = None) -> dict:
    """Scene dict of the whole-blood channel with ``n`` nodes across (h = width / n), started
    developed; with ``cells`` (a list of [[cells]] tables) instead of the packing."""
    W, L = o.width * 1e-6, o.length * 1e-6
    h = W / n
    nx = max(4, round(L / h))
    raw = {"name": "cell_free_layer", "solver": o.solver, "seed": o.seed,
           "domain": {"length": f"{nx * h!r} m", "width": f"{W!r} m", "h": f"{h!r} m"},
           "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
           "flow": {"drive": "wall_shear_rate", "wall_shear_rate": f"{WALL_SHEAR_RATE!r} 1/s",
                    "initial": "developed"},
           "time": {"dt": f"{dt!r} s", "duration": f"{o.t_end!r} s"},
           "lbm": {"collision": "trt"},
           "output": {"profile_plot": False},
           "machine": {"threads": int(o.threads)}}
    if cells is None:
        # the gap h: at h/2 the walls hold the cells next to them (README, "The first ensembles")
        raw["packing"] = {"hematocrit": o.hematocrit, "platelets": o.platelets,
                          "platelet_diameter": "2.38 um", "preset": o.preset,
                          "gap": f"{h!r} m", "arrangement": o.arrangement}
    else:
        raw["cells"] = cells
    return raw


_PACKED: dict = {}


def packed_cells(o: Options) -> list:
    """The [[cells]] tables the packing places on the coarsest grid (seeded: the same for the
    same options; made once per process for check and run)."""
    from ibframe.scene import load_scene, scene_to_dict
    from ibframe.simulation import build
    raw = channel_scene(o, min(o.resolutions), 1e-9)
    key = repr(raw)
    if key not in _PACKED:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(load_scene(raw))
        _PACKED[key] = scene_to_dict(sim.scene)["cells"]
    return _PACKED[key]


def grid_dt(o: Options, n: int, cells: list) -> tuple[float, str]:
    """(dt [s], what set it) on the grid with n nodes across: 0.7 of the stiffest membrane's
    explicit-IB limit, capped by the LBM at the seed's tau or the FFT solver's Courant number at
    the centreline speed (:func:`validation.cases._cell_motion.capped_dt`)."""
    h = o.width * 1e-6 / n
    u_max = WALL_SHEAR_RATE * o.width * 1e-6 / 4
    return cm.capped_dt(channel_scene(o, n, 1e-9, cells), o.solver, h, wall_speed=u_max)


class LayerRecorder:
    """A callback: time [s], the layer [m] by both definitions at both walls, and the flow: the
    mean velocity [m/s] and the wall shear rates [1/s] at both walls."""

    def __init__(self):
        self.t, self.values, self.flow = [], [], []

    def __call__(self, sim) -> None:
        from ibframe.blood import cell_free_layer
        st = sim.structures
        X = st.X[st.slice(st.structures.index(sim.cells))]
        rbc = np.array([c.kind == "rbc" for c in sim.scene.cells])
        c = cell_free_layer(X, sim.cells.body_offsets(), rbc, 0.0, sim.scene.domain.width,
                            sim.scene.domain.length)
        self.t.append(sim.solver.t)
        self.values.append([c["membrane"]["bottom"], c["membrane"]["top"],
                            c["centres"]["bottom"], c["centres"]["top"]])
        from ibframe.blood import scene_wall_shear_rates
        ux = sim.solver.fields()["velocity"][0]
        b, tp = scene_wall_shear_rates(sim.scene, ux.mean(axis=-1), sim.scene.domain.h)
        self.flow.append([float(ux.mean()), float(b), float(tp)])


def _one(o: Options, n: int, cells: list, kept: RunRows) -> dict:
    key = {"options": {k: v for k, v in dataclasses.asdict(o).items()
                       if k not in ("threads", "rows", "resolutions")}, "n": n,
           "gap": "h of the coarsest grid",     # rows packed at h/2 (before 2026-12-18) differ
           **solver_settings(o.solver)}
    row = kept.get(key)
    if row is not None:
        return dict(row)
    from ibframe.scene import load_scene, steps_of
    from ibframe.simulation import TimeInterval, build
    dt, why = grid_dt(o, n, cells)
    raw = channel_scene(o, n, dt, cells)
    plan_steps(steps_of(load_scene(raw))[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        sim = build(load_scene(raw))
    rec = LayerRecorder()
    rec(sim)
    sim.add_callback(rec, TimeInterval(o.sample), "layer")
    t0 = time.perf_counter()
    run_sim(sim, f"{o.solver} {n} across")
    wall = time.perf_counter() - t0
    t, v = np.asarray(rec.t), np.asarray(rec.values) * 1e6
    use = t >= o.t_end / 2 - 1e-12
    mean = np.nanmean(v[use], axis=0)
    flow = np.asarray(rec.flow)
    fmean = np.mean(flow[use], axis=0)
    row = {"n_across": n, "h_m": o.width * 1e-6 / n, "dt_s": dt, "dt_rule": why,
           "steps": int(sim.solver.step_count), "wall_seconds": wall,
           "simulated_ms_per_wall_hour": sim.solver.t * 1e3 / (wall / 3600.0),
           "cells": len(cells), "n_markers": int(sim.cells.n_markers),
           "cfl_membrane_um": mean[:2].tolist(), "cfl_centres_um": mean[2:].tolist(),
           "cfl_membrane_mean_um": float(np.mean(mean[:2])),
           "cfl_centres_mean_um": float(np.mean(mean[2:])),
           "mean_velocity_m_s": float(fmean[0]),
           "mean_velocity_start_m_s": float(flow[0, 0]),
           "wall_shear_rate_1_s": fmean[1:].tolist(),
           "wall_shear_rate_mean_1_s": float(np.mean(fmean[1:])),
           "series": {"t_s": t.tolist(), "cfl_um": v.tolist(),
                      "mean_velocity_m_s": flow[:, 0].tolist(),
                      "wall_shear_rate_1_s": flow[:, 1:].tolist()}}
    return dict(kept.put(key, row))


def coarsest_within(rows: list, key: str = "cfl_membrane_mean_um",
                    tolerance: float = TOLERANCE_UM, relative: bool = False) -> "int | None":
    """The smallest n_across whose ``key`` is within ``tolerance`` of the finest row's (of
    |finest| times it when ``relative``); None when a row lacks the key (rows kept before it)."""
    if any(r.get(key) is None for r in rows):
        return None
    finest = max(rows, key=lambda r: r["n_across"])
    tol = tolerance * abs(finest[key]) if relative else tolerance
    ok = [r["n_across"] for r in rows if abs(r[key] - finest[key]) <= tol]
    return min(ok) if ok else None


def run(o: Options) -> dict:
    kept = RunRows(o.rows, added=SOLVER_SETTINGS_ADDED)
    cells = packed_cells(o)
    rows = [_one(o, n, cells, kept) for n in sorted(o.resolutions)]
    finest = rows[-1]
    for r in rows:
        r["membrane_minus_finest_um"] = r["cfl_membrane_mean_um"] - finest["cfl_membrane_mean_um"]
        r["centres_minus_finest_um"] = r["cfl_centres_mean_um"] - finest["cfl_centres_mean_um"]
    kinds = [c.get("kind", "rbc") for c in cells]
    return {"case": "cell-free-layer", "solver": o.solver, "hematocrit": o.hematocrit,
            "red_cells": kinds.count("rbc"), "platelets": kinds.count("platelet"),
            "preset": o.preset, "width_um": o.width, "length_um": o.length,
            "t_end_s": o.t_end, "window_s": [o.t_end / 2, o.t_end], "runs": rows,
            "tolerance_um": TOLERANCE_UM,
            "coarsest_within_tolerance": coarsest_within(rows),
            "coarsest_within_tolerance_centres": coarsest_within(rows, "cfl_centres_mean_um"),
            "flow_tolerance": FLOW_TOLERANCE,
            "coarsest_within_flow_tolerance": coarsest_within(rows, "mean_velocity_m_s",
                                                              FLOW_TOLERANCE, relative=True),
            "runs_read_back": kept.reused}


def check(o: Options) -> None:
    """Refuse, before any work: a sample interval longer than the run, a packing that fails (it
    is made here, on the coarsest grid), a grid the solver cannot build, a run shorter than its
    grid's step."""
    from ibframe.errors import SceneError

    from ..base import OptionError
    if o.sample > o.t_end:
        raise OptionError(f"--sample {o.sample:g} s is longer than the run (--t-end "
                          f"{o.t_end:g} s): --sample must be <= --t-end")
    what = f"--solver {o.solver}, --width {o.width:g}, --length {o.length:g}"
    try:
        cells = packed_cells(o)
    except SceneError as exc:
        raise OptionError(f"--hematocrit {o.hematocrit:g}, --platelets {o.platelets} ({what}, "
                          f"--resolutions {min(o.resolutions)}, the coarsest): the packing "
                          f"fails: {exc}") from None
    for n in sorted(set(o.resolutions)):
        try:
            dt = grid_dt(o, n, cells)[0]     # builds the grid's scene
        except SceneError as exc:
            raise OptionError(f"--resolutions {n} ({what}): the run's scene is refused: "
                              f"{exc}") from None
        if o.t_end < dt:
            raise OptionError(f"--t-end {o.t_end:g} s is shorter than one time step on the "
                              f"grid {n} across ({dt:.3g} s): --t-end must be >= {dt:.3g} s")


def summary(r: dict) -> list[str]:
    lines = [f"  {r['solver']}, {100 * r['hematocrit']:g} % hematocrit ({r['red_cells']} red "
             f"cells, {r['platelets']} platelets, preset {r['preset']}), {r['width_um']:g} x "
             f"{r['length_um']:g} um, {r['t_end_s'] * 1e3:g} ms (layer averaged over "
             f"{r['window_s'][0] * 1e3:g}-{r['window_s'][1] * 1e3:g} ms, both walls):"]
    for x in r["runs"]:
        lines.append(f"  {x['n_across']} across (h = {x['h_m'] * 1e6:.3g} um): layer "
                     f"{x['cfl_membrane_mean_um']:.3g} um by membranes "
                     f"({x['membrane_minus_finest_um']:+.2f} vs finest), "
                     f"{x['cfl_centres_mean_um']:.3g} um by centres "
                     f"({x['centres_minus_finest_um']:+.2f}); dt {x['dt_s']:.3g} s ("
                     f"{x['dt_rule']}), {x['wall_seconds']:.0f} s wall, "
                     f"{x['simulated_ms_per_wall_hour']:.3g} simulated ms per wall hour; "
                     f"mean velocity {x['mean_velocity_start_m_s'] * 1e3:.3g} -> "
                     f"{x['mean_velocity_m_s'] * 1e3:.3g} mm/s, wall shear rate "
                     f"{x['wall_shear_rate_mean_1_s']:.0f} 1/s")
    lines.append(f"  coarsest grid within {r['tolerance_um']:g} um of the finest: "
                 f"{r['coarsest_within_tolerance']} across (membranes), "
                 f"{r['coarsest_within_tolerance_centres']} (centres); within "
                 f"{100 * r['flow_tolerance']:g} % of its mean velocity (the flow rate): "
                 f"{r['coarsest_within_flow_tolerance']} across")
    return lines


def figure(result: dict, path) -> list:
    from ..plots import plot_cell_free_layer
    return [plot_cell_free_layer(result, path)]


CASE = Case("cell-free-layer", "the whole-blood cell-free layer against the grid (the same "
            "packed cells on every grid): the coarsest resolution within 0.5 um of the finest",
            Options, run, summary, figure, check)
