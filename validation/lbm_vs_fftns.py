"""The same channel and Taylor-Green scenes on both solvers: accuracy against grid spacing and
against wall-clock time (the speed-accuracy chart), in one JSON and two PNGs.

    python validation/lbm_vs_fftns.py [--out results/validation] [--resolutions 16,32,64]

LBM: BGK at tau = 1 and TRT (magic 3/16); FFT: Navier-Stokes with tethered walls (one stiffness for
all grids, a quarter of the stable limit at the coarsest grid). Same dt for both solvers at each
grid (diffusive scaling, dt = (tau - 1/2) h^2 / (3 nu) with tau = 1).
"""
import json

from ibframe.plots import pyplot
from validation._script import options_of, parse
from validation.cases import couette, poiseuille, taylor_green

CASES = {"poiseuille": poiseuille, "couette": couette}

RUNS = [("lbm", "bgk"), ("lbm", "trt"), ("fftns", "bgk")]


def main():
    _, out, res = parse()
    # every run's options, checked before any work (a grid a solver cannot plan is one line)
    opts = {(case, solver, coll): options_of(CASES[case], solver=solver, resolutions=res,
                                             tau=1.0, collision=coll)
            for case in ("poiseuille", "couette") for solver, coll in RUNS}
    tg = {solver: options_of(taylor_green, solver=solver, resolutions=res, tau=1.0,
                             resolutions_only=True) for solver in ("lbm", "fftns")}
    out.mkdir(parents=True, exist_ok=True)
    data = {}
    for solver, coll in RUNS:  # warm-up: load the compiled kernels before anything is timed
        couette.run(couette.Options(solver=solver, resolutions=(8, 16), tau=1.0, collision=coll))
    for case in ("poiseuille", "couette"):
        for solver, coll in RUNS:
            m = CASES[case]
            r = m.run(opts[case, solver, coll])
            label = f"{solver}" + (f" {coll}" if solver == "lbm" else "")
            data[f"{case}|{label}"] = r
            print(f"{case:10s} {label:9s} errors " + " ".join(f"{e:.2e}" for e in r["errors"])
                  + f"  order {r['observed_order']:.2f}  wall " + " ".join(f"{w:.2f}s" for w in r["wall_seconds"]))
    for solver in ("lbm", "fftns"):
        r = taylor_green.run(tg[solver])
        data[f"taylor-green|{solver}"] = r
        print(f"{'taylor-green':10s} {solver:9s} errors " + " ".join(f"{e:.2e}" for e in r["errors"])
              + f"  order {r['observed_order']:.2f}  wall " + " ".join(f"{w:.2f}s" for w in r["wall_seconds"]))
    (out / "lbm_vs_fftns.json").write_text(json.dumps(data, indent=1, default=float))
    plt = pyplot()
    for xkey, fname, xlabel in (("h", "lbm_vs_fftns_error_vs_h.png", "h [um]"),
                                ("wall_seconds", "lbm_vs_fftns_error_vs_time.png", "wall time [s]")):
        fig, axes = plt.subplots(1, 3, figsize=(13, 4), dpi=110)
        for ax, case in zip(axes, ("poiseuille", "couette", "taylor-green")):
            for key, r in data.items():
                if key.split("|")[0] != case:
                    continue
                x = [v * (1e6 if xkey == "h" else 1) for v in r[xkey]]
                ax.loglog(x, [max(e, 1e-16) for e in r["errors"]], "o-", label=key.split("|")[1])
            ax.set_title(case, fontsize=10)
            ax.set_xlabel(xlabel)
            ax.set_ylabel("relative L2 velocity error")
            ax.grid(alpha=0.3, which="both")
            ax.legend(frameon=False, fontsize=8)
        fig.tight_layout()
        fig.savefig(out / fname)
        plt.close(fig)
    print(f"wrote {out / 'lbm_vs_fftns.json'} and two PNGs")


if __name__ == "__main__":
    main()
