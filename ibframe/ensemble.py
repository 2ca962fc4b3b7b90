"""Ensembles: N realisations of one scene that differ only in their random placements, run on
Dask (``dask.distributed``), each to its own HDF5 file, pooled into one platelet histogram.

Crowl & Fogelson 2010 (section 4.2, Fig. 9) needed six runs per hematocrit (72 platelets) to see
the platelets' near-wall excess at all: one run's dozen platelets give a histogram too noisy to
read. ``ibframe ensemble SCENE --runs N`` makes that a command:

* run i uses the scene with ``seed = S + i`` (S: ``--seed``, default the scene's own ``seed``),
  so its generator packs other cells (``[packing]``); every run writes
  ``OUT/run_<i>/<name>.h5`` and checkpoints beside it on a wall-clock schedule;
* the runs are Dask tasks: a ``LocalCluster`` of one single-threaded worker process per core by
  default, or the scheduler at ``--scheduler ADDRESS`` (then the workers must see ``OUT``, a
  shared folder, and have ibframe installed): a study that outgrows one machine changes
  nothing else;
* one progress bar counts the steps of all runs (each run writes ``progress.json`` every
  second); a run that fails is reported with its error and does not stop the others; a run
  that ends writes ``member.json``;
* rerunning the same command resumes: finished runs are read back (``member.json``), the others
  continue from their newest checkpoint (a restart is bit for bit the uninterrupted run);
* the aggregate (``OUT/ensemble.json``, ``OUT/ensemble.h5``, ``OUT/ensemble.png``) pools the
  platelets of all finished runs over the averaging window (``--average-from``, default the
  later half of the run) into the folded lateral concentration and its near-wall excess with
  bootstrap intervals over platelets (:func:`ibframe.blood.near_wall_excess`), and gives each
  run's cell-free layer (:func:`ibframe.blood.cell_free_layer`, both definitions) over the
  same window; ``ensemble.h5`` also keeps every run's time series (``/series/run_<i>``: t,
  the layer at each wall by both definitions, the platelets' lateral positions) and
  ``OUT/ensemble_series.png`` draws them against time (the seed's Figs. 8 and 10).
"""
from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from .errors import IbframeError, SceneError

#: wall seconds between a run's checkpoints unless its scene sets checkpoint.wall_interval
DEFAULT_CHECKPOINT_S = 120.0
#: the near-wall band of the enrichment statistic [m] (:func:`ibframe.blood.near_wall_enrichment`)
ENRICHMENT_WITHIN = 5e-6
#: seconds the command waits for an existing scheduler to answer
CONNECT_TIMEOUT_S = 10.0


class EnsembleInterrupted(IbframeError):
    """Ctrl-C during an ensemble: the runs keep their checkpoints; the same command resumes."""


def member_overrides(overrides, seed: int, threads: int, checkpoint_s: "float | None") -> list:
    """The ``--set`` strings of one run: the command's, then its seed, its threads and (when
    given) its wall-clock checkpoint interval."""
    out = list(overrides) + [f"seed={int(seed)}", f"machine.threads={int(threads)}"]
    if checkpoint_s is not None:
        out.append(f'checkpoint.wall_interval="{checkpoint_s!r} s"')
    return out


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=float))
    os.replace(tmp, path)


def _newest_checkpoint(directory: Path, stem: str) -> "Path | None":
    found = sorted(directory.glob(f"{stem}_step*.ckpt.h5"))
    return found[-1] if found else None


def read_member(directory) -> "dict | None":
    """A finished run's ``member.json`` (None when the run has not finished)."""
    p = Path(directory) / "member.json"
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def finished(directory, seed: int, duration: float) -> "dict | None":
    """The run in ``directory`` as its ``member.json`` says (with read_back = True) if it has
    this seed, reached ``duration`` [s] and its file is there; else None."""
    m = read_member(directory)
    if m is not None and m.get("seed") == seed and m["t"] >= duration * (1 - 1e-9) \
            and Path(m["h5"]).is_file():
        return dict(m, read_back=True)
    return None


