"""Side by side: one scene on several solvers, IB schemes, grids and time steps, each run's error
against the wall-clock seconds it took (issue 16: "chart one against the other").

    ibframe compare examples/poiseuille.toml --solvers lbm,fftns --resolutions 25,50,100
    ibframe validate compare --scene SCENE ...          (the same)

Each run is the scene with ``domain.h = W / n`` for every ``--resolutions`` n (nodes across the
width W), on each solver and scheme, at each ``--dts`` dt or, without it, the automatic dt: the
scene's dt scaled diffusively, dt_0 (h / h_0)^2 (which keeps the LBM's tau), and at most the
largest dt the planner gives (:func:`ibframe.planner.largest_planned_dt`: 0.7 of the smallest
estimated limit). The cells keep their marker spacing in units of h. ``--kernels``,
``--presets`` and ``--grids`` (the FFT solver's) add curves: every combination asked, each with
its own reference (``same``) or all against the first curve's finest run (``first``).

The error of a run (``--metric``, default ``auto``):

- ``profile``: the relative L2 error of the x-averaged velocity profile at the end against the
  analytic one (channel flows without cells: the auto choice when there is one);
- ``centroid_path``: the cells' centroids sampled at 20 times over the run, RMS distance [m]
  from the reference run's at the same times (linear interpolation in time): auto for scenes
  with cells. The reference (``--reference``): the finest grid (then the smallest dt) of the
  same solver and scheme (``same``, the default: self-convergence), or of the first solver and
  scheme (``first``: the solvers' differences count as error);
- ``inclination``: mean |angle - reference| [deg] of the cells' major axes at the end;
- ``axis_ratio``: mean |ratio / reference - 1| at the end;
- ``cell_free_layer``: |layer - reference| [m], the mean over both walls at the end of the
  red-cell-membrane definition (:func:`ibframe.blood.cell_free_layer`).

Every run keeps all the measures it can; ``error`` is the chosen one. A run that blows up
(SimulationError) or that its solver refuses (SceneError) is a point too, drawn as a failure
at the wall time it took. The figure: error against wall seconds, log-log, one curve per
solver, scheme and varied setting, the Pareto front (no other run both faster and more
accurate) marked.
"""
from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np

from ibframe.errors import IbframeWarning, SceneError, SimulationError

from ..base import (Case, Choice, Choices, Integers, OptionError, Reals, SchemeNames, SolverNames,
                    Threads, Time, options, plan_steps, run_sim)
from .kernel_mobility import KernelNames
from .rbc_shear import _optional

#: samples of the cells' centroids over a run
SAMPLES = 20
METRICS = ("auto", "profile", "centroid_path", "inclination", "axis_ratio", "cell_free_layer")
#: the unit each metric's error is drawn in: (label, factor from SI)
UNITS = {"profile": ("relative L2 error", 1.0), "centroid_path": ("centroid path RMS [um]", 1e6),
         "inclination": ("inclination error [deg]", 1.0),
         "axis_ratio": ("relative axis-ratio error", 1.0),
         "cell_free_layer": ("cell-free layer error [um]", 1e6)}


def _scene_file(v):
    from pathlib import Path
    if v is None:
        return None
    p = Path(str(v).strip())
    if not p.is_file():
        from ..base import _fail
        _fail(f"a scene TOML file that exists ({str(p)!r} does not)")
    return str(p)


def SceneFile():
    from typing import Annotated, Optional

    from pydantic import BeforeValidator
    return Annotated[Optional[str], BeforeValidator(_scene_file)]


