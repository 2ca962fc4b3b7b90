"""The 20 % scene on the fine and the quick grid, seeds 1 and 2, window by window.

    python compare_windows.py [FINE.h5 QUICK.h5]

FINE.h5: the fine ensemble's ``ensemble.h5`` (this folder); QUICK.h5: ``ibframe blood`` of the
quick runs 0 and 1 (``../wb20_quick_seeds12_50_100/blood.h5``). Prints, for each window of
simulated time, the cell-free layer by outermost membranes and by cell centres (um; mean over
both walls and both runs) and the mean velocity (mm/s; mean over both runs).
"""
import pathlib
import sys

import h5py
import numpy as np

HERE = pathlib.Path(__file__).parent
fine = sys.argv[1] if len(sys.argv) > 2 else HERE / "ensemble.h5"
quick = sys.argv[2] if len(sys.argv) > 2 else HERE.parent / "wb20_quick_seeds12_50_100" / "blood.h5"


def window(f, a, b, key):
    out = []
    for r in ("run_000", "run_001"):
        g = f["series/" + r]
        t = g["t"][:] * 1e3
        m = (t >= a) & (t < b)
        if key == "mean_velocity":
            out.append(g[key][m].mean() * 1e3)
        else:
            out += [g[key + "_bottom"][m].mean() * 1e6, g[key + "_top"][m].mean() * 1e6]
    return float(np.mean(out))


with h5py.File(fine, "r") as F, h5py.File(quick, "r") as Q:
    print("window [ms] | membranes fine / quick [um] | centres fine / quick [um] | "
          "mean velocity fine / quick [mm/s]")
    for a, b in [(0, 0.6), (0, 10), (10, 25), (25, 50), (50, 75), (75, 100), (90, 101)]:
        v = [window(f, a, b, k) for k in ("cfl_membrane", "cfl_centres", "mean_velocity")
             for f in (F, Q)]
        print(f"{a}-{b} | {v[0]:.2f} / {v[1]:.2f} | {v[2]:.2f} / {v[3]:.2f} | {v[4]:.2f} / {v[5]:.2f}")