def run_member(scene_path: str, overrides: list, directory: str, index: int,
               solver: "str | None" = None) -> dict:
    """One realisation (a Dask task; also callable directly): build the scene with
    ``overrides``, continue from the newest checkpoint in ``directory`` if there is one, run
    to the scene's duration writing there, and return (and write as ``member.json``) {"index",
    "seed", "h5", "t", "steps", "wall_seconds", "resumed_from"}. A finished run whose
    member.json reaches the duration is returned without work."""
    from .scene import load_scene
    from .simulation import WallTimeInterval, build

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    scene = load_scene(scene_path, overrides=overrides, solver=solver)
    done = finished(d, scene.seed, scene.time.duration)
    if done is not None:
        return done
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = build(scene)
    stem = scene.output.name or scene.name
    ckpt = _newest_checkpoint(d, stem)
    n_total = sim.end_step()
    progress = d / "progress.json"

    def report(s):
        _write_json(progress, {"step": int(s.solver.step_count), "of": n_total})

    sim.add_callback(report, WallTimeInterval(1.0), "ensemble_progress")
    res = sim.run(progress=False, directory=d, restart=ckpt)
    report(sim)
    out = {"index": int(index), "seed": int(scene.seed), "h5": str(res.h5_path),
           "t": float(res.t), "steps": int(sim.solver.step_count),
           "wall_seconds": float(res.wall_seconds_total),
           "resumed_from": str(ckpt) if ckpt is not None else None}
    _write_json(d / "member.json", out)
    return out


def _progress_of(directory: Path) -> int:
    try:
        return int(json.loads((directory / "progress.json").read_text())["step"])
    except (OSError, ValueError, KeyError):
        return 0


def _client(scheduler: "str | None", workers: int):
    """A dask.distributed Client: of the scheduler at ``scheduler``, or of a new LocalCluster
    of ``workers`` single-threaded worker processes. Returns (client, cluster or None)."""
    import logging

    from distributed import Client, LocalCluster
    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT_S), None
        except (OSError, TimeoutError, ValueError) as exc:
            raise IbframeError(f"--scheduler {scheduler!r}: no Dask scheduler answered within "
                               f"{CONNECT_TIMEOUT_S:g} s ({type(exc).__name__}: {exc}); give an "
                               "address such as tcp://host:8786, or leave --scheduler out for a "
                               "local cluster") from None
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(cluster), cluster


