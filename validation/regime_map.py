"""The red cell's regime maps of several solvers on the same axes (issue 13: "draw the regime
map for both solvers on the same axes"), from the JSON results of ``ibframe validate
rbc-regimes`` (one per solver).

    python validation/regime_map.py results/rbc_regimes_lbm.json results/rbc_regimes_fftns.json \
        --png results/rbc_regimes_both.png

Each result is drawn in its own colour, nudged sideways (circles: tank-treading, crosses:
tumbling, question marks: undetermined), with Sui et al.'s transition (validation.plots.
plot_rbc_regimes); the runs that disagree between the solvers are printed.
"""
import argparse
import json
import sys
from pathlib import Path


def disagreements(results: list) -> list:
    """(E_B, shear rate, {solver: regime}) of every point the results classify differently."""
    seen: dict = {}
    for res in results:
        for r in res["runs"]:
            key = (r["bending_modulus_dyn_cm"], r["shear_rate_1_s"])
            seen.setdefault(key, {})[res["solver"]] = r["regime"]
    return [(eb, g, d) for (eb, g), d in sorted(seen.items()) if len(set(d.values())) > 1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("results", nargs="+", help="rbc-regimes JSON files")
    ap.add_argument("--png", default="results/rbc_regimes_both.png")
    a = ap.parse_args(argv)
    results = []
    for p in a.results:
        try:
            r = json.loads(Path(p).read_text())
        except (OSError, ValueError) as exc:
            print(f"error: {p}: not a readable JSON file ({exc})", file=sys.stderr)
            return 2
        if r.get("case") != "rbc-regimes":
            print(f"error: {p}: not an rbc-regimes result (case {r.get('case')!r})",
                  file=sys.stderr)
            return 2
        results.append(r)
    from validation.plots import plot_rbc_regimes
    out = plot_rbc_regimes(results, a.png)
    for eb, g, d in disagreements(results):
        print(f"E_B = {eb:g} dyn cm, {g:g} 1/s: " + ", ".join(f"{s} {v}" for s, v in d.items()))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
