"""The fine 40 % ensemble grown to four runs, run by run and window by window.

    python per_run_windows.py [blood.h5]

blood.h5 (default: this folder's) is ``ibframe blood`` of the first pair's aggregate
(``../../../2026-12-24/whole_blood/wb40_fine_400/ensemble.h5``: seeds 1, 2, float64, to 400 ms)
beside the new pair's run files (seeds 3, 4, float32). Prints, per window of simulated time up to
the new runs' end, each run's layer by membranes and by centres [um] (mean of its two walls),
mean velocity [mm/s], wall shear rate [1/s] (mean of its two walls) and the membranes' closest
approach to a wall [um] (smallest over the window), then the mean of each pair: whether the new
runs fall where the first two did.
"""
import pathlib
import sys

import h5py
import numpy as np

path = sys.argv[1] if len(sys.argv) > 1 else pathlib.Path(__file__).parent / "blood.h5"


def stats(g, a, b):
    t = g["t"][:] * 1e3
    m = (t >= a - 1e-9) & (t <= b + 1e-9)
    two = lambda k: 0.5 * (np.nanmean(g[k + "_bottom"][m]) + np.nanmean(g[k + "_top"][m]))
    return (two("cfl_membrane") * 1e6, two("cfl_centres") * 1e6,
            np.nanmean(g["mean_velocity"][m]) * 1e3, two("wall_shear_rate"),
            min(np.nanmin(g["wall_gap_bottom"][m]), np.nanmin(g["wall_gap_top"][m])) * 1e6)


with h5py.File(path, "r") as f:
    runs = sorted(f["series"])
    end = min(f["series"][r]["t"][-1] for r in runs) * 1e3
    print(f"{len(runs)} runs, common end {end:.0f} ms")
    cuts = (0, 25, 50, 75, 100, 125, 150, 175, 200, 250, 300, 350)
    edges = [e for e in cuts if e < end] + [end]
    wins = list(zip(edges[:-1], edges[1:])) + [(end / 2, end)]
    for a, b in wins:
        print(f"--- {a:.0f}-{b:.0f} ms: layer membranes / centres [um], velocity [mm/s], "
              "wall shear [1/s], closest approach [um]")
        rows = {}
        for r in runs:
            g = f["series"][r]
            rows[r] = stats(g, a, b)
            print(f"  {r} (seed {g.attrs['seed']}): " + ", ".join(f"{x:.2f}" for x in rows[r]))
        for name, rs in (("first pair", runs[:2]), ("new pair", runs[2:])):
            if rs:
                mean = np.mean([rows[r] for r in rs], axis=0)
                print(f"  {name}: " + ", ".join(f"{x:.2f}" for x in mean))