def run_ensemble(scene_path, runs: int, seed: "int | None" = None,
                 scheduler: "str | None" = None, output=None, workers: "int | None" = None,
                 overrides=(), solver: "str | None" = None, threads: int = 1,
                 checkpoint_s: "float | None" = DEFAULT_CHECKPOINT_S,
                 average_from: "float | None" = None, progress: bool = True,
                 log=print, force: bool = False) -> dict:
    """Run ``runs`` realisations of the scene on Dask and aggregate them (module docstring).

    Returns the aggregate (also written to ``OUT/ensemble.json``) with "members" (finished
    runs), "failed" ([{"index", "seed", "error"}]) and the pooled statistics
    (:func:`aggregate`). Errors in the arguments or the scene are raised (IbframeError) before
    any run starts or its folder is made, and so is a scene predicted unstable
    (:meth:`ibframe.model.Model.refusal`, as ``ibframe run`` refuses it) unless ``force``: the
    first run still to do is built here to check (:func:`_refusal`). Its placement stands for
    the others'; the push of the walls at t = 0 depends on where each run's cells start, and a
    run that differs there stops at its first guard with that warning as the hint."""
    from .scene import load_scene
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise IbframeError(f"--runs {runs!r}: must be a whole number >= 1")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise IbframeError(f"--seed {seed!r}: must be a whole number >= 0")
    if workers is not None and (not isinstance(workers, int) or workers < 1):
        raise IbframeError(f"--workers {workers!r}: must be a whole number >= 1")
    if checkpoint_s is not None and not (checkpoint_s > 0 and math.isfinite(checkpoint_s)):
        raise IbframeError(f"--checkpoint-every {checkpoint_s!r}: must be > 0 s")
    base = load_scene(scene_path, overrides=list(overrides), solver=solver)
    pk = base.packing
    if runs > 1 and (pk is None or (pk.hematocrit == 0 and pk.platelets == 0)):
        raise SceneError(f"{scene_path}: the scene has no [packing] table, so its runs would "
                         "not differ (an ensemble's runs differ in their random placements)")
    if base.checkpoint.wall_interval is not None:
        checkpoint_s = None                   # the scene's own schedule
    if average_from is not None and not 0 <= average_from < base.time.duration:
        raise IbframeError(f"--average-from {average_from!r} s: must be >= 0 and before the "
                           f"end of the run ({base.time.duration:.6g} s)")
    s0 = base.seed if seed is None else seed
    # absolute paths: the workers of a remote scheduler do not share this process's folder
    out = Path(output if output is not None else Path("results") / f"{base.name}_ensemble")
    out = out.resolve()
    scene_arg = str(scene_path)
    scene_path = Path(scene_path).resolve()
    plan = []
    for i in range(runs):
        ov = member_overrides(overrides, s0 + i, threads, checkpoint_s)
        load_scene(scene_path, overrides=ov, solver=solver)     # refuse a bad run before work
        plan.append((i, s0 + i, ov, out / f"run_{i:03d}"))
    from .scene import steps_of
    n_each = steps_of(base)[0]
    members, failed = {}, []
    todo = []
    for i, s, ov, d in plan:
        m = finished(d, s, base.time.duration)
        if m is not None:
            members[i] = m
        else:
            todo.append((i, s, ov, d))
    if todo and not force:
        i, s, ov, d = todo[0]
        log(f"ibframe: checking run {i} (seed {s}) against the scene's stability limits")
        refusal = _refusal(scene_path, ov, solver, scene_arg)
        if refusal is not None:
            raise SceneError(f"run {i} (seed {s}): {refusal}")
    out.mkdir(parents=True, exist_ok=True)
    if members:
        log(f"ibframe: {len(members)} of {runs} runs already finished in {out} (read back)")
    if todo:
        n_workers = workers or max(1, _cores() // max(1, threads))
        client, cluster = _client(scheduler, min(n_workers, len(todo)))
        where = scheduler or f"a local cluster of {min(n_workers, len(todo))} worker processes"
        log(f"ibframe: {len(todo)} runs of {base.name} on {where}, writing to {out}")
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_each * runs, unit="step", desc=f"{base.name} x{runs}",
                       dynamic_ncols=True, mininterval=0.5)
        # SIGTERM (a batch system's stop; background jobs also ignore Ctrl-C's SIGINT) ends
        # the ensemble as Ctrl-C does: runs keep their checkpoints, the same command resumes
        import signal
        import threading
        old_term = None
        if threading.current_thread() is threading.main_thread():
            def _term(signum, frame):
                raise KeyboardInterrupt
            old_term = signal.signal(signal.SIGTERM, _term)
        futures = {client.submit(run_member, str(scene_path), ov, str(d), i, solver,
                                 key=f"{base.name}-run{i:03d}-seed{s}", pure=False): (i, s, d)
                   for i, s, ov, d in todo}
        try:
            pending = dict(futures)
            while pending:
                time.sleep(0.5)
                for f in [f for f in pending if f.done()]:
                    i, s, d = pending.pop(f)
                    try:
                        members[i] = f.result()
                        log(f"ibframe: run {i} (seed {s}) finished: t = {members[i]['t']:.6g} s "
                            f"in {members[i]['wall_seconds']:.1f} s wall")
                    except Exception as exc:        # the run's own error, reported, not fatal
                        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                        failed.append({"index": i, "seed": s, "error":
                                       f"{type(exc).__name__}: {msg}"})
                        log(f"ibframe: run {i} (seed {s}) failed: {type(exc).__name__}: {msg}")
                if bar is not None:
                    now = sum(n_each if i in members else _progress_of(d)
                              for i, s, ov, d in plan)
                    bar.update(now - bar.n)
        except KeyboardInterrupt:
            raise EnsembleInterrupted(f"interrupted: {len(members)} of {runs} runs finished; the others "
                               f"keep their checkpoints in {out}/run_*; rerun the same command to "
                               "resume them") from None
        finally:
            if old_term is not None:
                signal.signal(signal.SIGTERM, old_term)
            if bar is not None:
                bar.close()
            client.close()
            if cluster is not None:
                cluster.close()
    result = aggregate([members[i] for i in sorted(members)], base, average_from)
    result.update(scene=str(scene_path), runs=runs, first_seed=s0,
                  failed=sorted(failed, key=lambda x: x["index"]),
                  finished=len(members), output=str(out))
    write_aggregate(result, out)
    return result


