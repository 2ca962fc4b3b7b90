"""Command line: ``ibframe run | plot | validate | bench | list``.

Errors the framework raises on purpose (bad scene values, bad options, unstable runs, files that
cannot be read or written) are printed as one line ``error: ...`` with exit code 2, without a
traceback. Output piped into a command that stops reading (``| head``) ends quietly: the rest of
the output is dropped and the work itself (a run and its files) goes on to its end.
"""
from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path

from .errors import IbframeError, SceneError


#: an output estimate above this many bytes is warned about before a run
LARGE_OUTPUT_BYTES = 2 * 1024 ** 3


def _size(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000


def _header(sim, scene, args) -> None:
    """The lines printed before a run: solver numbers, threads, steps and end time, output."""
    import shutil

    from .scene import steps_of
    head = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in sim.solver.headline().items() if v is not None)
    how = ("automatic: the cores other processes leave free, rechecked every second"
           if scene.machine.threads == 0 else "machine.threads")
    print(f"ibframe: scene '{scene.name}' ({head}); {sim.threads} thread(s) ({how})")
    n, end, whole = steps_of(scene)
    d, dt = scene.time.duration, scene.time.dt
    line = f"ibframe: {n} steps of {dt:.4g} s to t = {end:.6g} s"
    if args.restart:
        ck = sim.check_checkpoint(args.restart)    # a one-line error before any work
        line += f", continuing from step {ck['step']} (t = {ck['t']:.6g} s)"
    if not whole:
        line += (f" (time.duration = {d:.6g} s is {d / dt:.10g} steps: the run ends at the next "
                 "whole step)")
    print(line)
    if not args.restart:
        frames, size = sim.output_estimate()
        out = sim._output_paths(args.output)[0]
        print(f"ibframe: output: {frames} frames, about {_size(size)}, in {out.parent}")
        interval = scene.output.interval
        if interval is not None and interval < dt:
            print(f"warning: output.interval = {interval:.4g} s is shorter than time.dt = "
                  f"{dt:.4g} s: a frame is written every step", file=sys.stderr)
        free = None
        try:
            probe = out.parent if out.parent.exists() else Path(".")
            free = shutil.disk_usage(probe).free
        except OSError:
            pass
        if size > LARGE_OUTPUT_BYTES or (free is not None and size > 0.5 * free):
            what = (f"more than {_size(LARGE_OUTPUT_BYTES)}" if size > LARGE_OUTPUT_BYTES
                    else f"more than half the {_size(free)} free there")
            print(f"warning: the output will be about {_size(size)} ({frames} frames), {what}; "
                  "raise output.interval or drop fields (output.fields) to write less",
                  file=sys.stderr)
        from .io import being_written
        old = sim.previous_outputs(args.output)
        if old and being_written(out) is None:      # else run() refuses, replacing nothing
            print(f"ibframe: replacing the {len(old)} file(s) an earlier run of "
                  f"'{sim._stem()}' left in {out.parent}", file=sys.stderr)


