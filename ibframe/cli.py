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
    rep = sim.solver.report()
    head = ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                     for k, v in rep.items() if v is not None and k in
                     ("solver", "collision", "tau", "mach_expected", "nx", "ny", "precision",
                      "ny_box", "advection", "tether_stiffness_N_m3", "tether_dt_limit_s",
                      "fft_backend"))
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
    dv = getattr(sim.solver, "density_variation", None)
    if dv is not None:
        print(f"ibframe: max density variation |rho - rho0| / rho0 = {dv():.3g}")
    if res.profile_error is not None:
        what = "the cell-free analytic one" if scene.cells else "the analytic one"
        print(f"ibframe: relative L2 error of the velocity profile against {what}: "
              f"{res.profile_error:.3g}")
    for name, rep in (res.structures or {}).items():
        if "max_displacement_m" in rep:
            print(f"ibframe: {name}: largest marker displacement from its target "
                  f"{rep['max_displacement_m']:.3g} m, slip velocity "
                  f"{rep.get('max_slip_velocity_m_s', float('nan')):.3g} m/s")
    print(f"ibframe: wrote {res.h5_path}")
    if res.profile_png is not None:
        print(f"ibframe: wrote {res.profile_png}")
    return 0


def _cmd_validate(args) -> int:
    from .validation_cases import CASES, write_case

    if args.case not in CASES:
        raise IbframeError(f"validate: unknown case {args.case!r} (available: {', '.join(CASES)})")
    kw = {"solver": args.solver}
    if args.resolutions:
        kw["resolutions"] = tuple(int(r) for r in args.resolutions.split(","))
    if args.tau is not None:
        kw["tau"] = args.tau
    if args.collision:
        kw["collision"] = args.collision
    if args.time is not None:
        kw["t_end_diff"] = args.time
    if args.precision:
        kw["precision"] = args.precision
    if args.t_end is not None:
        if not args.t_end > 0:
            raise IbframeError(f"validate: --t-end must be > 0 s, got {args.t_end}")
        kw["t_end"] = args.t_end
    if args.marker_spacing is not None:
        if not 0 < args.marker_spacing <= 4:
            raise IbframeError(f"validate: --marker-spacing must be in (0, 4] (units of h), "
                               f"got {args.marker_spacing}")
        kw["marker_spacing"] = args.marker_spacing
    res = CASES[args.case](**kw)
    json_path = Path(args.json or f"results/validate_{args.case}_{args.solver}.json")
    if args.case in ("platelet-shear", "stiff-membrane"):
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(res, indent=1, default=float))
    if args.case == "platelet-shear":
        for r in res["results"]:
            print(f"  {r['shear_rate_1_s']:g} 1/s: largest deviation from a circle "
                  f"{100 * r['max_radial_deviation']:.3f} % (axis ratio - 1: "
                  f"{100 * r['max_axis_ratio_minus_1']:.3f} %; at the end {100 * r['final_radial_deviation']:.3f} %; "
                  f"Ca = mu gamma R / S = {r['capillary_number']:.3g}), "
                  + ("below" if r["below_1_percent"] else "ABOVE") + " the seed's 1 %")
        print(f"wrote {json_path}")
        return 0
    if args.case == "stiff-membrane":
        for r in res["results"]:
            print(f"  {args.solver}, scheme {r['scheme']}: largest stable dt {r['dt_max_s']:.3g} s "
                  f"= {r['c']:.3g} mu h / E; the seed's dt = 2e-8 s is "
                  + ("stable" if r["seed_dt_stable"] else
                     f"{r['seed_dt_over_limit']:.3g}x over the limit"))
        print(f"wrote {json_path}")
        return 0
    if args.case == "tether-stability":
        from .validation_cases import write_tether
        jp, pp = write_tether(res, json_path, args.png)
        for r in res["stability"]:
            print(f"  {r['n']} rows, kappa = {r['stiffness_N_m3']:.3g} N/m^3: largest stable dt "
                  f"= {r['dt_max_s']:.3g} s = {r['coefficient']:.3f} sqrt(rho h / kappa)")
        for r in res["slip"]:
            print(f"  kappa = {r['stiffness_N_m3']:.3g} N/m^3: profile error {r['profile_error']:.3e}, "
                  f"wall displacement {r['max_displacement_m']:.3e} m, slip velocity "
                  f"{r['max_slip_velocity_m_s']:.3e} m/s")
        print(f"wrote {jp}\nwrote {pp}")
        return 0
    jp, pp = write_case(res, json_path, args.png)
    if args.case == "ellipse-relaxation":
        for scheme, r in res["schemes"].items():
            for h, e, d, q in zip(r["h"], r["radius_error"], r["area_drift_per_s"],
                                  r["final_axis_ratio"]):
                print(f"  {scheme:8s} h = {h:.4g} m: final radius vs equal-area circle {e:.3e}, "
                      f"area drift {d:.3e} /s, final axis ratio {q:.4f}")
            print(f"  {scheme}: observed order of the radius error {r['observed_order']:.3f}")
        print(f"wrote {jp}\nwrote {pp}")
        return 0
    for h, e in zip(res["h"], res["errors"]):
        print(f"  h = {h:.4g} m   relative L2 error = {e:.3e}")
    print(f"{args.case} ({args.solver}): observed order {res['observed_order']:.3f} "
          f"(pairwise {', '.join(f'{o:.3f}' for o in res['pairwise_orders'])})")
    if "nu_relative_error" in res:
        print("  effective viscosity from the energy decay, relative error: "
              + ", ".join(f"{e:.2e}" for e in res["nu_relative_error"]))
    if "temporal_errors" in res:
        print(f"  temporal order {res['temporal_order']:.3f} (dt = "
              + ", ".join(f"{d:.3g}" for d in res["temporal_dt"]) + " s; errors "
              + ", ".join(f"{e:.2e}" for e in res["temporal_errors"]) + ")")
    for k, v in res.get("extra_reports", {}).items():
        print(f"  {k}: {v}")
    if res.get("at_roundoff"):
        print("  all errors are at round-off level: the scheme is exact for this flow, so the "
              "'order' above is noise")
    print(f"wrote {jp}\nwrote {pp}")
    return 0