@options
class Options:
    scene: SceneFile() = None
    """The scene TOML file (``ibframe compare SCENE`` gives it). Required."""
    solvers: SolverNames() = ("lbm", "fftns")
    """Fluid solvers, written a,b. Default lbm,fftns."""
    schemes: SchemeNames() = ("explicit",)
    """IB time schemes, written a,b (implicit: the FFT solver in Stokes mode). Default
    explicit."""
    resolutions: _optional(Integers(ge=4, example="25,50,100", at_least=1)) = None
    """Nodes across the width, each a grid. Default: the scene's n/4, n/2 and n."""
    dts: _optional(Reals(gt=0, unit="s", example="1e-8,2e-8")) = None
    """Time steps [s], each a run on every grid. Default: the automatic dt (module docstring)."""
    metric: Choice(*METRICS) = "auto"
    """The error drawn: profile, centroid_path, inclination, axis_ratio, cell_free_layer or
    auto (profile where the scene has an analytic one, else centroid_path). Default auto."""
    reference: Choice("same", "first") = "same"
    """The reference of the cell measures: 'same' (each solver and scheme against its own finest
    run: self-convergence) or 'first' (every run against the finest run of the first solver and
    scheme: the solvers' differences included). Default same."""
    t_end: _optional(Time(gt=0)) = None
    """Simulated time of every run, e.g. '1 ms'. Default: the scene's time.duration."""
    kernels: _optional(KernelNames()) = None
    """Delta kernels (``ib.delta``), written a,b, one curve each, e.g. peskin4,cosine4.
    Default: the scene's."""
    presets: _optional(Choices("seed", "reduced")) = None
    """Red-cell stiffness presets (every rbc's and the packing's ``preset``), written a,b, one
    curve each. Default: the scene's."""
    grids: _optional(Choices("collocated", "mac")) = None
    """The FFT solver's grids (``fftns.grid``), written a,b, one curve each (the other solvers
    run once). Default: the scene's."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""


def _base(o: Options) -> dict:
    from ibframe.scene import read_scene_dict
    return read_scene_dict(o.scene)


def _loaded(raw: dict):
    from ibframe.scene import load_scene
    return load_scene(raw)


def _resolutions(o: Options, scene) -> tuple:
    if o.resolutions:
        return tuple(sorted(set(o.resolutions)))
    n0 = int(round(scene.domain.width / scene.domain.h))
    return tuple(sorted({max(4, n0 // 4), max(4, n0 // 2), n0}))


#: the settings a curve can vary besides the solver and scheme: point key -> option
VARIED = {"kernel": "kernels", "preset": "presets", "grid": "grids"}


def _settings(o: Options, solver: str) -> list[dict]:
    """Every combination of the asked kernels, presets and grids for one solver ({} entries
    for what is not varied; grids only on the FFT solver)."""
    out = [{}]
    for key, opt in VARIED.items():
        values = getattr(o, opt)
        if not values or (key == "grid" and solver != "fftns"):
            continue
        out = [{**d, key: v} for d in out for v in values]
    return out


def curve(p: dict) -> tuple:
    """A point's curve: solver, scheme and the varied settings (None where not varied)."""
    return (p["solver"], p["scheme"]) + tuple(p.get(k) for k in VARIED)


def curve_label(key: tuple) -> str:
    return ", ".join(str(x) for x in key if x is not None)


def _apply(raw: dict, var: dict) -> dict:
    """The varied settings written into a scene dict."""
    if "kernel" in var:
        raw["ib"] = dict(raw.get("ib", {}), delta=var["kernel"])
    if "preset" in var:
        raw["cells"] = [dict(c, preset=var["preset"]) if c.get("kind", "rbc") == "rbc" else c
                        for c in raw.get("cells", [])]
        if raw.get("packing", {}).get("hematocrit"):
            raw["packing"] = dict(raw["packing"], preset=var["preset"])
    if "grid" in var:
        raw["fftns"] = dict(raw.get("fftns", {}), grid=var["grid"])
    return raw