def _cmd_run(args) -> int:
    from .scene import load_scene
    from .simulation import build

    import warnings

    if args.output is not None and not args.output.strip():
        raise IbframeError("--output '': give a folder (e.g. --output results)")
    if args.restart and args.output is None:
        # a checkpoint lies beside its run's output: continue there
        args.output = str(Path(args.restart).parent)
    overrides = list(args.set or [])
    if args.threads is not None:
        overrides.append(f"machine.threads={args.threads}")
    scene = load_scene(args.scene, overrides=overrides, solver=args.solver)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # printed below, once, as one line each
        sim = build(scene)
    refusal = sim.model.refusal(args.scene)
    if refusal is not None and not args.force:
        raise SceneError(refusal)
    for w in sim.warnings:
        print(f"warning: {w}", file=sys.stderr)
    _header(sim, scene, args)
    from .simulation import Interrupted
    try:
        res = sim.run(progress=not args.no_progress, directory=args.output, restart=args.restart)
    except Interrupted as exc:
        extra = "".join(f" --set {shlex.quote(s)}" for s in (args.set or []))
        extra += f" --threads {args.threads}" if args.threads is not None else ""
        extra += f" --solver {args.solver}" if args.solver else ""
        extra += f" --output {args.output}" if args.output else ""
        print(f"ibframe: {str(exc).split('; resume with')[0]}; resume with: ibframe run "
              f"{args.scene}{extra} --restart {exc.checkpoint}", file=sys.stderr)
        return 130
    legs = (f"; {res.wall_seconds_total:.2f} s with the earlier legs"
            if res.wall_seconds_total > res.wall_seconds * (1 + 1e-6) + 1e-3 else "")
    print(f"ibframe: {res.steps} steps to t = {res.t:.6g} s in {res.wall_seconds:.2f} s "
          f"({res.mlups:.1f} MLUPS{legs})")
    for step, n, other in res.thread_changes:
        print(f"ibframe: threads -> {n} at step {step} (other processes kept {other:.2g} "
              "core(s) busy)")
    for what, value in sim.solver.diagnostics().items():
        print(f"ibframe: {what} = {value:.3g}")
    if res.profile_error is not None:
        if sim.scene.cells:   # cells (packed too) change the flow: the profile is a reference
            print("ibframe: relative L2 difference of the velocity profile from the cell-free "
                  f"analytic one (not an error: the cells change the flow): "
                  f"{res.profile_error:.3g}")
        else:
            print("ibframe: relative L2 error of the velocity profile against the analytic "
                  f"one: {res.profile_error:.3g}")
    for name, rep in (res.structures or {}).items():
        items = ", ".join(f"{k} = {v:.3g}" if isinstance(v, float) else f"{k} = {v}"
                          for k, v in rep.items())
        print(f"ibframe: {name}: {items}")
    print(f"ibframe: wrote {res.h5_path}")
    if res.profile_png is not None:
        print(f"ibframe: wrote {res.profile_png}")
    if res.checkpoint is not None:
        print(f"ibframe: end state in {res.checkpoint} (to extend the run: ibframe run "
              f"{args.scene} --restart {res.checkpoint} --set time.duration='...'; its output "
              "folder is the checkpoint's)")
    return 0


class BareFlag(str):
    """The value of a flag written without one (``--quick``): a switch reads it as true, any
    other option answers '--name needs a value' (``validation.base.parse_options``)."""


BARE_FLAG = BareFlag("true")


def _flag_values(tokens, where: str) -> dict:
    """``--name value`` / ``--name=value`` pairs -> {name: value}, '-' in a name read as '_';
    ``-h`` / ``--help`` -> {'help': True}, ``--list`` -> {'list': True}. Errors are one line starting with ``where``."""
    out = {}
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("-h", "--help", "--list", "--no-progress"):
            out[{"--list": "list", "--no-progress": "no_progress"}.get(tok, "help")] = True
            i += 1
            continue
        if not tok.startswith("--") or len(tok) == 2:
            raise IbframeError(f"{where}: unexpected argument {tok!r} (options are written "
                               f"--name value)")
        name, eq, value = tok[2:].partition("=")
        i += 1
        if not eq:
            if i >= len(tokens) or tokens[i].startswith("--"):
                value = BARE_FLAG      # a switch written alone; any other option refuses it
            else:
                value = tokens[i]
                i += 1
        key = name.replace("-", "_")
        if key == "set":                     # repeatable: scene overrides (scene_overrides)
            if value is BARE_FLAG:
                raise IbframeError(f"{where}: --set needs SECTION.KEY=VALUE")
            out.setdefault("set", []).append(value)
            continue
        if key in out:
            raise IbframeError(f"{where}: --{name} is given twice")
        out[key] = value
    return out


def _lookup_app(group: str, name, command: str, what: str):
    """The case / benchmark ``name`` of registry group ``group``, or a one-line error."""
    from .registry import available, lookup

    names = available(group)
    if name is None:
        raise IbframeError(f"{command}: name a {what} (available: {', '.join(names)}; "
                           f"ibframe {command} --list describes them)")
    if name not in names:
        raise IbframeError(f"{command}: unknown {what} {name!r} (available: {', '.join(names)})")
    return lookup(group, name)


def _print_list(group: str) -> int:
    from .registry import available, lookup

    for name in available(group):
        print(f"  {name:20s} {lookup(group, name).description}")
    return 0


def _app_options(app, values: dict, where: str):
    try:
        return app.parse(values)
    except IbframeError as exc:
        raise IbframeError(f"{where}: {exc}") from None