def _cmd_bench(args) -> int:
    from .registry import get_solver

    if args.solver == "coupled":
        from .bench_coupled import bench_coupled
        res = bench_coupled(solver=args.fluid, threads=args.threads, steps=args.steps)
    else:
        cls = get_solver(args.solver)
        bench = getattr(cls, "benchmark", None)
        if bench is None:
            raise IbframeError(f"bench: solver {args.solver!r} has no benchmark")
        res = bench(size=args.size, precision=args.precision, threads=args.threads,
                    steps=args.steps)
    text = json.dumps(res, indent=1, default=float)
    print(text)
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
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

    v = sub.add_parser("validate", help="run a validation case at several resolutions")
    v.add_argument("case", help="poiseuille | couette | taylor-green | tether-stability | "
                   "stiff-membrane | ellipse-relaxation | platelet-shear")
    v.add_argument("--solver", default="lbm")
    v.add_argument("--json", help="where to write the metrics JSON")
    v.add_argument("--png", help="where to write the error-vs-h PNG (default: beside the JSON)")
    v.add_argument("--resolutions", help="comma-separated rows across the channel, e.g. 16,32,64")
    v.add_argument("--tau", type=float, help="LBM relaxation time kept fixed (sets dt)")
    v.add_argument("--collision", choices=["bgk", "trt"])
    v.add_argument("--time", type=float, help="end time in units of W^2/nu")
    v.add_argument("--precision", choices=["float64", "float32"])
    v.add_argument("--t-end", type=float, help="end time [s] of ellipse-relaxation "
                   "(default 3e-3)")
    v.add_argument("--marker-spacing", type=float, help="membrane marker spacing in units of h "
                   "for ellipse-relaxation (default 0.5, the seed's rule)")
    v.set_defaults(func=_cmd_validate)

    pl = sub.add_parser("plot", help="draw a run: flow and cell outlines, optionally a GIF")
    pl.add_argument("run", help="the run's HDF5 file")
    pl.add_argument("--times", help="comma-separated times [s] of the snapshots (nearest frames)")
    pl.add_argument("--gif", action="store_true", help="also write an animation of all frames")
    pl.add_argument("--field", default="speed", choices=["speed", "ux"])
    pl.add_argument("--output", help="folder for the figures (default: beside the HDF5 file)")
    pl.set_defaults(func=_cmd_plot)

    b = sub.add_parser("bench", help="benchmark a solver")
    b.add_argument("solver", help="solver name (lbm, fftns) or 'coupled' (the seed's whole-blood "
                   "step with 140 RBCs)")
    b.add_argument("--fluid", default="lbm", help="with 'coupled': the fluid solver")
    b.add_argument("--size", type=int, default=1024, help="grid size N (N x N)")
    b.add_argument("--precision", default="float64", choices=["float64", "float32"])
    b.add_argument("--threads", type=int, default=0, help="threads (0: all cores)")
    b.add_argument("--steps", type=int, help="time steps to time (default: about 2 s of work)")
    b.add_argument("--json", help="where to write the result JSON")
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