def _variant(base: dict, o: Options, solver: str, scheme: str, n: int, dt: "float | None",
             h0: float, dt0: float, var: "dict | None" = None) -> "tuple[dict, str]":
    """The scene dict of one run (``var``: the varied settings, :func:`_settings`) and how its dt
    was chosen."""
    from ibframe.simulation import build
    from ibframe.planner import largest_planned_dt
    from ._common import stokes_if_needed
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    raw["solver"] = solver
    sc = _loaded(base)
    h = sc.domain.width / n
    raw["domain"] = dict(raw.get("domain", {}), h=f"{h!r} m")
    raw["ib"] = dict(raw.get("ib", {}), scheme=scheme)
    raw["machine"] = dict(raw.get("machine", {}), threads=o.threads)
    raw["output"] = dict(raw.get("output", {}), fields=[])
    if "checkpoint" in raw:
        raw["checkpoint"] = dict(raw["checkpoint"], interval=None)
    if o.t_end is not None:
        raw["time"] = dict(raw.get("time", {}), duration=f"{o.t_end!r} s")
    raw = _apply(raw, var or {})
    raw = stokes_if_needed(raw, solver, scheme)
    if dt is not None:
        raw["time"] = dict(raw["time"], dt=f"{dt!r} s")
        return raw, "given (--dts)"
    dt = dt0 * (h / h0) ** 2
    why = "the scene's dt scaled as h^2"
    raw["time"] = dict(raw["time"], dt=f"{dt!r} s")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            probe = build(_loaded(raw))
        cap = largest_planned_dt(probe.model.stability_limits())
    except SceneError:
        cap = None
    if cap is not None and cap < dt:
        dt, why = cap, "0.7 of the smallest estimated limit (ibframe plan)"
        raw["time"] = dict(raw["time"], dt=f"{dt!r} s")
    return raw, why


def _steps(raw: dict) -> int:
    """The steps of a run (0 for one its scene refuses: it becomes a 'refused' point)."""
    try:
        sc = _loaded(raw)
    except SceneError:
        return 0
    return int(round(sc.time.duration / sc.time.dt))


class _Sampler:
    """The cells' centroids (and the time) every SAMPLES-th of the run."""

    def __init__(self):
        self.t, self.c = [], []

    def __call__(self, sim):
        self.t.append(sim.solver.t)
        self.c.append(sim.cells.diagnostics(sim.structures.X)["centroid"].copy())


def _measures(sim, sampler) -> dict:
    from ibframe.blood import cell_free_layer
    out = {"profile": sim.profile_error()}
    if sim.cells is not None:
        d = sim.cells.diagnostics(sim.structures.X)
        out["inclination_deg"] = [math.degrees(a) for a in d["inclination"]]
        out["axis_ratio"] = list(map(float, d["axis_ratio"]))
        out["centroid_t_s"] = list(map(float, sampler.t))
        out["centroid_m"] = [c.tolist() for c in sampler.c]
        rbc = np.array([c.kind == "rbc" for c in sim.scene.cells])
        if rbc.any() and sim.scene.domain.y_boundary == "walls":
            try:
                lay = cell_free_layer(sim.structures.X[:sim.cells.n_markers],
                                      sim.cells.offsets, rbc, 0.0, sim.scene.domain.width,
                                      sim.scene.domain.length)["membrane"]
                out["cell_free_layer_m"] = float(np.nanmean([lay["bottom"], lay["top"]]))
            except Exception:        # noqa: BLE001 (a layer that cannot be measured: none)
                out["cell_free_layer_m"] = None
    return out