def _plain(obj):
    """A JSON-ready copy of ``obj``: numpy scalars and arrays as numbers and lists, tuples as
    lists, paths as text, and NaN and infinities as null (standard JSON has no NaN)."""
    import math

    import numpy as np
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    if obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, Path):
        return str(obj)
    return str(obj)


def json_text(result) -> str:
    """``result`` as standard JSON text (no NaN: see :func:`_plain`)."""
    return json.dumps(_plain(result), indent=1, allow_nan=False)


def _check_writable(path: Path, flag: str) -> None:
    """One-line error before any work when ``path`` (a file to write) cannot be written."""
    d = path.parent
    probe = d
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise IbframeError(f"{flag} {str(path)!r}: {str(probe)!r} is a file, not a folder")
    if not os.access(probe, os.W_OK):
        raise IbframeError(f"{flag} {str(path)!r}: the folder {str(probe)!r} cannot be written")
    if path.is_dir():
        raise IbframeError(f"{flag} {str(path)!r}: is a folder; give a file name")


def _write_json(result: dict, path: Path) -> str:
    """Write ``result`` as standard JSON to ``path`` atomically (a temporary file renamed)."""
    text = json_text(result)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as exc:
        raise IbframeError(f"--json {str(path)!r}: cannot be written ({exc.strerror})") from None
    return text


def _app_and_options(group: str, args, name, command: str, what: str, usage: str,
                     where: "str | None" = None):
    """(the case / benchmark, its validated options, the --json and --png values), or None when
    only a list or help was asked for (printed here). ``where``: what errors name (default
    'COMMAND NAME')."""
    if args.list:
        if name is not None or args.options:
            extra = " ".join([name or ""] + list(args.options)).strip()
            raise IbframeError(f"{command} --list takes nothing else (got {extra!r})")
        _print_list(group)
        return None
    app = _lookup_app(group, name, command, what)
    where = where or f"{command} {name}"
    values = _flag_values(args.options, where)
    if values.pop("list", False):
        _print_list(group)
        return None
    args.no_progress = bool(values.pop("no_progress", False)) or getattr(args, "no_progress", False)
    if values.pop("help", False):
        print(f"usage: ibframe {command} {name} {usage}\n{app.description}\noptions of this "
              f"{what}:")
        print("\n".join(app.usage()))
        return None
    paths = values.pop("json", None), values.pop("png", None)
    sets = values.pop("set", [])
    for o in sets:
        if "=" not in o or "." not in o.partition("=")[0]:
            raise IbframeError(f"{where}: --set {o!r}: must be SECTION.KEY=VALUE (a scene "
                               "value every scene of the run gets, e.g. fftns.grid=mac)")
    args.scene_sets = sets
    from .scene import scene_overrides
    with scene_overrides(sets):          # the case's own checks build its scenes with them
        return app, _app_options(app, values, where), paths


def _rerun_validate(args) -> str:
    """The command line that reruns this validation."""
    return " ".join(["ibframe", "validate", args.case] + [shlex.quote(o) for o in args.options])


def _cmd_validate(args) -> int:
    """Run a registered validation case: its options from the remaining ``--name value``
    arguments, its summary printed, its JSON and figures written."""
    from .registry import CASES

    got = _app_and_options(CASES, args, args.case, "validate", "case",
                           "[--json PATH] [--png PATH] [--OPTION VALUE ...]",
                           where=getattr(args, "where", None))
    if got is None:
        return 0
    case, opts, (json_arg, png_arg) = got
    json_path = Path(json_arg) if json_arg else None
    if json_path is not None:
        _check_writable(json_path, "--json")
    if png_arg:
        _check_writable(Path(png_arg), "--png")
        if Path(png_arg).suffix.lower() != ".png":
            raise IbframeError(f"--png {png_arg!r}: must name a .png file")
        if json_path is not None and Path(png_arg).resolve() == json_path.resolve():
            raise IbframeError(f"--png {png_arg!r}: the same file as --json")
    rerun = _rerun_validate(args)
    from .scene import scene_overrides
    from .simulation import Interrupted
    try:
        with scene_overrides(args.scene_sets):
            res = case.execute(opts, progress=not args.no_progress)
        if args.scene_sets:
            res["scene_overrides"] = list(args.scene_sets)
    except (KeyboardInterrupt, Interrupted):
        print(f"error: validate {args.case}: interrupted (a validation keeps no partial "
              f"results or checkpoints); rerun it with: {rerun}", file=sys.stderr)
        return 130
    solver = res.get("solver")
    if json_path is None:
        json_path = Path(f"results/validate_{args.case}" + (f"_{solver}" if solver else "")
                         + ".json")
    _write_json(res, json_path)          # first: what the runs measured is kept whatever follows
    for line in case.summary(res):
        print(line)
    print(f"wrote {json_path}")
    for p in case.figure(res, Path(png_arg) if png_arg else json_path.with_suffix(".png")):
        print(f"wrote {p}")
    return 0


