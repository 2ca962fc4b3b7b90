"""Command line: ``ibframe run | validate | bench``.

Errors the framework raises on purpose (bad scene values, unstable runs) are printed as one line
``error: ...`` with exit code 2, without a traceback.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .errors import IbframeError


def _cmd_run(args) -> int:
    from .scene import load_scene
    from .simulation import build

    import warnings

    scene = load_scene(args.scene, overrides=args.set or (), solver=args.solver)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # printed below, once, as one line each
        sim = build(scene)
    for w in sim.warnings:
        print(f"warning: {w}", file=sys.stderr)
    head = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in sim.solver.headline().items() if v is not None)
    print(f"ibframe: scene '{scene.name}' ({head}); {sim.threads} thread(s)")
    from .simulation import Interrupted
    try:
        res = sim.run(progress=not args.no_progress, directory=args.output, restart=args.restart)
    except Interrupted as exc:
        extra = "".join(f" --set {s}" for s in (args.set or []))
        extra += f" --solver {args.solver}" if args.solver else ""
        extra += f" --output {args.output}" if args.output else ""
        print(f"ibframe: {str(exc).split('; resume with')[0]}; resume with: ibframe run "
              f"{args.scene}{extra} --restart {exc.checkpoint}", file=sys.stderr)
        return 130
    print(f"ibframe: {res.steps} steps to t = {res.t:.6g} s in {res.wall_seconds:.2f} s "
          f"({res.mlups:.1f} MLUPS)")
    for what, value in sim.solver.diagnostics().items():
        print(f"ibframe: {what} = {value:.3g}")
    if res.profile_error is not None:
        what = "the cell-free analytic one" if scene.cells else "the analytic one"
        print(f"ibframe: relative L2 error of the velocity profile against {what}: "
              f"{res.profile_error:.3g}")
    for name, rep in (res.structures or {}).items():
        items = ", ".join(f"{k} = {v:.3g}" if isinstance(v, float) else f"{k} = {v}"
                          for k, v in rep.items())
        print(f"ibframe: {name}: {items}")
    print(f"ibframe: wrote {res.h5_path}")
    if res.profile_png is not None:
        print(f"ibframe: wrote {res.profile_png}")
    return 0


def _flag_values(tokens, where: str) -> dict:
    """``--name value`` / ``--name=value`` pairs -> {name: value}, '-' in a name read as '_';
    ``-h`` / ``--help`` -> {'help': True}, ``--list`` -> {'list': True}. Errors are one line starting with ``where``."""
    out = {}
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok in ("-h", "--help", "--list"):
            out["list" if tok == "--list" else "help"] = True
            i += 1
            continue
        if not tok.startswith("--") or len(tok) == 2:
            raise IbframeError(f"{where}: unexpected argument {tok!r} (options are written "
                               f"--name value)")
        name, eq, value = tok[2:].partition("=")
        i += 1
        if not eq:
            if i >= len(tokens) or tokens[i].startswith("--"):
                raise IbframeError(f"{where}: --{name} needs a value")
            value = tokens[i]
            i += 1
        key = name.replace("-", "_")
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


def _write_json(result: dict, path: Path) -> str:
    text = json.dumps(result, indent=1, default=float)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)
    return text


def _app_and_options(group: str, args, name, command: str, what: str, usage: str):
    """(the case / benchmark, its validated options, the --json and --png values), or None when
    only a list or help was asked for (printed here)."""
    if args.list:
        _print_list(group)
        return None
    app = _lookup_app(group, name, command, what)
    where = f"{command} {name}"
    values = _flag_values(args.options, where)
    if values.pop("list", False):
        _print_list(group)
        return None
    if values.pop("help", False):
        print(f"usage: ibframe {command} {name} {usage}\n{app.description}\noptions of this "
              f"{what}:")
        print("\n".join(app.usage()))
        return None
    paths = values.pop("json", None), values.pop("png", None)
    return app, _app_options(app, values, where), paths


def _cmd_validate(args) -> int:
    """Run a registered validation case: its options from the remaining ``--name value``
    arguments, its summary printed, its JSON and figures written."""
    from .registry import CASES

    got = _app_and_options(CASES, args, args.case, "validate", "case",
                           "[--json PATH] [--png PATH] [--OPTION VALUE ...]")
    if got is None:
        return 0
    case, opts, (json_arg, png_arg) = got
    res = case.run(opts)
    for line in case.summary(res):
        print(line)
    solver = res.get("solver")
    json_path = Path(json_arg or f"results/validate_{args.case}"
                     + (f"_{solver}" if solver else "") + ".json")
    _write_json(res, json_path)
    print(f"wrote {json_path}")
    for p in case.figure(res, Path(png_arg) if png_arg else json_path.with_suffix(".png")):
        print(f"wrote {p}")
    return 0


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
    res = bench.run(opts)
    print(json.dumps(res, indent=1, default=float))
    if json_arg:
        p = Path(json_arg)
        _write_json(res, p)
        print(f"wrote {p}")
    return 0


def _cmd_plot(args) -> int:
    from .plots import plot_run

    if not Path(args.run).is_file():
        raise IbframeError(f"plot: {args.run!r} is not a file")
    times = [float(t) for t in args.times.split(",")] if args.times else None
    for p in plot_run(args.run, out_dir=args.output, times=times, gif=args.gif, field=args.field):
        print(f"wrote {p}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ibframe", description="2D immersed-boundary blood flow")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a scene file")
    r.add_argument("scene", help="scene TOML file")
    r.add_argument("--solver", help="override the scene's solver (e.g. lbm)")
    r.add_argument("--set", action="append", metavar="SECTION.KEY=VALUE",
                   help="override a scene value, e.g. --set time.dt='1e-8 s' (repeatable)")
    r.add_argument("--output", help="output folder (default: the scene's output.directory)")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")
    r.add_argument("--restart", metavar="CHECKPOINT",
                   help="continue from a checkpoint (the output file is appended to)")
    r.set_defaults(func=_cmd_run)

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

    pl = sub.add_parser("plot", help="draw a run: flow and cell outlines, optionally a GIF")
    pl.add_argument("run", help="the run's HDF5 file")
    pl.add_argument("--times", help="comma-separated times [s] of the snapshots (nearest frames)")
    pl.add_argument("--gif", action="store_true", help="also write an animation of all frames")
    pl.add_argument("--field", default="speed", choices=["speed", "ux"])
    pl.add_argument("--output", help="folder for the figures (default: beside the HDF5 file)")
    pl.set_defaults(func=_cmd_plot)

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


def main(argv=None) -> int:
    args = make_parser().parse_args(argv)
    try:
        return args.func(args)
    except IbframeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
