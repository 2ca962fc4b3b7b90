"""``ibframe bench coupled``: one coupled IB step of the 40 % whole blood of Crowl & Fogelson 2010.

350 x 700 lattice (50 x 100 um channel, h = 1/7 um), 140 red cells laid on a 10 x 14 lattice
(the paper's Table I membranes, markers at h/2: ~38,600 markers), dt = 2e-8 s, the paper's IB
scheme. Reported (seconds):

* ``seconds_per_step`` and ``split_seconds``: real steps, each phase timed where it runs in the
  step (so with the caches the previous phase left: the LBM step evicts the IB arrays): delta
  stencils (computed once per step, shared by spreading and interpolation), membrane forces,
  spreading, the fluid step with the IB force, interpolation, the marker move. The median over
  blocks of steps (the machine is noisy).
* ``isolated_seconds``: each part alone, repeated on the same state (warm caches), the same
  statistic (median over blocks).
* ``floor_seconds``: the bare memory traffic of spreading and interpolation at these markers'
  stencils, weights held at 1/4 (no weights loaded, no stencil, no forces, no race protection;
  :func:`validation.bench._kernels.probe_scatter4`), and the clearing of the force grid: what no
  spreading / interpolation with this grid layout can undercut. ``floor_over_fluid_step`` compares
  it with the isolated fluid step. ``ib_over_floor``: the in-step IB work over that floor.
* ``floor_all_seconds``: that floor plus the bare traffic of the per-marker arrays of the forces
  (read X and three constants, write F) and of the stencils (read X, write the weights and first
  indices) (:func:`validation.bench._kernels.probe_stream_forces`, ``probe_stream_stencil``):
  the memory floor of every IB phase (``ib_over_floor_all``); what it leaves of the forces and
  stencils is arithmetic.
* ``forces_arithmetic``: the membrane forces' own arithmetic, which memory traffic does not
  bound: the force kernel on the first cells that hold at most 4096 markers (their arrays, about
  140 bytes per marker, then stay in a 1 MB L2 cache; enough markers that the kernel's launch is
  a small part of the call), one thread, per marker (``ns_per_marker_in_cache``; beside it the
  same on all the cells, ``ns_per_marker_all``: equal when the kernel is bound by its arithmetic,
  not by memory), and scaled to all the membranes' markers over the threads with perfect scaling
  (``seconds``: a lower bound). ``floor_roofline_seconds``: ``floor_all_seconds`` with the
  forces' stream replaced by ``forces``, the larger of it and that arithmetic (each phase's floor
  the larger of its memory traffic and, where measured, its arithmetic);
  ``ib_over_floor_roofline``.
"""
from __future__ import annotations

import statistics
import time
from collections import defaultdict

import numpy as np

from ..base import Benchmark, Choice, Integer, LoadRecord, OptionError, SolverName, Threads, \
    options
from ..cases._common import CF2010_H, CF2010_SHEAR_RATE, DENSITY, VISCOSITY

PHASES = ("stencil", "forces", "spread", "fluid", "interpolate", "advance")
IB_PHASES = ("stencil", "forces", "spread", "interpolate", "advance")


@options
class Options:
    fluid: SolverName() = "lbm"
    """Fluid solver of the coupled step (a registered one: lbm, fftns). Default lbm."""
    threads: Threads() = 0
    """Threads, 0 to this machine's cores; 0 (the default): automatic, the cores other
    processes leave free now."""
    steps: Integer(ge=1, none=True) = None
    """Steps per timed block. Default: about 0.5 s of work per block."""
    blocks: Integer(ge=1) = 5
    """Timed blocks; the report is the median over them. Default 5."""
    precision: Choice("float64", "float32") = "float64"
    """The LBM's storage precision (``lbm.precision``), which is also that of the IB force and
    velocity grids (spreading and interpolation still add in float64). Default float64."""


def bench_scene(solver: str = "lbm", threads: int = 0, precision: str = "float64") -> dict:
    cells = []
    for i in range(10):
        for j in range(14):
            cells.append({"kind": "rbc", "center": [f"{5.0 + 10.0 * i} um", f"{2.9 + 3.4 * j} um"]})
    return {"name": "bench_coupled", "solver": solver,
            "domain": {"length": "100 um", "width": "50 um", "h": f"{CF2010_H!r} m"},
            "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
            "flow": {"drive": "wall_shear_rate", "wall_shear_rate": f"{CF2010_SHEAR_RATE:g} 1/s"},
            "time": {"dt": "2e-8 s", "duration": "1 s"},
            "machine": {"threads": threads}, "cells": cells,
            **({"lbm": {"precision": precision}} if solver == "lbm" else {})}


