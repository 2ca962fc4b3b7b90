"""The 40 % scene on three grids, seeds 1 and 2, window by window: the medium preset (h = 1/3 um,
``examples/whole_blood_40_medium.toml``), the fine preset (h = 1/4 um, runs 0, 1 of its 400 ms
ensemble) and the quick grid with the walls' repulsion (h = 1/2 um, runs 0, 1 of ``wb40_rep``).

    python compare_windows.py [MEDIUM.h5]

MEDIUM.h5: a file with ``series/run_000`` and ``series/run_001`` (the medium ensemble's
``ensemble.h5``, or ``ibframe blood`` of its two runs' HDF5 files; default ``w150_250/blood.h5``
here, the runs to 251 ms, whose output is ``compare_windows.txt``).
Prints, per window of simulated time that the medium runs have reached, the cell-free layer by
outermost membranes and by cell centres (um; mean over both walls and both runs) and the mean
velocity (mm/s; mean over both runs), medium / fine / quick.
"""
import pathlib
import sys

import h5py
import numpy as np

HERE = pathlib.Path(__file__).parent
DAY = HERE.parents[2] / "2026-12-24" / "whole_blood"
medium = sys.argv[1] if len(sys.argv) > 1 else HERE / "w150_250" / "blood.h5"
fine = DAY / "wb40_fine_400" / "ensemble.h5"
quick = DAY / "wb40_rep" / "ensemble.h5"


def window(f, a, b, key):
    out = []
    for r in ("run_000", "run_001"):
        g = f["series/" + r]
        t = g["t"][:] * 1e3
        m = (t >= a) & (t < b)
        if not m.any():
            return float("nan")
        if key == "mean_velocity":
            out.append(g[key][m].mean() * 1e3)
        else:
            out += [g[key + "_bottom"][m].mean() * 1e6, g[key + "_top"][m].mean() * 1e6]
    return float(np.mean(out))


with h5py.File(medium, "r") as M, h5py.File(fine, "r") as F, h5py.File(quick, "r") as Q:
    end = min(M["series/run_000/t"][-1], M["series/run_001/t"][-1]) * 1e3
    print(f"medium runs reached {end:.1f} ms")
    print("window [ms] | membranes medium / fine / quick [um] | centres [um] | "
          "mean velocity [mm/s]")
    wins = [(0, 0.6), (0, 10), (10, 25), (25, 50), (50, 75), (75, 100)]
    wins += [(a, a + 25) for a in range(100, 400, 25)]
    wins += [(73.5, 147), (120, 240), (200, 400), (round(end / 2), end + 0.1),
             (max(end - 25, 0), end + 0.1)]
    for a, b in wins:
        if a >= end:
            continue
        b = min(b, end + 0.1)         # every grid over the same span
        v = [window(f, a, b, k) for k in ("cfl_membrane", "cfl_centres", "mean_velocity")
             for f in (M, F, Q)]
        print(f"{a:g}-{min(b, end):.4g} | {v[0]:.2f} / {v[1]:.2f} / {v[2]:.2f} | {v[3]:.2f} / {v[4]:.2f} / "
              f"{v[5]:.2f} | {v[6]:.2f} / {v[7]:.2f} / {v[8]:.2f}")
