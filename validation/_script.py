"""Command line shared by the validation scripts: ``--out`` (created) and ``--resolutions``."""
import argparse
from pathlib import Path


def parse(resolutions: "str | None" = "16,32,64", more=None):
    """(args, output folder, resolutions tuple or None); ``more(parser)`` adds script options."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="results/validation")
    if resolutions:
        ap.add_argument("--resolutions", default=resolutions)
    if more:
        more(ap)
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = tuple(int(r) for r in a.resolutions.split(",")) if resolutions else None
    return a, out, res
