"""Are the seed's red cells on the quick 20 % grid held at the walls by the grid or by their
stiffness? The four 25 ms pairs (seeds 1, 2) side by side: the seed's cell (K = 5e2 dyn/cm,
dt 1e-8 s) and the reduced one (K = 4, dt 1.1e-7 s), each with plain halfway walls and with the
walls' repulsion (``ib.wall_repulsion_range = "0.5 um"``, README "A wall that pushes back"), and
with the repulsion's range at 2h = 1 um, past the kernel's reach into the ghost rows.

    python compare_repulsion.py

Reads this folder's ``seed_rep/ensemble.h5`` and ``reduced_rep/ensemble.h5`` (0.5 um),
``seed_rep1/ensemble.h5`` and ``reduced_rep1/ensemble.h5`` (1 um), the seed cell's
plain-wall pair ``../wb20_seedcell_25/ensemble.h5`` and the reduced cell's plain-wall runs 0-1
of ``../../../2026-12-24/whole_blood/wb20_400ms_6runs/ensemble.h5``. Prints per window of
simulated time: the layer by membranes [um] (mean of both walls and runs), the mean velocity
[mm/s], and per wall of each run (run 0 bottom, top, run 1 bottom, top) the membranes' mean
closest approach to the wall [um] and the wall shear rate [1/s].
"""
import pathlib

import h5py
import numpy as np

HERE = pathlib.Path(__file__).parent
CASES = {
    "seed cell, plain walls": HERE.parent / "wb20_seedcell_25" / "ensemble.h5",
    "seed cell, repulsion": HERE / "seed_rep" / "ensemble.h5",
    "reduced, plain walls": HERE.parents[2] / "2026-12-24" / "whole_blood" / "wb20_400ms_6runs"
    / "ensemble.h5",
    "reduced, repulsion": HERE / "reduced_rep" / "ensemble.h5",
    "seed cell, rep. 1 um": HERE / "seed_rep1" / "ensemble.h5",
    "reduced, rep. 1 um": HERE / "reduced_rep1" / "ensemble.h5",
}
WINDOWS = [(0, 0.6), (0, 5), (5, 10), (12.5, 25.1), (20, 25.1)]


def window(g, a, b):
    t = g["t"][:] * 1e3
    return (t >= a) & (t < b)


for a, b in WINDOWS:
    print(f"--- {a}-{b} ms")
    for name, path in CASES.items():
        if not path.exists():
            continue
        with h5py.File(path, "r") as f:
            lay, vel, gaps, shear = [], [], [], []
            for run in ("run_000", "run_001"):
                g = f["series/" + run]
                m = window(g, a, b)
                lay.append(0.5 * (g["cfl_membrane_bottom"][m].mean()
                                  + g["cfl_membrane_top"][m].mean()) * 1e6)
                vel.append(g["mean_velocity"][m].mean() * 1e3)
                for w in ("bottom", "top"):
                    gaps.append(np.nanmean(g["wall_gap_" + w][m]) * 1e6)
                    shear.append(np.nanmean(g["wall_shear_rate_" + w][m]))
        print(f"{name:24s} layer {np.mean(lay):.2f} um, velocity {np.mean(vel):.2f} mm/s, "
              f"gaps " + " ".join(f"{x:.2f}" for x in gaps) + " um, shear "
              + " ".join(f"{x:.0f}" for x in shear) + " 1/s")