def _refusal(scene_path, overrides, solver, scene_arg) -> "str | None":
    """:meth:`ibframe.model.Model.refusal` of one run's scene, built here (its packing made once
    more; one thread, which no limit depends on, and numba's thread count put back after), or
    None where it is not predicted unstable, or where it cannot be built: then that run fails
    on its worker with its own error and the others go on, as any failed run."""
    import warnings

    import numba

    from .scene import load_scene
    from .simulation import build
    threads = numba.get_num_threads()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # as run_member ignores them: a guard's
            scene = load_scene(scene_path, overrides=[*overrides, "machine.threads=1"],
                               solver=solver)    # error carries the first as its hint
            return build(scene).model.refusal(scene_arg)
    except IbframeError:
        return None
    finally:
        numba.set_num_threads(threads)


def _cores() -> int:
    from .threads import cores
    return cores()


def aggregate(members: list, scene, average_from: "float | None" = None, bins: int = 25,
              n_boot: int = 2000, seed: int = 0, t_end: "float | None" = None) -> dict:
    """Pool finished runs (``members``: run_member's dicts) over the averaging window [t_from,
    t_end] (t_end default the scene's duration; t_from = ``average_from``, default t_end / 2).

    Returns {"members": [{..., "platelets", "cfl_membrane_um" [bottom, top], "cfl_centres_um"
    [bottom, top], "excess_ratio"}], "window_s" [t_from, t_end], "platelets_pooled", "frames_used",
    "excess" (near_wall_excess of all platelets pooled: each platelet of each run one unit), and
    "cfl_membrane_um" / "cfl_centres_um" / "wall_shear_rate_1_s" ({"mean", "sem", "values"}
    over runs and both walls; "cfl_membrane_start_um" / "cfl_centres_start_um" the same for
    the first frame, the layer the placement began with; "excess_null" (:func:`ibframe.blood.
    excess_null` for as many platelets: the excess of a uniform spread), "excess_start" (the
    pooled excess of the first frames), "enrichment" / "enrichment_start"
    (:func:`ibframe.blood.near_wall_enrichment` within :data:`ENRICHMENT_WITHIN` of a wall,
    over the window and in the first frames); the wall shear rate as the seed measures it, the time average of
    the velocity gradient at the wall, :func:`ibframe.blood.wall_shear_rates`), "series" (one
    dict per run: "index", "seed", and every frame's "t" [s], "cfl_membrane_bottom/top",
    "cfl_centres_bottom/top" [m], "platelet_y" (frames, platelets) [m], "wall_shear_rate_bottom/
    top" [1/s], "mean_velocity" [m/s]; arrays, kept out of the JSON by :func:`write_aggregate`),
    "wall_gap_min_um" (per run [bottom, top] and over all: the closest approach of a membrane
    to a wall in the window, :func:`ibframe.blood.blood_series`; "h_m" the grid spacing),
    "mean_velocity_m_s" / "mean_velocity_start_m_s" ({"mean", "sem", "values"} over runs: the
    channel-averaged x-velocity over the window and in the first frame; a suspension that jams
    shows here) and "width_m"} or, with no finished run, the same keys
    empty."""
    from .blood import blood_series, excess_null, near_wall_enrichment, near_wall_excess
    from .scene import scene_to_json
    t_end = scene.time.duration if t_end is None else float(t_end)
    r_p = _platelet_radius(scene)
    starts = []
    t_from = t_end / 2 if average_from is None else float(average_from)
    units, rows, frames_used, series = [], [], 0, []
    W = None
    for m in members:
        s = m["series"] if "series" in m else blood_series(m["h5"])
        series.append({"index": m["index"], "seed": m["seed"],
                       **{k: s[k] for k in SERIES_KEYS + SERIES_LATER}})
        W = s["width_m"]
        use = (s["t"] >= t_from - 1e-12) & (s["t"] <= t_end * (1 + 1e-9) + 1e-15)
        frames_used += int(use.sum())
        row = {k: v for k, v in m.items() if k != "series"}
        py = s["platelet_y"][use]
        row["platelets"] = int(py.shape[1])
        mine = [py[:, k] for k in range(py.shape[1]) if np.isfinite(py[:, k]).all() and len(py)]
        units += mine
        p0 = s["platelet_y"][:1]
        starts += [p0[:, k] for k in range(p0.shape[1]) if np.isfinite(p0[:, k]).all()]
        for d in ("membrane", "centres"):
            row[f"cfl_{d}_um"] = [float(np.nanmean(s[f"cfl_{d}_{w}"][use]) * 1e6)
                                  if use.any() else None for w in ("bottom", "top")]
            # the layer of the first frame: what the placement started with
            row[f"cfl_{d}_start_um"] = [float(s[f"cfl_{d}_{w}"][0] * 1e6)
                                        if len(s["t"]) and np.isfinite(s[f"cfl_{d}_{w}"][0])
                                        else None for w in ("bottom", "top")]
        row["wall_shear_rate_1_s"] = [float(np.nanmean(s[f"wall_shear_rate_{w}"][use]))
                                      if use.any() and np.isfinite(
                                          s[f"wall_shear_rate_{w}"][use]).any() else None
                                      for w in ("bottom", "top")]
        row["wall_gap_min_um"] = [float(np.nanmin(s[f"wall_gap_{w}"][use]) * 1e6)
                                  if use.any() and np.isfinite(s[f"wall_gap_{w}"][use]).any()
                                  else None for w in ("bottom", "top")]
        v = s["mean_velocity"]
        row["mean_velocity_m_s"] = [float(np.nanmean(v[use])) if use.any() and
                                    np.isfinite(v[use]).any() else None]
        row["mean_velocity_start_m_s"] = [float(v[0]) if len(v) and np.isfinite(v[0]) else None]
        row["excess_ratio"] = (near_wall_excess(mine, 0.0, W, bins, n_boot=200, seed=seed)
                               ["excess_ratio"] if mine else None)
        row["enrichment_ratio"] = (near_wall_enrichment(mine, 0.0, W, ENRICHMENT_WITHIN, r_p,
                                                        n_boot=10, seed=seed)["ratio"]
                                   if mine else None)
        rows.append(row)
    out = {"members": rows, "window_s": [t_from, t_end],
           "platelets_pooled": len(units), "frames_used": frames_used, "excess": None,
           "series": series, "width_m": W}
    out.update(excess_start=None, excess_null=None, enrichment=None, enrichment_start=None)
    if units:
        ex = near_wall_excess(units, 0.0, W, bins, n_boot=n_boot, seed=seed)
        out["excess"] = {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                         for k, v in ex.items()}
        # what the statistic gives with no excess, and what the runs started with
        out["excess_null"] = excess_null(len(units), W / 2, bins, r_p, seed=seed)
        out["excess_start"] = near_wall_excess(starts, 0.0, W, bins, n_boot=n_boot,
                                               seed=seed)["excess_ratio"]
        out["enrichment"] = near_wall_enrichment(units, 0.0, W, ENRICHMENT_WITHIN, r_p,
                                                 n_boot=n_boot, seed=seed)
        out["enrichment_start"] = near_wall_enrichment(starts, 0.0, W, ENRICHMENT_WITHIN,
                                                       r_p, n_boot=n_boot, seed=seed)
    gaps = [v for r in rows for v in r["wall_gap_min_um"] if v is not None]
    out["wall_gap_min_um"] = min(gaps) if gaps else None
    out["h_m"] = float(scene.domain.h)
    out["scene_json"] = scene_to_json(scene)
    for key in ("cfl_membrane_um", "cfl_centres_um", "cfl_membrane_start_um",
                "cfl_centres_start_um", "wall_shear_rate_1_s", "mean_velocity_m_s",
                "mean_velocity_start_m_s"):
        vals = [v for r in rows for v in r[key] if v is not None and math.isfinite(v)]
        out[key] = ({"mean": float(np.mean(vals)),
                               "sem": float(np.std(vals, ddof=1) / math.sqrt(len(vals)))
                               if len(vals) > 1 else None, "values": len(vals)}
                              if vals else None)
    return out