def _one(raw: dict, label: str) -> dict:
    from ibframe.simulation import TimeInterval, build
    row: dict = {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(_loaded(raw))
    except SceneError as e:
        return {"outcome": "refused", "message": str(e), "wall_seconds": 0.0}
    sampler = _Sampler()
    if sim.cells is not None:
        sampler(sim)
        sim.add_callback(sampler, TimeInterval(sim.scene.time.duration / SAMPLES), "compare")
    row.update(dt_s=sim.scene.time.dt, h_m=sim.scene.domain.h,
               markers=int(sim.structures.n_markers), steps=int(round(
                   sim.scene.time.duration / sim.scene.time.dt)))
    t0 = time.perf_counter()
    try:
        run_sim(sim, label)
        sim.model.guard()           # once more at the end: a run shorter than the guard's interval
    except SimulationError as e:
        return {**row, "outcome": "failed", "message": str(e),
                "wall_seconds": time.perf_counter() - t0, "steps_done": sim.solver.step_count}
    row["wall_seconds"] = time.perf_counter() - t0
    if sim.cells is not None and (not sampler.t or sampler.t[-1] < sim.solver.t):
        sampler(sim)
    row["outcome"] = "ran"
    row.update(_measures(sim, sampler))
    return row


def _path_rms(a: dict, ref: dict) -> "float | None":
    ta, ca = np.array(a["centroid_t_s"]), np.array(a["centroid_m"])
    tr, cr = np.array(ref["centroid_t_s"]), np.array(ref["centroid_m"])
    if ca.shape[1:] != cr.shape[1:] or len(tr) < 2:
        return None
    t = ta[(ta >= tr[0]) & (ta <= tr[-1])]
    if not len(t):
        return None
    d2 = []
    for k in range(ca.shape[1]):
        for c in (0, 1):
            r = np.interp(t, tr, cr[:, k, c])
            s = np.interp(t, ta, ca[:, k, c])
            d2.append((s - r) ** 2)
    return float(np.sqrt(np.mean(d2)))


def _error(row: dict, ref: "dict | None", metric: str) -> "float | None":
    if metric == "profile":
        return row.get("profile")
    if ref is None or ref is row or "inclination_deg" not in row:
        return None
    if metric == "centroid_path":
        return _path_rms(row, ref)
    if metric == "inclination":
        d = [abs(((a - b) + 90) % 180 - 90) for a, b in zip(row["inclination_deg"],
                                                              ref["inclination_deg"])]
        return float(np.mean(d))
    if metric == "axis_ratio":
        return float(np.mean([abs(a / b - 1) for a, b in zip(row["axis_ratio"],
                                                               ref["axis_ratio"])]))
    if metric == "cell_free_layer":
        a, b = row.get("cell_free_layer_m"), ref.get("cell_free_layer_m")
        return None if a is None or b is None else abs(a - b)
    return None


def pareto(points: list[dict]) -> list[int]:
    """Indices of the runs on the Pareto front of (wall seconds, error): none other is at most
    as slow and as wrong and better in one (runs without an error or that did not run: out)."""
    ok = [i for i, p in enumerate(points) if p.get("error") is not None
          and p.get("outcome") == "ran"]
    front = []
    for i in ok:
        wi, ei = points[i]["wall_seconds"], points[i]["error"]
        if not any(points[j]["wall_seconds"] <= wi and points[j]["error"] <= ei
                   and (points[j]["wall_seconds"] < wi or points[j]["error"] < ei)
                   for j in ok if j != i):
            front.append(i)
    return sorted(front, key=lambda i: points[i]["wall_seconds"])


def check(o: Options) -> None:
    if o.scene is None:
        raise OptionError("--scene: give the scene file (ibframe compare SCENE)")
    try:
        sc = _loaded(_base(o))
    except SceneError as e:
        raise OptionError(f"--scene {o.scene!r}: {e}") from None
    L, W = sc.domain.length, sc.domain.width
    for n in o.resolutions or ():
        cells = L * n / W
        if abs(cells - round(cells)) > 1e-9 * max(1.0, cells):
            raise OptionError(f"--resolutions {n}: h = W / n = {W / n:.4g} m does not divide the "
                              f"scene's length {L:.4g} m ({cells:.4g} spacings); give n with "
                              f"n L / W whole (L / W = {L / W:.4g})")


def run(o: Options) -> dict:
    from ibframe.flow import analytic_ux
    base = _base(o)
    sc = _loaded(base)
    metric = o.metric
    if metric == "auto":
        has_profile = analytic_ux(sc, np.array([0.0]), 0.0) is not None and not sc.cells \
            and not sc.packing.hematocrit and not sc.packing.platelets
        metric = "profile" if has_profile else "centroid_path"
    ns = _resolutions(o, sc)
    dts = tuple(o.dts) if o.dts else (None,)
    combos = [(s, k, v, n, dt) for s in o.solvers for k in o.schemes for v in _settings(o, s)
              for n in ns for dt in dts]
    raws = [_variant(base, o, s, k, n, dt, sc.domain.h, sc.time.dt, v)
            for s, k, v, n, dt in combos]
    plan_steps(sum(_steps(r) for r, _ in raws))
    points = []
    for (s, k, v, n, dt), (raw, why) in zip(combos, raws):
        row = _one(raw, " ".join([s, k, *map(str, v.values()), f"{n} across"]))
        points.append({"solver": s, "scheme": k, **{key: v.get(key) for key in VARIED},
                       "n_across": n, "dt_rule": why, **row})
    first = curve(points[0])
    for p in points:                          # the reference: finest grid, then smallest dt
        key = curve(p) if o.reference == "same" else first
        same = [q for q in points if curve(q) == key and q["outcome"] == "ran"]
        ref = max(same, key=lambda q: (q["n_across"], -q["dt_s"])) if same else None
        p["reference"] = None if ref is None else {"n_across": ref["n_across"],
                                                   "dt_s": ref["dt_s"]}
        p["is_reference"] = ref is p and metric != "profile"
        p["error"] = None if p["outcome"] != "ran" else _error(p, ref, metric)
    front = pareto(points)
    for i, p in enumerate(points):
        p["pareto"] = i in front
    return {"case": "compare", "scene": sc.name, "scene_file": o.scene, "metric": metric,
            "reference": o.reference,
            "solvers": list(o.solvers), "schemes": list(o.schemes), "resolutions": list(ns),
            "varied": {key: list(getattr(o, opt)) for key, opt in VARIED.items()
                       if getattr(o, opt)},
            "points": points, "pareto_front": front}


def summary(r: dict) -> list[str]:
    label, f = UNITS[r["metric"]]
    out = [f"  compare '{r['scene']}': {label} against wall seconds"]
    for p in r["points"]:
        head = f"  {curve_label(curve(p)):24s} {p['n_across']:5d} across"
        if p["outcome"] != "ran":
            out.append(f"{head}: {p['outcome'].upper()} after {p['wall_seconds']:.3g} s: "
                       f"{p['message']}")
            continue
        err = ("reference" if p["is_reference"] else "n/a" if p["error"] is None
               else f"{p['error'] * f:.3g}")
        out.append(f"{head}, dt {p['dt_s']:.3g} s ({p['dt_rule']}): error {err}, "
                   f"{p['wall_seconds']:.3g} s" + ("  [Pareto]" if p["pareto"] else ""))
    return out


def figure(r: dict, path) -> list:
    """Error against wall seconds (log-log), one curve per solver and scheme (by dt, then grid),
    the Pareto front as a dashed line, failures as crosses on the bottom edge."""
    from pathlib import Path

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    label, f = UNITS[r["metric"]]
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    pts = r["points"]
    good = [p for p in pts if p["error"] is not None and p["error"] > 0]
    lo = min((p["error"] * f for p in good), default=1.0)
    groups = sorted({curve(p) for p in pts}, key=str)
    for key in groups:
        name = curve_label(key)
        mine = [p for p in good if curve(p) == key]
        mine.sort(key=lambda p: (p["dt_s"], p["n_across"]))
        if mine:
            line, = ax.loglog([p["wall_seconds"] for p in mine], [p["error"] * f for p in mine],
                              "o-", label=name)
            for p in mine:
                ax.annotate(f"{p['n_across']}", (p["wall_seconds"], p["error"] * f),
                            textcoords="offset points", xytext=(4, 3), fontsize=7)
        bad = [p for p in pts if curve(p) == key and p["outcome"] != "ran"]
        if bad:
            ax.scatter([max(p["wall_seconds"], 1e-3) for p in bad], [lo / 3] * len(bad),
                       marker="x", s=60, color="red", zorder=5,
                       label=f"{name}: {len(bad)} failed / refused")
    front = [pts[i] for i in r["pareto_front"]]
    if len(front) > 1:
        ax.loglog([p["wall_seconds"] for p in front], [p["error"] * f for p in front], "k--",
                  lw=1, label="Pareto front")
    elif front:
        ax.scatter([front[0]["wall_seconds"]], [front[0]["error"] * f], s=120,
                   facecolors="none", edgecolors="k", label="Pareto front")
    ax.set_xlabel("wall-clock seconds (this machine)")
    ax.set_ylabel(label)
    ax.set_title(f"{r['scene']}: error against cost (labels: nodes across)", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return [path]


CASE = Case("compare", "one scene on several solvers, schemes, grids and dts: error against "
            "wall seconds, the Pareto front, failures", Options, run, summary, figure, check)
