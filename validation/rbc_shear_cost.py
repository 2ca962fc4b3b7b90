"""What one red cell in simple shear costs at the seed's Fig. 5 resolution, before issue 13's
case exists: the explicit-IB dt limit of the seed's Table I cell at h = 0.2 um (40 points along
its 8 um axis), the wall time per step on each solver, and the hours 100 ms of shear (a few
tank-treading periods at 1200 1/s) would take at 0.9 of that limit.

    python validation/rbc_shear_cost.py

Walls at +-24 mm/s, 40 um apart (1200 1/s); boxes 40 and 80 um long; run it alone.
"""
import time

import ibframe
from ibframe.scene import load_scene


def main():
    for solver in ("lbm", "fftns"):
        for L in (40, 80):
            raw = {"name": "rbc_cost", "solver": solver,
                   "domain": {"length": f"{L} um", "width": "40 um", "h": "0.2 um"},
                   "fluid": {"viscosity": "1.2 cP"},
                   "flow": {"drive": "couette", "top_wall_velocity": "24 mm/s",
                            "bottom_wall_velocity": "-24 mm/s"},
                   "time": {"dt": "2e-9 s", "duration": "1e-3 s"},
                   "cells": [{"kind": "rbc", "center": [f"{L / 2} um", "20 um"]}]}
            if solver == "fftns":
                raw["fftns"] = {"wall_gap": "4 um"}
            sim = ibframe.build(load_scene(raw))
            limit, body = sim.membrane_dt_limit()
            sim.model.step(200)
            n = 2000
            t0 = time.perf_counter()
            sim.model.step(n)
            per = (time.perf_counter() - t0) / n
            steps = 0.1 / (0.9 * limit)
            print(f"{solver} {L} x 40 um, h = 0.2 um: explicit dt limit {limit:.3g} s ({body}); "
                  f"{per * 1e3:.3f} ms per step on {sim.threads} thread(s); 100 ms = "
                  f"{steps:.3g} steps = {steps * per / 3600:.2f} h", flush=True)


if __name__ == "__main__":
    main()
