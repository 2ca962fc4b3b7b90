"""The 20 % quick scene with the seed's red cell (K = 5e2 dyn/cm) against the reduced one (K = 4),
window by window.

    python compare_windows.py [SEED.h5 REDUCED.h5]

SEED.h5: the seed-cell ensemble's ``ensemble.h5`` (this folder; seeds 1, 2, dt 1e-8 s);
REDUCED.h5: the reduced cell's 400 ms ensemble (``../../../2026-12-24/whole_blood/
wb20_400ms_6runs/ensemble.h5``; seeds 1-6, dt 1.1e-7 s). Prints, per window of simulated time,
the cell-free layer by outermost membranes and by cell centres (um; mean over both walls of the
runs named) and the mean velocity (mm/s): the seed cell's seeds 1-2, the reduced cell's same
seeds, and the reduced cell's seeds 3-6 as the seed-to-seed spread (their smallest and largest
per-run value).
"""
import pathlib
import sys

import h5py
import numpy as np

HERE = pathlib.Path(__file__).parent
seed = sys.argv[1] if len(sys.argv) > 2 else HERE / "ensemble.h5"
reduced = (sys.argv[2] if len(sys.argv) > 2 else
           HERE.parents[2] / "2026-12-24" / "whole_blood" / "wb20_400ms_6runs" / "ensemble.h5")


def per_run(f, run, a, b, key):
    g = f["series/" + run]
    t = g["t"][:] * 1e3
    m = (t >= a) & (t < b)
    if key == "mean_velocity":
        return g[key][m].mean() * 1e3
    return 0.5 * (g[key + "_bottom"][m].mean() + g[key + "_top"][m].mean()) * 1e6


def platelet_wall_distance(f, run, a, b, width=50e-6):
    """Mean over the window and the run's platelets of the distance to the nearer wall [um]."""
    g = f["series/" + run]
    t = g["t"][:] * 1e3
    m = (t >= a) & (t < b)
    y = g["platelet_y"][m]
    return float(np.mean(np.minimum(y, width - y)) * 1e6)


KEYS = ("cfl_membrane", "cfl_centres", "mean_velocity")
with h5py.File(seed, "r") as S, h5py.File(reduced, "r") as R:
    end = min(S["series/run_000/t"][-1], S["series/run_001/t"][-1]) * 1e3
    print(f"seed cell to {end:.1f} ms")
    print("window [ms] | membranes: seed / reduced (seeds 3-6) [um] | centres [um] | "
          "mean velocity [mm/s] | platelets' distance to the nearer wall [um]")
    for a, b in [(0, 0.6), (0, 5), (5, 10), (10, 15), (15, 20), (20, 25), (12.5, 25.1), (0, 25.1)]:
        if a > end:
            continue
        cells = []
        for k in KEYS:
            s = np.mean([per_run(S, r, a, b, k) for r in ("run_000", "run_001")])
            r12 = np.mean([per_run(R, r, a, b, k) for r in ("run_000", "run_001")])
            rest = [per_run(R, f"run_00{i}", a, b, k) for i in range(2, 6)]
            cells.append(f"{s:.2f} / {r12:.2f} ({min(rest):.2f}-{max(rest):.2f})")
        s = np.mean([platelet_wall_distance(S, r, a, b) for r in ("run_000", "run_001")])
        r12 = np.mean([platelet_wall_distance(R, r, a, b) for r in ("run_000", "run_001")])
        cells.append(f"{s:.2f} / {r12:.2f}")
        print(f"{a}-{b} | " + " | ".join(cells))