def _timeit(fn, k):
    t0 = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - t0) / k


def _median_time(fn, k, blocks=5):
    """Median of ``blocks`` means over k calls each (the statistic of the in-step split)."""
    fn()
    return statistics.median(_timeit(fn, k) for _ in range(blocks))


def _forces_in_cache(cells, nthreads: int, k: int, budget: int = 4096) -> dict:
    """``forces_arithmetic`` of the report (module docstring): the force kernel of the membrane
    set ``cells`` on a set of its first cells (at least one, at most ``budget`` markers unless
    one cell has more), one thread, against the same on all its cells, and the in-cache time
    scaled to all its markers over ``nthreads``."""
    import numba

    m = 1
    while m < len(cells.cells) and cells.offsets[m + 1] <= budget:
        m += 1
    sub = type(cells)(cells.cells[:m], cells.Lx)
    Xs, X = sub.initial_positions(), cells.initial_positions()
    out_s, out = np.empty_like(Xs), np.empty_like(X)
    n_sub, n = sub.n_markers, cells.n_markers
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        t_sub = _median_time(lambda: sub.forces(Xs, out=out_s), max(20, k * n // n_sub))
        t_all = _median_time(lambda: cells.forces(X, out=out), max(5, k))
    finally:
        numba.set_num_threads(before)
    return {"markers_in_cache": n_sub, "ns_per_marker_in_cache": t_sub / n_sub * 1e9,
            "ns_per_marker_all": t_all / n * 1e9, "seconds": t_sub * n / n_sub / nthreads}


class _PhaseClock:
    """The scheme's ``timer``: adds the time since the previous tick to the named phase."""

    def __init__(self):
        self.acc = defaultdict(float)
        self.t = time.perf_counter()

    def start(self):
        self.t = time.perf_counter()

    def __call__(self, phase):
        now = time.perf_counter()
        self.acc[phase] += now - self.t
        self.t = now


def bench_coupled(solver: str = "lbm", threads: int = 0, steps: "int | None" = None,
                  blocks: int = 5, precision: str = "float64") -> dict:
    """Time the coupled step (module docstring); ``steps`` per block (default: ~0.5 s each).
    threads: 0 = automatic (the cores other processes leave free now,
    :func:`ibframe.threads.auto_threads`); the count used is in the result. The other
    processes' load just before and during the timed part (the blocks, the isolated parts and
    the floor) is in ``load``, ``trusted`` and (when not trusted) ``warning``."""
    import warnings

    import numba

    from ibframe.errors import IbframeWarning
    from ibframe.scene import load_scene
    from ibframe.simulation import build
    from ibframe.threads import auto_threads

    from . import _kernels

    used = auto_threads(int(threads))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)  # reported in the result instead
        sim = build(load_scene(bench_scene(solver, used, precision)))
    S, C, st, scheme = sim.solver, sim.coupling, sim.structures, sim.scheme
    X0 = st.X.copy()
    clock = _PhaseClock()

    def step():
        # the paper's membranes are unstable at the paper's dt with the explicit step (see the
        # stiff-membrane study), so the markers are put back before each step: the cost is the
        # same (the reset itself is not timed)
        st.X[...] = X0
        clock.start()
        scheme.step(S, C, st)   # the bare scheme: its phases are timed through scheme.timer

    scheme.timer = clock
    try:
        for _ in range(5):
            step()
        if steps is None:
            steps = max(10, int(0.5 / max(_timeit(step, 3), 1e-6)))
        record = LoadRecord()    # other processes' load just before the timed part ...
        record.start()           # ... and during it
        per_block = []
        for _ in range(max(1, blocks)):
            clock.acc.clear()
            for _ in range(steps):
                step()
            per_block.append({p: clock.acc[p] / steps for p in PHASES})
    finally:
        scheme.timer = None
    split = {p: statistics.median(b[p] for b in per_block) for p in PHASES}
    totals = [sum(b.values()) for b in per_block]
    total = statistics.median(totals)

    # each part alone, warm
    st.X[...] = X0
    X = st.X
    k = max(5, steps // 2)
    F = st.forces(X, S.t)
    iso = {"forces": _median_time(lambda: st.forces(X, S.t), k)}
    sten = C.stencil(X)
    iso["stencil"] = _median_time(lambda: C.stencil(X), k)
    f = C.spread(X, F, stencil=sten)
    iso["spread"] = _median_time(lambda: C.spread(X, F, stencil=sten), k)
    f = f.copy()
    iso["fluid"] = _median_time(lambda: S.step(f, want_velocity=True), k)
    u = S.velocity()
    iso["interpolate"] = _median_time(lambda: C.interpolate(u, X, stencil=sten), k)
    U = C.interpolate(u, X, stencil=sten)
    Xs = X.copy()
    iso["advance"] = _median_time(lambda: C.advance(Xs, U, S.dt, out=Xs), k)
    iso["fluid_without_ib"] = _median_time(lambda: S.step(None, want_velocity=False), k)

    # the floor: bare memory traffic at the same stencils
    g = S.ib_grid
    nthreads = int(numba.get_num_threads())
    # (a staggered grid spreads and gathers once per face grid: twice one grid's traffic)
    faces = (sten.x, sten.y) if hasattr(sten, "x") else (sten,)
    buf = np.zeros_like(f)
    Ub = np.empty_like(F)
    floor = {"spread_bare": 0.0, "interpolate_bare": 0.0}
    for one in faces:
        P = _kernels.fast_offsets(one.I, C.delta.support, g.nx, g.ny)
        floor["spread_bare"] += _median_time(
            lambda: _kernels.probe_scatter4(P, F, buf, nthreads), k)
        floor["interpolate_bare"] += _median_time(lambda: _kernels.probe_gather4(P, u, Ub), k)
    floor["clear"] = _median_time(lambda: _kernels.probe_clear(buf), k)
    n, support = st.n_markers, C.delta.support
    A, Fs = np.zeros((3, n)), np.empty((n, 2))
    Ws = np.empty((2 * support + 2, n))
    stream = {"forces_stream": _median_time(
                  lambda: _kernels.probe_stream_forces(X, A[0], A[1], A[2], Fs), k),
              "stencil_stream": len(faces) * _median_time(
                  lambda: _kernels.probe_stream_stencil(X, Ws), k)}
    arith = _forces_in_cache(sim.cells, nthreads, k)
    record.stop()
    roof = {**floor, "forces": max(stream["forces_stream"], arith["seconds"]),
            "stencil_stream": stream["stencil_stream"]}
    ib = sum(split[p] for p in IB_PHASES)
    return {"case": "coupled", "solver": solver, "precision": str(f.dtype),
            "grid": [g.nx, g.interior.stop - g.interior.start],
            "cells": len(sim.scene.cells), "markers": st.n_markers,
            "threads": nthreads, "threads_requested": int(threads), "steps": steps,
            "blocks": len(per_block),
            "seconds_per_step": total,
            "seconds_per_step_blocks": totals,
            "split_seconds": split,
            "fluid_fraction": split["fluid"] / total,
            "ib_seconds": ib, "ib_over_fluid_step": ib / split["fluid"],
            "target_ib_over_fluid_step": 0.5,
            "isolated_seconds": iso,
            "isolated_ib_over_fluid_step": sum(iso[p] for p in IB_PHASES) / iso["fluid"],
            "floor_seconds": floor,
            "floor_over_fluid_step": sum(floor.values()) / iso["fluid"],
            "ib_over_floor": ib / sum(floor.values()),
            "floor_all_seconds": {**floor, **stream},
            "ib_over_floor_all": ib / (sum(floor.values()) + sum(stream.values())),
            "forces_arithmetic": arith,
            "floor_roofline_seconds": roof,
            "ib_over_floor_roofline": ib / sum(roof.values()),
            "warnings": sim.warnings, **record.fields()}


def run(o: Options) -> dict:
    """``ibframe bench coupled``: the coupled whole-blood step (module docstring)."""
    return bench_coupled(solver=o.fluid, threads=o.threads, steps=o.steps, blocks=o.blocks,
                         precision=o.precision)


def check(o: Options) -> None:
    """Refuse a precision the fluid solver has no option for, before any work."""
    if o.precision != "float64" and o.fluid != "lbm":
        raise OptionError(f"--precision {o.precision}: only the LBM has a storage precision "
                          f"(--fluid lbm); the {o.fluid} solver runs in float64")


BENCHMARK = Benchmark("coupled", "one coupled IB step of Crowl & Fogelson's 40 % whole blood "
                      "(140 RBCs, 350 x 700 lattice), phase by phase", Options, run, check)