def _cmd_compare(args) -> int:
    """``ibframe compare SCENE ...``: the registered case 'compare' with ``--scene SCENE``."""
    args.case, args.list, args.where = "compare", False, "compare"
    args.options = ["--scene", args.scene] + list(args.options)
    return _cmd_validate(args)


def _cmd_bench(args) -> int:
    """Run a registered benchmark: its options from the remaining ``--name value`` arguments;
    the result printed as JSON (and written with ``--json PATH``)."""
    from .registry import BENCHMARKS

    got = _app_and_options(BENCHMARKS, args, args.name, "bench", "benchmark",
                           "[--json PATH] [--OPTION VALUE ...]")
    if got is None:
        return 0
    bench, opts, (json_arg, png_arg) = got
    if png_arg is not None:
        raise IbframeError(f"bench {args.name}: --png is not an option of a benchmark")
    if json_arg:
        _check_writable(Path(json_arg), "--json")
    from .scene import scene_overrides
    with scene_overrides(args.scene_sets):
        res = bench.run(opts)
    if args.scene_sets:
        res["scene_overrides"] = list(args.scene_sets)
    print(json_text(res))
    if res.get("warning"):
        print(f"warning: {res['warning']}", file=sys.stderr)
    if json_arg:
        p = Path(json_arg)
        _write_json(res, p)
        print(f"wrote {p}")
    return 0


def _cmd_plot(args) -> int:
    from .plots import cmd_plot
    return cmd_plot(args)


def _time_arg(flag: str, text: "str | None") -> "float | None":
    from .units import parse_quantity
    if text is None:
        return None
    try:
        return parse_quantity(text, "time")
    except (SceneError, ValueError) as exc:
        raise IbframeError(f"{flag} {text!r}: must be a time with its unit, e.g. '2 min' or "
                           f"'200 ms' ({exc})") from None


def _cmd_plan(args) -> int:
    from .planner import lines, plan

    def names(text, flag, known):
        if text is None:
            return None
        out = [t.strip() for t in text.split(",") if t.strip()]
        bad = [t for t in out if t not in known]
        if not out or bad:
            raise IbframeError(f"{flag} {text!r}: a comma-separated list of "
                               f"{', '.join(known)}")
        return out

    from .registry import available_solvers
    from .stepping import available_schemes
    solvers = names(args.solvers, "--solvers", available_solvers())
    schemes = names(args.schemes, "--schemes", available_schemes())
    if args.json:
        _check_writable(Path(args.json), "--json")
    overrides = list(args.set or [])
    if args.threads is not None:
        overrides.append(f"machine.threads={args.threads}")
    compared = None
    if (args.target is None) != (args.accuracy is None):
        raise IbframeError("--target and --accuracy go together: --target ERR --accuracy "
                           "COMPARE.json (the JSON of `ibframe compare SCENE --json ...`)")
    if args.accuracy is not None:
        try:
            compared = json.loads(Path(args.accuracy).read_text())
        except (OSError, ValueError) as exc:
            raise IbframeError(f"--accuracy {args.accuracy}: cannot read a JSON file ({exc})")
        if not isinstance(compared, dict) or compared.get("case") != "compare":
            raise IbframeError(f"--accuracy {args.accuracy}: not the JSON of `ibframe compare` "
                               "(no \"case\": \"compare\")")
    p = plan(args.scene, overrides, solvers, schemes, args.steps, args.target, compared)
    for line in lines(p):
        print(f"ibframe: {line}")
    if args.json:
        _write_json(p, Path(args.json))
        print(f"ibframe: wrote {args.json}")
    return 0


