"""``ibframe bench fftns``: seconds per coupled IB step on an N x N periodic box with two tethered
walls (markers at h/2: 4N markers), full Navier-Stokes (advection on), cosine4 delta.

Peer anchor (REFERENCES.md, this machine): IB2d's Python version, 0.040 s per step at 256^2 with
512 markers and 0.196 s at 512^2 with 1024 markers.
"""
from __future__ import annotations

import math
import time

from ..base import Benchmark, Choice, Integer, LoadRecord, OptionError, Switch, Threads, options
from ..cases._common import CF2010_SHEAR_RATE, DENSITY, VISCOSITY

IB2D_SECONDS_PER_STEP = {256: 0.040, 512: 0.196}
IB2D_MARKERS = {256: 512, 512: 1024}

#: rows of fluid beyond each wall (the cosine4 kernel's support)
GAP = 4
#: the smallest box: two gaps of GAP rows and a channel of at least the delta's support (4 rows)
MIN_SIZE = 2 * GAP + 4


@options
class Options:
    size: Integer(ge=MIN_SIZE) = 256
    """Grid nodes N along each side of the periodic box (N x N), >= 12 (two wall gaps of 4 rows
    and a channel of at least the delta kernel's 4-row support), a product of primes <= 13.
    Default 256."""
    threads: Threads() = 0
    """Threads (FFTW and numba), 0 to this machine's cores; 0 (the default): automatic, the
    cores other processes leave free now."""
    steps: Integer(ge=1, none=True) = None
    """Coupled steps to time. Default: about 3 s of work."""
    advection: Switch() = True
    """Full Navier-Stokes (true, the default) or Stokes flow (false)."""
    grid: Choice("collocated", "mac") = "collocated"
    """The FFT solver's grid (``fftns.grid``): collocated (the default) or mac (staggered)."""


def check(o) -> None:
    """Refuse a size the FFT solver cannot plan (a prime factor above 13) or that would not fit
    in memory, naming --size (the scene's own checks, made without any work)."""
    from ibframe.errors import SceneError
    from solvers.fftns.fft import FAST_PRIMES, largest_prime_factor
    p = largest_prime_factor(o.size)
    if p > FAST_PRIMES[-1]:
        good = [n for n in range(o.size - 1, MIN_SIZE - 1, -1)
                if largest_prime_factor(n) <= FAST_PRIMES[-1]][:1]
        good += [n for n in range(o.size + 1, 2 * o.size + 2)
                 if largest_prime_factor(n) <= FAST_PRIMES[-1]][:1]
        raise OptionError(f"--size {o.size} has the prime factor {p}: the FFT solver plans only "
                          f"sizes whose prime factors are <= {FAST_PRIMES[-1]} (e.g. "
                          f"{' or '.join(str(n) for n in good)})")
    from ibframe.resources import physical_memory_bytes
    total = physical_memory_bytes()
    # the FFT solver's own estimate (solvers.fftns.solver: ~28 float64 values per node)
    per_node = 16 * 8 + 12 * 8
    if total and o.size ** 2 * per_node > 0.8 * total:
        raise OptionError(f"--size {o.size} needs about {o.size ** 2 * per_node / 2**30:.3g} GiB, "
                          f"more than 80% of this machine's {total / 2**30:.3g} GiB: --size "
                          f"must be <= {int(math.sqrt(0.8 * total / per_node))}")
    try:
        import ibframe
        ibframe.load_scene(bench_scene(o.size, 1, o.advection, o.grid))
    except SceneError as exc:
        raise OptionError(f"--size {o.size}: {exc}") from None


def bench_scene(size: int, threads: int, advection: bool = True, grid: str = "collocated") -> dict:
    """The benchmark's scene dict: size x size box with walls GAP rows inside its edges, on the
    FFT solver's ``grid``."""
    h, gap = 1e-6, GAP
    return {
        "name": f"bench_fftns_{size}", "solver": "fftns",
        "domain": {"length": f"{size * h!r} m", "width": f"{(size - 2 * gap) * h!r} m",
                   "h": f"{h!r} m"},
        "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
        "flow": {"drive": "wall_shear_rate", "wall_shear_rate": f"{CF2010_SHEAR_RATE:g} 1/s"},
        "time": {"dt": "1e-7 s", "duration": "1 s"},
        "fftns": {"advection": advection, "wall_gap": f"{gap * h!r} m", "grid": grid,
                  "tether_stiffness": "1e10 N/m^3"},
        "machine": {"threads": int(threads)},
    }


