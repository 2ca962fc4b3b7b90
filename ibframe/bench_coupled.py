"""``ibframe bench coupled``: one coupled IB step of the seed's 40 % whole-blood size.

350 x 700 lattice (50 x 100 um channel, h = 1/7 um), 140 red cells laid on a 10 x 14 lattice
(the seed's Table I membranes, markers at h/2: ~38,600 markers), dt = 2e-8 s, the seed's IB
scheme. Times the whole step and its parts on the same state: membrane forces, the delta
stencils (computed once per step, shared by spreading and interpolation), spreading,
interpolation, and the fluid step (with the IB force; and without, for reference).
"""
from __future__ import annotations

import time

import numpy as np


def bench_scene(solver: str = "lbm", threads: int = 0) -> dict:
    cells = []
    for i in range(10):
        for j in range(14):
            cells.append({"kind": "rbc", "center": [f"{5.0 + 10.0 * i} um", f"{2.9 + 3.4 * j} um"]})
    return {"name": "bench_coupled", "solver": solver,
            "domain": {"length": "100 um", "width": "50 um", "h": f"{1e-6 / 7!r} m"},
            "fluid": {"viscosity": "1.2 cP", "density": "1 g/cm^3"},
            "flow": {"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s"},
            "time": {"dt": "2e-8 s", "duration": "1 s"},
            "machine": {"threads": threads}, "cells": cells}


def _timeit(fn, k):
    t0 = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - t0) / k


def bench_coupled(solver: str = "lbm", threads: int = 0, steps: "int | None" = None) -> dict:
    import numba

    from .scene import load_scene
    from .simulation import build

    import warnings

    from .errors import IbframeWarning
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)  # reported in the result instead
        sim = build(load_scene(bench_scene(solver, threads)))
    S, C = sim.solver, sim.coupling
    st = sim.structures
    X0 = st.X.copy()

    def step():
        # the seed's membranes are unstable at the seed's dt with the explicit step (see the
        # stiff-membrane study), so the markers are put back each step: the cost is the same
        st.X[...] = X0
        sim.scheme.step(S, C, st)

    for _ in range(5):
        step()
    if steps is None:
        steps = max(10, int(2.0 / max(_timeit(step, 3), 1e-6)))
    total = _timeit(step, steps)
    t_reset = _timeit(lambda: st.X.__setitem__(Ellipsis, X0), steps)
    total -= t_reset
    st.X[...] = X0
    X = st.X
    k = max(5, steps // 2)
    F = st.forces(X, S.t)
    t_force = _timeit(lambda: st.forces(X, S.t), k)
    sten = C.stencil(X)
    t_stencil = _timeit(lambda: C.stencil(X), k)
    f = C.spread(X, F, stencil=sten)
    t_spread = _timeit(lambda: C.spread(X, F, stencil=sten), k)
    f = f.copy()
    t_fluid = _timeit(lambda: S.step(f, want_velocity=True), k)
    u = S.velocity()
    t_interp = _timeit(lambda: C.interpolate(u, X, stencil=sten), k)
    t_fluid_only = _timeit(lambda: S.step(None, want_velocity=False), k)
    ib = t_force + t_stencil + t_spread + t_interp
    g = S.ib_grid
    return {"case": "coupled", "solver": solver, "grid": [g.nx, g.ny - 2 * g.pad],
            "cells": len(sim.scene.cells), "markers": st.n_markers,
            "threads": int(numba.get_num_threads()), "steps": steps,
            "seconds_per_step": total,
            "split_seconds": {"fluid_step_with_force": t_fluid, "forces": t_force,
                              "stencil": t_stencil, "spread": t_spread,
                              "interpolate": t_interp, "fluid_step_without_ib": t_fluid_only},
            "fluid_fraction": t_fluid / total,
            "ib_seconds": ib, "ib_over_fluid_step": ib / t_fluid,
            "target_ib_over_fluid_step": 0.5, "warnings": sim.warnings}