def _cmd_ensemble(args) -> int:
    from .ensemble import EnsembleInterrupted, run_ensemble, summary_lines
    checkpoint_s = _time_arg("--checkpoint-every", args.checkpoint_every)
    if checkpoint_s is not None and not checkpoint_s > 0:
        raise IbframeError(f"--checkpoint-every {args.checkpoint_every!r}: must be > 0 s")
    try:
        result = run_ensemble(args.scene, args.runs, seed=args.seed, scheduler=args.scheduler,
                              output=args.output, workers=args.workers,
                              overrides=args.set or [], solver=args.solver,
                              threads=args.threads, checkpoint_s=checkpoint_s,
                              average_from=_time_arg("--average-from", args.average_from),
                              progress=not args.no_progress, force=args.force)
    except EnsembleInterrupted as exc:
        print(f"ibframe: {exc}", file=sys.stderr)
        return 130
    for line in summary_lines(result):
        print(line)
    print(f"ibframe: wrote {result['output']}/ensemble.json")
    return 1 if result["failed"] else 0


def _cmd_blood(args) -> int:
    from .ensemble import pool_runs, summary_lines
    result = pool_runs(args.runs, _time_arg("--average-from", args.average_from), args.output,
                       average_to=_time_arg("--average-to", args.average_to))
    for line in summary_lines(result):
        print(line)
    print(f"ibframe: wrote {result['output']}/blood.json")
    return 0


def _first_line(obj) -> str:
    doc = (getattr(obj, "__doc__", None) or "").strip()
    return doc.splitlines()[0].rstrip(".") if doc else ""


def catalogue() -> dict:
    """What this installation offers, by kind: {kind: {name: one line}} (``ibframe list``)."""
    from . import scene as sc
    from .delta import DELTA_KERNELS
    from .registry import BENCHMARKS, CASES, available, available_solvers, get_solver, lookup
    from .stepping import available_schemes, get_scheme
    def line(obj):
        return getattr(obj, "description", "") or _first_line(obj)
    out = {"solvers": {n: line(get_solver(n)) for n in available_solvers()},
           "IB schemes (ib.scheme)": {n: line(get_scheme(n)) for n in available_schemes()},
           "delta kernels (ib.delta)": {n: f"{k.support}-point: {k.description}"
                                        for n, k in sorted(DELTA_KERNELS.items())}}
    for name in available_solvers():
        opts = get_solver(name).options
        for field, values in sorted(getattr(opts, "CHOICES", {}).items()):
            out[f"{field} models ({name}.{field})"] = dict(values)
    out["cell kinds ([[cells]] kind)"] = dict(sc.CELL_KINDS)
    out["red-cell presets ([[cells]] preset)"] = dict(sc.RBC_PRESET_NAMES)
    out["flow drives (flow.drive)"] = dict(sc.FLOW_DRIVES)
    out["validation cases (ibframe validate)"] = {n: lookup(CASES, n).description
                                                  for n in available(CASES)}
    out["benchmarks (ibframe bench)"] = {n: lookup(BENCHMARKS, n).description
                                         for n in available(BENCHMARKS)}
    return out


def _cmd_list(args) -> int:
    for kind, items in catalogue().items():
        print(f"{kind}:")
        for name, line in items.items():
            print(f"  {name:18s} {line}")
    return 0


def _version() -> str:
    from .io import git_revision, package_version
    return f"ibframe {package_version()} (git {git_revision()})"


