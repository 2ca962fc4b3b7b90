"""Poiseuille flow with BGK and TRT at the tau of Crowl & Fogelson 2010 (4.03) and at
tau = 1/2 + sqrt(3/16).

REFERENCES.md: BGK with halfway bounce-back and Guo forcing is exact for Poiseuille flow only at
tau = 1/2 + sqrt(3/16) ~ 0.933; TRT with magic Lambda = 3/16 is exact at every tau. This script
measures all four combinations at three resolutions and writes one JSON and one PNG.

    python validation/lbm_poiseuille_bgk_trt.py [--out results/validation] [--resolutions 16,32,64]
"""
import json
import math

from validation._script import options_of, parse
from validation.cases import poiseuille
from validation.plots import plot_convergence

#: the LBM relaxation time of Crowl & Fogelson 2010
CF2010_TAU = 4.03
MAGIC_TAU = 0.5 + math.sqrt(3.0 / 16.0)


def main():
    _, out, res = parse()
    # every run's options, checked before any work
    opts = {(c, tau): options_of(poiseuille, resolutions=res, tau=tau, collision=c)
            for c in ("bgk", "trt") for tau in (CF2010_TAU, MAGIC_TAU)}
    out.mkdir(parents=True, exist_ok=True)
    runs = {}
    for collision in ("bgk", "trt"):
        for tau in (CF2010_TAU, MAGIC_TAU):
            r = poiseuille.measure(opts[collision, tau])
            key = f"{collision}_tau{tau:.3f}"
            runs[key] = r.to_dict()
            print(f"{key:16s} errors " + " ".join(f"{e:.3e}" for e in r.errors)
                  + f"   observed order {r.observed_order:.3f}")
    summary = {k: {"h": v["h"], "errors": v["errors"], "observed_order": v["observed_order"]}
               for k, v in runs.items()}
    b, t = runs[f"bgk_tau{CF2010_TAU:.3f}"], runs[f"trt_tau{CF2010_TAU:.3f}"]
    # "seed_tau": Crowl & Fogelson's tau (the key is kept for earlier outputs)
    summary["bgk_over_trt_error_ratio_at_seed_tau_finest"] = (
        b["errors"][-1] / t["errors"][-1] if t["errors"][-1] > 0 else float("inf"))
    (out / "lbm_poiseuille_bgk_trt.json").write_text(json.dumps({"runs": runs, "summary": summary},
                                                               indent=1, default=float))
    plot_convergence([{"label": k, "h": v["h"], "errors": v["errors"]} for k, v in runs.items()],
                     out / "lbm_poiseuille_bgk_trt.png",
                     title="Poiseuille, LBM: BGK vs TRT (magic 3/16) at tau 4.03 and 0.933")
    print(f"wrote {out / 'lbm_poiseuille_bgk_trt.json'} and .png")


if __name__ == "__main__":
    main()
