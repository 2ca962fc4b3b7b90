"""The ellipse-relaxation case (an elliptical membrane relaxing to a circle in fluid at rest) on
both solvers: radius error against grid spacing and against wall-clock time (the speed-accuracy
chart of the membrane coupling), for Crowl & Fogelson's marker spacing h/2 and for spacing h.

    python validation/ellipse_lbm_vs_fftns.py [--out results/validation] [--from DIR]

Runs the ``validation.cases.ellipse_relaxation`` case (the scene's default IB scheme, the
explicit step of Crowl & Fogelson 2010, section 2.3; 20 / 40 / 80 points across, 3 ms; 4.5 min
in all on the 2-core machine, nothing else running: the chart's wall times are only fair on a
quiet machine) and writes one JSON per run and the two PNGs. ``--from DIR`` redraws from JSONs
written before (named ``ellipse_<solver>_<spacing>.json``).
"""
import json
from pathlib import Path

from ibframe.plots import pyplot
from ibframe.scene import IBOptions
from validation._script import options_of, parse
from validation.cases import ellipse_relaxation

#: the scene's default IB time scheme (the explicit step of Crowl & Fogelson 2010, section 2.3)
SCHEME = IBOptions().scheme
RUNS = [(s, m) for s in ("lbm", "fftns") for m in (0.5, 1.0)]


def main():
    a, out, _ = parse(None, lambda ap: ap.add_argument(
        "--from", dest="src", help="folder with the JSONs of an earlier run"))
    # every run's options, checked before any work
    opts = {(solver, spacing): options_of(ellipse_relaxation, solver=solver, schemes=(SCHEME,),
                                          marker_spacing=spacing) for solver, spacing in RUNS}
    out.mkdir(parents=True, exist_ok=True)
    data = {}
    for solver, spacing in RUNS:
        name = f"ellipse_{solver}_{spacing}.json"
        if a.src:
            r = json.loads((Path(a.src) / name).read_text())
        else:
            r = ellipse_relaxation.run(opts[solver, spacing])
            (out / name).write_text(json.dumps(r, indent=1, default=float))
        data[(solver, spacing)] = r
        s = next(iter(r["schemes"].values()))   # the one scheme of the run
        print(f"{solver:6s} spacing {spacing:.1f} h: radius error "
              + " ".join(f"{e:.2e}" for e in s["radius_error"])
              + "  orders " + " ".join(f"{o:.2f}" for o in s["pairwise_orders"])
              + "  wall " + " ".join(f"{w:.0f}s" for w in s["wall_seconds"]))
    plt = pyplot()
    for xkey, fname, xlabel in (("h", "ellipse_error_vs_h.png", "h [um]"),
                                ("wall_seconds", "ellipse_error_vs_time.png",
                                 "wall time of the run [s]")):
        fig, ax = plt.subplots(figsize=(6, 4.2), dpi=110)
        for (solver, spacing), r in data.items():
            s = next(iter(r["schemes"].values()))
            x = [v * (1e6 if xkey == "h" else 1) for v in s[xkey]]
            ax.loglog(x, s["radius_error"], "o-" if solver == "lbm" else "s--",
                      label=f"{solver}, markers {spacing:g} h apart")
        ax.set_xlabel(xlabel)
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_ylabel("final radius vs equal-area circle")
        ax.set_title(f"ellipse relaxation, 3 ms ({SCHEME} scheme)", fontsize=10)
        ax.grid(alpha=0.3, which="both")
        ax.legend(frameon=False, fontsize=8)
        fig.tight_layout()
        fig.savefig(out / fname)
        print(f"wrote {out / fname}")


if __name__ == "__main__":
    main()