def bench_fftns(size: int = 256, threads: int = 0, steps: "int | None" = None,
                advection: bool = True, grid: str = "collocated") -> dict:
    """Seconds per coupled step (module docstring). threads: 0 = automatic (the cores other
    processes leave free now, :func:`ibframe.threads.auto_threads`); the counts used are in
    the result. The other processes' load just before and during the timed steps is in
    ``load``, ``trusted`` and (when not trusted) ``warning``."""
    import numba

    import ibframe
    from ibframe.simulation import build
    from ibframe.threads import auto_threads

    n_threads = auto_threads(int(threads))
    scene = ibframe.load_scene(bench_scene(size, n_threads, advection, grid))
    sim = build(scene)
    out_threads = {"fftw_threads": sim.solver.config.threads,
                   "numba_threads": int(numba.get_num_threads())}
    assert sim.solver.ib_grid.ny == size and sim.solver.ib_grid.nx == size
    n_markers = sim.structures.n_markers
    # timed loops step the model directly: a benchmark times steps, not a run's callbacks
    sim.model.step(10)  # warm up (compilation, FFTW wisdom)
    if steps is None:
        t0 = time.perf_counter()
        sim.model.step(10)
        per = (time.perf_counter() - t0) / 10
        steps = max(20, int(3.0 / max(per, 1e-6)))
    # time the whole coupled step, then its parts on the same state
    record = LoadRecord()        # other processes' load just before the timed steps ...
    record.start()               # ... and during them
    t0 = time.perf_counter()
    sim.model.step(steps)
    total = (time.perf_counter() - t0) / steps
    X = sim.structures.X
    k = max(5, steps // 4)
    t0 = time.perf_counter()
    for _ in range(k):
        F = sim.structures.forces(X, sim.solver.t)
    t_force = (time.perf_counter() - t0) / k
    t0 = time.perf_counter()
    for _ in range(k):
        f = sim.coupling.spread(X, F)
    t_spread = (time.perf_counter() - t0) / k
    t0 = time.perf_counter()
    for _ in range(k):
        sim.solver.step(f)
    t_fluid = (time.perf_counter() - t0) / k
    t0 = time.perf_counter()
    for _ in range(k):
        sim.coupling.interpolate(sim.solver.velocity(), X)
    t_interp = (time.perf_counter() - t0) / k
    record.stop()
    out = {
        "solver": "fftns", "size": size, "markers": n_markers, "threads": int(n_threads),
        "threads_requested": int(threads),
        **out_threads,
        "fft_backend": sim.solver.fft.backend, "advection": advection, "grid": grid,
        "steps": steps,
        "seconds_per_step": total,
        "split_seconds": {"fluid": t_fluid, "forces": t_force, "spread": t_spread,
                          "interpolate": t_interp},
        "fluid_fraction": t_fluid / total,
        **record.fields(),
    }
    if size in IB2D_SECONDS_PER_STEP:
        out["ib2d_seconds_per_step"] = IB2D_SECONDS_PER_STEP[size]
        out["ib2d_markers"] = IB2D_MARKERS[size]
        out["speedup_vs_ib2d"] = IB2D_SECONDS_PER_STEP[size] / total
    return out


def run(o: Options) -> dict:
    """``ibframe bench fftns``: seconds per coupled step on a size x size box with walls."""
    return bench_fftns(o.size, threads=o.threads, steps=o.steps, advection=o.advection,
                       grid=o.grid)


BENCHMARK = Benchmark("fftns", "seconds per coupled IB step of the FFT Navier-Stokes solver on "
                      "an N x N box with two tethered walls", Options, run, check)
