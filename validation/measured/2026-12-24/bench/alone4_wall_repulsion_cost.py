"""Cost of the walls' repulsion per force evaluation: membrane forces with and without it, on
the 40 % quick scene (11,499 markers) and the fine one (22,840), 1 and 2 threads."""
import time, sys, numpy as np, numba
from ibframe import load_scene
from ibframe.model import Model
for name in ("whole_blood_40_quick", "whole_blood_40_fine"):
    s = load_scene(f"/work/main/examples/{name}.toml", overrides=['ib.wall_repulsion_range="0.5 um"', 'time.duration="0.01 ms"'])
    m = Model(s)
    c = m.cells
    X = m.structures.X[:c.n_markers].copy()
    out = np.empty_like(X)
    rep = c.wall_repulsion
    for th in (1, 2):
        numba.set_num_threads(th)
        res = {}
        for on in (False, True, False, True):
            c.wall_repulsion = rep if on else None
            for _ in range(50): c.forces(X, out=out)
            best = []
            for r in range(7):
                t = time.perf_counter()
                for _ in range(200): c.forces(X, out=out)
                best.append((time.perf_counter() - t) / 200)
            res.setdefault(on, []).append(min(best) * 1e6)
        print(f"{name} markers {c.n_markers} threads {th}: forces {res[False]} us, with repulsion {res[True]} us")