def _platelet_radius(scene) -> float:
    """The platelets' radius [m]: of the first listed platelet, else the packing's."""
    for c in scene.cells:
        if c.kind == "platelet" and c.diameter is not None:
            return 0.5 * float(c.diameter)
    return 0.5 * float(scene.packing.platelet_diameter)


SERIES_KEYS = ("t", "cfl_membrane_bottom", "cfl_membrane_top", "cfl_centres_bottom",
               "cfl_centres_top", "platelet_y")
"""The per-frame series of one run that every aggregate (``ensemble.h5`` / ``blood.h5``) keeps."""
SERIES_LATER = ("wall_shear_rate_bottom", "wall_shear_rate_top", "mean_velocity",
                "wall_gap_bottom", "wall_gap_top")
"""Series that aggregates keep since they were added (2026-12-18 to 12-24): NaN when absent."""


def _aggregate_members(p: Path, f) -> tuple:
    """The runs kept in an aggregate file's /series (``ensemble.h5`` or ``blood.h5``), each a
    member carrying its series, its channel width [m] and grid spacing [m] (None where the
    summary lacks it), and the scene stored with them (None for files written before the scene
    was stored there). Raises IbframeError naming the file for an aggregate it cannot read."""
    from .scene import load_scene
    where = f"{str(p)!r}: an aggregate (ensemble.h5 / blood.h5)"
    try:
        summary = json.loads(f.attrs.get("summary", "{}"))
        width, h = summary.get("width_m"), summary.get("h_m")
        if width is None:
            raise IbframeError(f"{where} whose summary attribute lacks width_m")
        out = []
        for name in sorted(f["series"]):
            g = f["series"][name]
            missing = [k for k in SERIES_KEYS if k not in g]
            missing += [] if "seed" in g.attrs else ["its seed"]
            if missing:
                raise IbframeError(f"{where} whose /series/{name} lacks {', '.join(missing)}")
            series = {k: g[k][...] for k in SERIES_KEYS}
            t = series["t"]
            for k in SERIES_LATER:          # written by an older ibframe: not measured then
                series[k] = g[k][...] if k in g else np.full(len(t), np.nan)
            series.update(width_m=float(width))
            out.append({"seed": int(g.attrs["seed"]), "h5": f"{p.resolve()}#/series/{name}",
                        "t": float(t[-1]) if len(t) else 0.0, "series": series,
                        "width": float(width), "h": None if h is None else float(h)})
        if not out:
            raise IbframeError(f"{where} that holds no run's series")
        scene = load_scene(json.loads(f.attrs["scene"])) if "scene" in f.attrs else None
    except IbframeError:
        raise
    except Exception as exc:        # a damaged or hand-edited aggregate: say which and why
        raise IbframeError(f"{where} that cannot be read ({type(exc).__name__}: "
                           f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    return out, scene


def pool_runs(paths: list, average_from: "float | None" = None, output=None,
              average_to: "float | None" = None) -> dict:
    """The statistics of :func:`aggregate` for runs written by ``ibframe run`` (or any
    ``NAME.h5`` with cells and walls): each file one member, pooled over [t_from, t_end], t_end
    ``average_to`` (default the earliest last frame among the files: a window that ends earlier
    compares runs of different lengths over one span) and t_from ``average_from`` (default
    t_end / 2).

    A file may also be an earlier aggregate (``ensemble.h5`` or ``blood.h5``): each run in its
    /series joins as a member, with the series it kept (so an ensemble staged over sessions can
    be pooled with runs added later after the big run files are gone). The pool's scene (its
    duration, grid and platelets) is the first run file's, else the first aggregate's stored
    one; an aggregate written before it stored its scene needs one run's own file beside it.
    Every member must share the first one's channel width and grid spacing (an older aggregate
    tells its grid spacing only when its summary has ``h_m``; what else differs between scenes,
    e.g. the hematocrit, is not checked), and two members with the same seed are refused (a
    run pooled twice, e.g. an ensemble beside its own run files).
    Written as ``blood.json``, ``blood.h5``, ``blood.png``, ``blood_series.png`` in ``output``
    (default: the first file's folder). Raises IbframeError, naming the file, for a file that is
    missing, not a run's output, or without red cells and walls."""
    from .io import open_for_reading
    from .scene import load_scene
    if not paths:
        raise IbframeError("ibframe blood: give at least one run's HDF5 file")
    members, scene, agg_scene, seen = [], None, None, {}
    for p in paths:
        p = Path(p)
        if not p.is_file():
            raise IbframeError(f"{str(p)!r}: no such file")
        found = None
        try:
            with open_for_reading(p) as f:          # a run still being written too
                if "series" in f and "frames" not in f:
                    found, sc_agg = _aggregate_members(p, f)
                    agg_scene = agg_scene or sc_agg
                else:
                    raw = json.loads(f.attrs["scene"])
                    t = f["frames/time"][...]
                    has_cells = "markers" in f
        except (OSError, KeyError, ValueError) as exc:
            why = str(exc).split("(")[0].strip() or type(exc).__name__
            raise IbframeError(f"{str(p)!r}: not a run's output file ({why})") from None
        if found is None:
            sc = load_scene(raw)
            if not has_cells or sc.domain.y_boundary != "walls":
                raise IbframeError(f"{str(p)!r}: a run without cells or without walls has no "
                                   "cell-free layer or platelet profile")
            found = [{"seed": int(sc.seed), "h5": str(p.resolve()),
                      "t": float(t[-1]) if len(t) else 0.0, "width": float(sc.domain.width),
                      "h": float(sc.domain.h), "run_file": True}]
            scene = scene or sc
        for m in found:
            for key, what in (("width", "its channel is {:.4g} um wide"),
                              ("h", "its grid spacing is {:.4g} um")):
                ref = next((r for r in members if r[key] is not None), None)
                if m[key] is not None and ref is not None and \
                        abs(m[key] - ref[key]) > 1e-9 * ref[key]:
                    raise IbframeError(f"{m['h5']!r}: " + what.format(m[key] * 1e6) +
                                       f", that of {ref['h5']!r} {ref[key] * 1e6:.4g} um: "
                                       "pool runs of one channel and one grid")
            if m["seed"] in seen:
                both_files = m.get("run_file") and seen[m["seed"]][1]
                raise IbframeError(f"{m['h5']!r}: seed {m['seed']} is already pooled from "
                                   f"{seen[m['seed']][0]!r}: each realisation once" +
                                   ("" if both_files else
                                    " (an aggregate already holds its runs' series)"))
            seen[m["seed"]] = (m["h5"], bool(m.get("run_file")))
            members.append(m)
    scene = scene or agg_scene
    if scene is None:
        raise IbframeError(f"{str(paths[0])!r}: this aggregate does not store its scene (written "
                           "before 2026-12-25): give one run's own HDF5 file beside it")
    for i, m in enumerate(members):
        m["index"] = i
        for k in ("width", "h", "run_file"):
            m.pop(k, None)
    ends = [m["t"] for m in members]
    t_end = min(ends)
    if average_to is not None:
        if not 0 < average_to <= t_end * (1 + 1e-9):
            raise IbframeError(f"--average-to {average_to!r} s: must be > 0 and no later than "
                               f"the earliest end of the runs ({t_end:.6g} s)")
        t_end = min(float(average_to), t_end)
    if average_from is not None and not 0 <= average_from < t_end:
        raise IbframeError(f"--average-from {average_from!r} s: must be >= 0 and before the "
                           f"end of the window ({t_end:.6g} s)")
    result = aggregate(members, scene, average_from, t_end=t_end)
    out = Path(output) if output is not None else Path(paths[0]).resolve().parent
    out.mkdir(parents=True, exist_ok=True)
    result.update(runs=len(members), finished=len(members), failed=[], output=str(out.resolve()))
    write_aggregate(result, out, prefix="blood")
    return result


def write_aggregate(result: dict, out: Path, prefix: str = "ensemble") -> dict:
    """``ensemble.json`` (everything), ``ensemble.h5`` (the pooled histogram: /histogram
    bin_centres_m, concentration, concentration_ci; attrs: excess_ratio, its interval, the peak
    distance [m], platelets pooled, runs; /series/run_<i>: each run's time series) and
    ``ensemble.png``, ``ensemble_series.png`` in ``out`` (``prefix`` instead of "ensemble"
    where given). Returns the paths."""
    import h5py
    out = Path(out)
    paths = {"json": out / f"{prefix}.json"}
    series = result.get("series") or []
    plain = {k: v for k, v in result.items() if k not in ("series", "scene_json")}
    _write_json(paths["json"], plain)
    ex = result.get("excess")
    if ex is None and not series:
        return paths
    paths["h5"] = out / f"{prefix}.h5"
    tmp = paths["h5"].with_name(f"{prefix}.h5.tmp")
    with h5py.File(tmp, "w") as f:
        if ex is not None:
            g = f.create_group("histogram")
            g.create_dataset("bin_centres_m", data=np.asarray(ex["bin_centres_m"]))
            g.create_dataset("concentration", data=np.asarray(ex["concentration"]))
            g.create_dataset("concentration_ci", data=np.asarray(ex["concentration_ci"],
                                                                 dtype=float))
            for k in ("excess_ratio", "peak_distance_m", "units", "samples", "confidence"):
                g.attrs[k] = ex[k]
            g.attrs["excess_ratio_ci"] = np.asarray(ex["excess_ratio_ci"], dtype=float)
            g.attrs["peak_distance_ci_m"] = np.asarray(ex["peak_distance_ci_m"], dtype=float)
        f.attrs["runs_finished"] = result.get("finished", len(result["members"]))
        f.attrs["window_s"] = np.asarray(result["window_s"])
        f.attrs["summary"] = json.dumps(plain, default=float)
        if result.get("scene_json"):
            f.attrs["scene"] = result["scene_json"]     # so that this file can be pooled again
        for r in series:
            g = f.create_group(f"series/run_{r['index']:03d}")
            g.attrs["seed"] = r["seed"]
            for k, v in r.items():
                if k not in ("index", "seed"):
                    g.create_dataset(k, data=np.asarray(v, dtype=float))
    os.replace(tmp, paths["h5"])
    from .plots import plot_ensemble, plot_ensemble_series
    if ex is not None:
        paths["png"] = plot_ensemble(result, out / f"{prefix}.png")
    if series:
        paths["series_png"] = plot_ensemble_series(result, out / f"{prefix}_series.png")
    return paths


def summary_lines(result: dict) -> list:
    """The aggregate in a few lines for the terminal."""
    lines = [f"ibframe: {result['finished']} of {result['runs']} runs finished "
             f"({len(result['failed'])} failed); window {result['window_s'][0] * 1e3:.4g}-"
             f"{result['window_s'][1] * 1e3:.4g} ms, {result['platelets_pooled']} platelets "
             "pooled"]
    ex = result.get("excess")
    if ex is not None:
        lo, hi = ex["excess_ratio_ci"]
        plo, phi = ex["peak_distance_ci_m"]
        fmt = (lambda v: f"{v:.3g}" if v is not None else "-")
        lines.append(f"ibframe: near-wall excess {ex['excess_ratio']:.3g} x the centre "
                     f"(95 % CI {fmt(lo)}-{fmt(hi)}), peak {ex['peak_distance_m'] * 1e6:.3g} um "
                     f"from the wall (CI {fmt(plo and plo * 1e6)}-{fmt(phi and phi * 1e6)} um)")
    nu = result.get("excess_null")
    if ex is not None and nu is not None:
        lines.append(f"ibframe: against: {nu['median']:.3g} (median; {100 * nu['confidence']:.0f} "
                     f"% below {nu['upper']:.3g}) for {nu['n_units']} platelets spread uniformly, "
                     f"{result['excess_start']:.3g} in the first frames")
    en = result.get("enrichment")
    if en is not None:
        lo, hi = en["ratio_ci"]
        e0 = result.get("enrichment_start")
        start = f"; {e0['ratio']:.3g} in the first frames" if e0 is not None else ""
        lines.append(f"ibframe: near-wall enrichment (within {en['within_m'] * 1e6:.3g} um of a "
                     f"wall, over uniform): {en['ratio']:.3g} (95 % CI {lo:.3g}-{hi:.3g}){start}")
    for d, by in (("membrane", "outermost membranes"), ("centres", "cell centres")):
        c = result.get(f"cfl_{d}_um")
        if c is not None:
            sem = f" +- {c['sem']:.2g}" if c["sem"] is not None else ""
            c0 = result.get(f"cfl_{d}_start_um")
            start = f"; {c0['mean']:.3g} um in the first frame" if c0 is not None else ""
            lines.append(f"ibframe: cell-free layer (by {by}): {c['mean']:.3g}{sem} um "
                         f"(mean over {c['values']} run-walls{start})")
    c = result.get("wall_shear_rate_1_s")
    if c is not None:
        sem = f" +- {c['sem']:.2g}" if c["sem"] is not None else ""
        lines.append(f"ibframe: wall shear rate reached: {c['mean']:.4g}{sem} 1/s (time average "
                     "of the velocity gradient at the walls)")
    c, c0 = result.get("mean_velocity_m_s"), result.get("mean_velocity_start_m_s")
    if c is not None:
        sem = f" +- {c['sem'] * 1e3:.2g}" if c["sem"] is not None else ""
        start = f"; {c0['mean'] * 1e3:.3g} mm/s in the first frame" if c0 is not None else ""
        lines.append(f"ibframe: mean velocity (the flow rate per width): {c['mean'] * 1e3:.3g}"
                     f"{sem} mm/s{start}")
    g = result.get("wall_gap_min_um")
    if g is not None:
        h = result.get("h_m")
        of_h = f" = {g * 1e-6 / h:.2g} h" if h else ""
        lines.append(f"ibframe: closest approach of a membrane to a wall: {g:.3g} um{of_h} "
                     "(over the window and the runs)")
    for f in result["failed"]:
        lines.append(f"ibframe: run {f['index']} (seed {f['seed']}) failed: {f['error']}")
    return lines