def make_parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="ibframe", description="2D immersed-boundary blood flow")
    p.add_argument("--version", action="version", version=_version())
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("--solver", help="override the scene's solver (e.g. lbm)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a scene value, e.g. --set time.dt='1e-8 s' (repeatable)")
    r.add_argument("--output", help="output folder (default: the scene's output.directory)")
    r.add_argument("--threads", type=_threads_arg, metavar="N",
                   help="threads (machine.threads): 0 = automatic (the default), "
                   f"1..{_cores()} = exactly that many")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue from a checkpoint (the output file is appended to)")
    r.add_argument("--force", action="store_true",
                   help="run a scene whose time.dt is above an estimated stability limit "
                   "(refused without it: `ibframe plan SCENE` says the limits)")
    r.set_defaults(func=_cmd_run)

    pn = sub.add_parser(
        "plan", help="before a run: a scene's dt limits, cost and memory on each solver and "
        "IB scheme, from a short calibration run")
    pn.add_argument("scene", help="scene TOML file")
    pn.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                    help="override a scene value (repeatable), as for ibframe run")
    pn.add_argument("--solvers", help="comma-separated solvers (default: all registered)")
    pn.add_argument("--schemes", help="comma-separated IB schemes (default: all registered)")
    pn.add_argument("--steps", type=_positive_int, default=10, metavar="N",
                    help="steps timed per solver and scheme after two untimed ones (default 10)")
    pn.add_argument("--threads", type=_threads_arg, metavar="N",
                    help="threads (machine.threads), as for ibframe run")
    pn.add_argument("--target", type=_positive_float, metavar="ERR",
                    help="accuracy target: the error (compare's metric) a run must be within")
    pn.add_argument("--accuracy", metavar="COMPARE.json",
                    help="the JSON of `ibframe compare SCENE` whose measured errors and wall "
                         "times say which solver and scheme reach --target soonest")
    pn.add_argument("--json", metavar="PATH", help="write the plan as JSON")
    pn.set_defaults(func=_cmd_plan)

    v = sub.add_parser(
        "validate", help="run a validation case (ibframe validate --list)",
        description="Run a validation case. After the case's name: --json PATH (default "
        "results/validate_CASE_SOLVER.json), --png PATH (default: beside the JSON) and the "
        "case's own options as --name value (ibframe validate CASE --help lists them).")
    v.add_argument("case", nargs="?", help="the case (ibframe validate --list)")
    v.add_argument("--list", action="store_true", help="list the cases, one line each")
    v.add_argument("options", nargs=argparse.REMAINDER,
                   help="--json PATH, --png PATH and the case's options (--name value)")
    v.set_defaults(func=_cmd_validate)

    c = sub.add_parser(
        "compare", help="one scene on several solvers, schemes, grids and dts: error against "
        "wall seconds, the Pareto front (ibframe validate compare)",
        description="Run SCENE on each --solvers x --schemes x --resolutions (x --dts) and chart "
        "each run's error against its wall time; the same as ibframe validate compare --scene "
        "SCENE (ibframe validate compare --help lists the options).")
    c.add_argument("scene", help="scene TOML file")
    c.add_argument("options", nargs=argparse.REMAINDER,
                   help="--json PATH, --png PATH, --no-progress and the options (--name value)")
    c.set_defaults(func=_cmd_compare)

    e = sub.add_parser(
        "ensemble", help="run N realisations of a scene on Dask and pool their platelets",
        description="Run N realisations of a scene (run i with seed S + i, so other random "
        "placements) as Dask tasks, each writing OUT/run_<i>/NAME.h5 with checkpoints; then "
        "pool the finished runs' platelets into the folded lateral histogram and its near-wall "
        "excess with bootstrap intervals, and each run's cell-free layer (OUT/ensemble.json, "
        "ensemble.h5, ensemble.png; the layer and the platelets against time in "
        "ensemble_series.png). Rerun the same command to resume what is unfinished.")
    e.add_argument("scene", help="scene TOML file (with a [packing] table)")
    e.add_argument("--runs", type=int, required=True, metavar="N", help="realisations (>= 1)")
    e.add_argument("--seed", type=int, metavar="S",
                   help="seed of run 0 (run i: S + i; default: the scene's seed)")
    e.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://host:8786 (default: a local "
                   "cluster of one worker process per core)")
    e.add_argument("--workers", type=int, metavar="W",
                   help="worker processes of the local cluster (default: the cores / --threads)")
    e.add_argument("--output", help="ensemble folder (default: results/NAME_ensemble)")
    e.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a scene value for every run (repeatable)")
    e.add_argument("--solver", help="override the scene's solver")
    e.add_argument("--threads", type=_threads_arg, default=1, metavar="N",
                   help="threads of each run (default 1: one run per core)")
    e.add_argument("--checkpoint-every", default="2 min", metavar="TIME",
                   help="wall time between each run's checkpoints (default '2 min'; a scene's "
                   "checkpoint.wall_interval wins)")
    e.add_argument("--average-from", metavar="TIME",
                   help="start of the averaging window, simulated time, e.g. '200 ms' (default: "
                   "half the duration)")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument("--force", action="store_true",
                   help="run a scene whose time.dt is above an estimated stability limit "
                   "(refused without it, checked on the first run to do)")
    e.set_defaults(func=_cmd_ensemble)

    b = sub.add_parser(
        "blood", help="the cell-free layer, wall shear rate and platelet excess of finished runs",
        description="Read one or more runs' HDF5 files (ibframe run's output, with red cells, "
        "platelets and walls) and pool them as an ensemble does: the cell-free layer at each "
        "wall by both definitions, the wall shear rate reached, the platelets' folded lateral "
        "histogram and near-wall excess with bootstrap intervals, over the later half of the "
        "shortest run (or from --average-from, to --average-to); writes blood.json, blood.h5 (/histogram, "
        "/series), blood.png and blood_series.png.")
    b.add_argument("runs", nargs="+", metavar="RUN.h5",
                   help="the runs' HDF5 files; an earlier ensemble.h5 or blood.h5 adds the runs "
                   "whose series it kept (each seed once)")
    b.add_argument("--average-from", metavar="TIME",
                   help="start of the averaging window, simulated time, e.g. '200 ms' (default: "
                   "half the shortest run)")
    b.add_argument("--average-to", metavar="TIME",
                   help="end of the averaging window, simulated time, e.g. '167 ms' (default: "
                   "the end of the shortest run)")
    b.add_argument("--output", metavar="DIR",
                   help="folder for the files (default: the first run's folder)")
    b.set_defaults(func=_cmd_blood)

    pl = sub.add_parser("plot", help="draw a run: flow and cell outlines, optionally a GIF")
    from .plots import add_plot_arguments
    add_plot_arguments(pl)
    pl.set_defaults(func=_cmd_plot)

    ls = sub.add_parser("list", help="what this installation offers: solvers, IB schemes, "
                        "delta kernels, models, cell kinds, drives, cases, benchmarks")
    ls.set_defaults(func=_cmd_list)

    b = sub.add_parser(
        "bench", help="run a benchmark (ibframe bench --list)",
        description="Run a benchmark and print its result as JSON. After the benchmark's name: "
        "--json PATH (also write it there) and the benchmark's own options as --name value "
        "(ibframe bench NAME --help lists them).")
    b.add_argument("name", nargs="?", help="the benchmark, e.g. lbm, fftns, coupled "
                   "(ibframe bench --list)")
    b.add_argument("--list", action="store_true", help="list the benchmarks, one line each")
    b.add_argument("options", nargs=argparse.REMAINDER,
                   help="--json PATH and the benchmark's options (--name value)")
    b.set_defaults(func=_cmd_bench)
    return p


