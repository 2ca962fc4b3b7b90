"""Does the 40 % suspension on the quick grid (h = 0.5 um) jam because its cells sit inside the
delta kernel's 2h reach of the ghost rows? The quick grid's seeds 1, 2 with plain walls, with the
walls' repulsion at 0.5 um (= h) and at 1 um (= 2h, past the kernel's reach), against the same
seeds on h = 1/3 um and h = 1/4 um (the fine preset, whose 0.5 um range is already 2h).

    python compare_range.py

Reads this folder's ``ensemble.h5`` (1 um, to 100 ms) and, under ``validation/measured``,
``2026-12-24/whole_blood/wb40_lbm/blood.h5`` (plain walls), ``2026-12-24/whole_blood/wb40_rep/
ensemble.h5`` (0.5 um), ``2026-12-25/whole_blood/wb40_medium/blood.h5`` (h = 1/3 um) and
``2026-12-24/whole_blood/wb40_fine_400/ensemble.h5`` (h = 1/4 um); runs of seeds 1, 2 only.
Prints per window of simulated time: the layer by membranes [um] (mean of both walls, per run and
their mean), the mean velocity [mm/s], the wall shear rate [1/s] (mean of four run-walls) and the
membranes' mean closest approach to a wall [um] (mean of four run-walls).
"""
import pathlib

import h5py
import numpy as np

HERE = pathlib.Path(__file__).parent
M = HERE.parents[2]
CASES = {
    "quick, plain walls": M / "2026-12-24/whole_blood/wb40_lbm/blood.h5",
    "quick, range 0.5 um": M / "2026-12-24/whole_blood/wb40_rep/ensemble.h5",
    "quick, range 1 um": HERE / "ensemble.h5",
    "h = 1/3 um, 0.5 um": M / "2026-12-25/whole_blood/wb40_medium/blood.h5",
    "fine h = 1/4, 0.5 um": M / "2026-12-24/whole_blood/wb40_fine_400/ensemble.h5",
}
WINDOWS = [(0, 25), (25, 50), (50, 75), (75, 100.1)]


def runs(f):
    """The series groups of seeds 1 and 2."""
    return [g for g in f["series"].values() if int(g.attrs["seed"]) in (1, 2)]


for a, b in WINDOWS:
    print(f"--- {a}-{b:g} ms")
    for name, path in CASES.items():
        if not path.exists():
            continue
        with h5py.File(path, "r") as f:
            lay, vel, shear, gap = [], [], [], []
            for g in runs(f):
                t = g["t"][:] * 1e3
                m = (t >= a) & (t < b)
                if not m.any():
                    continue
                lay.append(0.5 * (g["cfl_membrane_bottom"][m].mean()
                                  + g["cfl_membrane_top"][m].mean()) * 1e6)
                vel.append(g["mean_velocity"][m].mean() * 1e3)
                for w in ("bottom", "top"):
                    shear.append(np.nanmean(g["wall_shear_rate_" + w][m]))
                    gap.append(np.nanmean(g["wall_gap_" + w][m]) * 1e6)
        if lay:
            print(f"{name:22s} layer {np.mean(lay):.2f} um (" + ", ".join(f"{x:.2f}" for x in lay)
                  + f"), velocity {np.mean(vel):.2f} mm/s, shear {np.mean(shear):.0f} 1/s, "
                  f"closest approach {np.mean(gap):.2f} um")