def _cores() -> int:
    from .threads import cores
    return cores()


def _positive_int(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: a whole number of at least 1")
    return n


def _positive_float(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        x = float("nan")
    if not x > 0 or x == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: a finite number > 0")
    return x


def _threads_arg(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = -1
    if not 0 <= n <= _cores():
        raise argparse.ArgumentTypeError(f"{text!r}: must be 0 (automatic) or 1..{_cores()} "
                                         "(this machine's cores)")
    return n


class _ArgumentParser(argparse.ArgumentParser):
    """argparse's usage errors as one line ``error: ...`` with exit code 2."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message}\n")


def _quiet_broken_pipe() -> None:
    """The reader of stdout has gone (``| head``): send the rest of the output nowhere."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


class _PipeSafe:
    """stdout that, once its reader has gone, drops the rest of the output instead of raising
    BrokenPipeError in the middle of a command (a run goes on and writes its files)."""

    def __init__(self, stream):
        self._s = stream

    def write(self, text):
        try:
            return self._s.write(text)
        except BrokenPipeError:
            _quiet_broken_pipe()
            return len(text)

    def flush(self):
        try:
            self._s.flush()
        except BrokenPipeError:
            _quiet_broken_pipe()

    def __getattr__(self, name):
        return getattr(self._s, name)


def main(argv=None) -> int:
    try:
        args = make_parser().parse_args(argv)
    except SystemExit as exc:          # --help, --version and usage errors
        return int(exc.code or 0)
    real = sys.stdout
    if not isinstance(real, _PipeSafe):
        sys.stdout = _PipeSafe(real)
    try:
        return args.func(args)
    except IbframeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.command == "validate" and args.case:
            print(f"error: validate {args.case}: interrupted (a validation keeps no partial "
                  f"results or checkpoints); rerun it with: {_rerun_validate(args)}",
                  file=sys.stderr)
        else:
            print("error: interrupted", file=sys.stderr)
        return 130
    finally:
        try:
            sys.stdout.flush()
        except (BrokenPipeError, ValueError):
            _quiet_broken_pipe()
        sys.stdout = real


if __name__ == "__main__":
    sys.exit(main())
