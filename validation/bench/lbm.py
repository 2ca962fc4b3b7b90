"""Benchmark of the fused AA lattice Boltzmann kernels, with a bandwidth roofline measured in the
same call.

Case: size x size D2Q9 channel, walls at the bottom and top (halfway bounce-back, at rest), x
periodic, uniform body force gx = 1e-6, BGK tau = 0.8, rest equilibrium start; the even and odd
AA kernels alternate (``solvers.lbm._kernels``).

Modes
  * main (``mlups``): has_force = int(with_force), write_macro = 0 -- the benchmark mode of the
    kernels (with_force=False: the uniform body force only, no force field read);
  * coupled (``mlups_coupled_mode``): has_force = 1 and write_macro = 1, i.e. what an IB-coupled
    run does every step (reads the force field, writes rho and v).

Bytes per node (accounting of shared/tools/stream_bw.py): the in-place AA pattern reads and
writes the 9 populations of a node, 144 B (float64) / 72 B (float32), no write-allocate traffic
since every written line was just read. Coupled mode adds the force read (2 values) and the rho,
vx, vy stores with their write-allocate reads (6 values): 208 B / 104 B.

Rooflines, measured interleaved with the kernel timings (the machine is shared and its memory
bandwidth drifts by 2x and more from minute to minute, so only same-call ratios are meaningful):
  * ``roofline_mlups``: STREAM triad a = b + s c with write-allocate (32 B per element moved),
    numba prange, three float64 arrays whose total size equals the population array (same
    cache regime as the kernel: at 1024^2 float64 the 75 MB array is partly resident in the
    large shared L3 of this machine), divided by ``bytes_per_node``;
  * ``roofline_inplace_mlups``: in-place stream a = s a over one array the size of f (the
    access pattern of the AA kernels: read and write back the same lines);
  * ``roofline_dram_mlups``: the triad on 3 x 256 MiB arrays (the DRAM figure, as in
    stream_bw.py and shared/REFERENCES.md).
Fractions are mlups / roofline (best over rounds for both). A fraction above 1 is possible
(the triad is not the fastest stream pattern the memory system supports; see the in-place one).

Reproduce: ``ibframe bench lbm --size 1024`` (or ``python -m validation.bench.lbm 1024``: both
precisions).
"""
import os
import time

import numpy as np
import numba as nb
from numba import prange

from solvers.lbm import _kernels as K

from ..base import (Benchmark, Choice, Integer, LoadRecord, OptionError, Switch, Threads,
                    options)


@options
class Options:
    size: Integer(ge=3) = 1024
    """Lattice nodes N along each side (N x N), >= 3 (a row at each wall and one between), as
    many as fit in 80 % of this machine's memory. Default 1024."""
    precision: Choice("float64", "float32") = "float64"
    """Storage precision of the populations: float64 or float32. Default float64."""
    threads: Threads() = 0
    """Threads, 0 to this machine's cores; 0 (the default): automatic, the cores other
    processes leave free now."""
    steps: Integer(ge=1, none=True) = None
    """Time steps per timed round. Default: about 0.35 s of work per round."""
    with_force: Switch() = False
    """Main mode reads a force field (true) or only the uniform body force (false, the
    default)."""

_ROUNDS = 5
_ROUND_SECONDS = 0.35
_DRAM_BYTES_PER_ARRAY = 256 * 2 ** 20


def bench_bytes(size: int, precision: str) -> int:
    """Memory [bytes] the benchmark allocates at this size: the populations (9 per node, padded
    rows), the bandwidth arrays of the same footprint (triad: 3 arrays, in-place: 1), the
    force, velocity and density fields, and the DRAM triad's 3 x 256 MiB."""
    item = np.dtype(precision).itemsize
    f = 9 * size * K.padded_nx(size) * item
    fields = (2 * 2 * (size + 4) * size + size * size) * item
    return 3 * f + fields + 3 * _DRAM_BYTES_PER_ARRAY


def check(o) -> None:
    """Refuse a size whose arrays would not fit in 80 % of this machine's memory."""
    from ibframe.resources import physical_memory_bytes
    total = physical_memory_bytes()
    need = bench_bytes(o.size, o.precision)
    if total and need > 0.8 * total:
        lo, hi = 3, o.size
        while hi - lo > 1:
            mid = (lo + hi) // 2
            lo, hi = (mid, hi) if bench_bytes(mid, o.precision) <= 0.8 * total else (lo, mid)
        raise OptionError(f"--size {o.size} needs about {need / 2**30:.3g} GiB ({o.precision} "
                          f"populations, bandwidth arrays of the same size and 0.75 GiB for the "
                          f"DRAM triad), more than 80% of this machine's {total / 2**30:.3g} "
                          f"GiB: --size must be <= {lo} with --precision {o.precision}")


@nb.njit(parallel=True, fastmath=True, cache=True)
def _triad(a, b, c, s):
    for i in prange(a.size):
        a[i] = b[i] + s * c[i]


@nb.njit(parallel=True, fastmath=True, cache=True)
def _inplace(a, s):
    for i in prange(a.size):
        a[i] = s * a[i]


def _timed(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


class _Lattice:
    """Population array plus the argument tuples of the two modes."""

    def __init__(self, size, dtype, with_force):
        n = size
        self.n = n
        self.nxp = K.padded_nx(n)
        self.f = np.zeros((9, n, self.nxp), dtype=dtype)
        self.f[:, :, :n] = K.W.astype(dtype)[:, None, None]
        goff = 2
        rng = np.random.default_rng(1)
        force = (1e-7 * rng.standard_normal((2, n + 2 * goff, n))).astype(dtype)
        rho = np.ones((n, n), dtype=dtype)
        vel = np.zeros((2, n + 2 * goff, n), dtype=dtype)
        d2 = np.zeros((2, 1, 1), dtype=dtype)
        d1 = np.zeros((1, 1), dtype=dtype)
        om = 1.0 / 0.8
        common = (1e-6, 0.0, om, om, 1, 0.0, 0.0)
        hf = 1 if with_force else 0
        self.args_main = (force if hf else d2, hf) + common + (d1, d2, 0, n, goff, 1.0, 1.0)
        self.args_coupled = (force, 1) + common + (rho, vel, 1, n, goff, 1.0, 1.0)
        self.parity = 0

    def run(self, steps, args):
        f = self.f
        for _ in range(steps):
            if self.parity == 0:
                K.aa_even(f, *args)
            else:
                K.aa_odd(f, *args)
            self.parity ^= 1


def bench_kernel(size: int, precision: str = "float64", threads: int = 0,
                 steps: "int | None" = None, with_force: bool = False) -> dict:
    """MLUPS of the AA kernels on a size x size channel (module docstring), with rooflines.

    threads: 0 = automatic (the cores other processes leave free now,
    :func:`ibframe.threads.auto_threads`), else clipped to the cores; ``threads`` in the result
    is the count used. steps: steps per timed round (default: about 0.35 s of work per round);
    ``_ROUNDS`` rounds per mode, interleaved with the bandwidth measurements; ``mlups`` and
    ``seconds`` are from the best round, ``mlups_median`` the median round. The other
    processes' load just before and during the timed rounds is in ``load``, ``trusted`` and
    (when not trusted) ``warning`` (:class:`validation.base.LoadRecord`). Takes ~10 s at
    1024^2 (plus a one-time compilation of the kernels, cached on disk).
    """
    from ibframe.threads import auto_threads
    dtype = np.dtype(precision)
    if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError("precision must be 'float32' or 'float64'")
    size = int(size)
    if size < 3:
        raise ValueError("size must be >= 3")
    old_threads = nb.get_num_threads()
    nthr = auto_threads(int(threads))
    nb.set_num_threads(nthr)
    try:
        out = _bench(size, dtype, nthr, steps, with_force)
        out["threads_requested"] = int(threads)
        return out
    finally:
        nb.set_num_threads(old_threads)


def _bench(size, dtype, nthr, steps, with_force):
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lat = _Lattice(size, dtype, with_force)
    nodes = size * size
    # compile / warm up both kernels in both modes (an even number of steps each)
    lat.run(2, lat.args_main)
    lat.run(2, lat.args_coupled)
    if steps is None:     # calibrate: steps for about _ROUND_SECONDS per round
        n_cal, t0 = 0, time.perf_counter()
        while n_cal < 4 or time.perf_counter() - t0 < 0.1:
            lat.run(2, lat.args_main)
            n_cal += 2
        t = (time.perf_counter() - t0) / n_cal
        steps = int(min(4000, max(2, _ROUND_SECONDS / max(t, 1e-9))))
        steps += steps % 2
    steps = int(steps)
    if steps < 1:
        raise ValueError("steps must be >= 1")

    # bandwidth arrays: footprint-matched (same total bytes as f) and DRAM-sized
    fbytes = lat.f.nbytes
    n3 = max(1, fbytes // (3 * 8))
    ta, tb, tc = np.zeros(n3), np.ones(n3), np.ones(n3)
    ia = np.ones(max(1, fbytes // 8))
    nd = _DRAM_BYTES_PER_ARRAY // 8
    da, db, dc = np.zeros(nd), np.ones(nd), np.ones(nd)
    _triad(ta, tb, tc, 1.0)
    _inplace(ia, 1.0)
    _triad(da, db, dc, 1.0)

    t_main, t_coup, t_tri, t_inp, t_dram = [], [], [], [], []
    record = LoadRecord()        # other processes' load just before the timed rounds ...
    record.start()               # ... and during them
    for _ in range(_ROUNDS):
        t_main.append(_timed(lambda: lat.run(steps, lat.args_main)))
        t_tri.append(min(_timed(lambda: _triad(ta, tb, tc, 1.0)) for _ in range(3)))
        t_coup.append(_timed(lambda: lat.run(steps, lat.args_coupled)))
        t_inp.append(min(_timed(lambda: _inplace(ia, 1.0)) for _ in range(3)))
        t_dram.append(min(_timed(lambda: _triad(da, db, dc, 1.0)) for _ in range(2)))
    record.stop()
    del da, db, dc, ta, tb, tc, ia

    item = dtype.itemsize
    bpn = 18 * item
    bpn_coupled = bpn + 2 * item + 6 * item
    bw_triad = 32.0 * n3 / min(t_tri) / 1e9
    bw_inplace = 16.0 * (fbytes // 8) / min(t_inp) / 1e9
    bw_dram = 32.0 * nd / min(t_dram) / 1e9
    sec = min(t_main)
    mlups = nodes * steps / sec / 1e6
    mlups_med = nodes * steps / float(np.median(t_main)) / 1e6
    mlups_c = nodes * steps / min(t_coup) / 1e6
    mlups_c_med = nodes * steps / float(np.median(t_coup)) / 1e6
    roof = bw_triad * 1e3 / bpn
    roof_inp = bw_inplace * 1e3 / bpn
    roof_dram = bw_dram * 1e3 / bpn
    return {
        "mlups": mlups,
        "precision": dtype.name,
        "threads": nthr,
        "size": size,
        "steps": steps,
        "seconds": sec,
        "roofline_mlups": roof,
        "bytes_per_node": bpn,
        "fraction_of_roofline": mlups / roof,
        "mlups_median": mlups_med,
        "with_force": bool(with_force),
        "mlups_coupled_mode": mlups_c,
        "mlups_coupled_mode_median": mlups_c_med,
        "bytes_per_node_coupled_mode": bpn_coupled,
        "fraction_of_roofline_coupled_mode": mlups_c / (bw_triad * 1e3 / bpn_coupled),
        "bandwidth_triad_gbs": bw_triad,
        "bandwidth_inplace_gbs": bw_inplace,
        "roofline_inplace_mlups": roof_inp,
        "fraction_of_inplace_roofline": mlups / roof_inp,
        "bandwidth_triad_dram_gbs": bw_dram,
        "roofline_dram_mlups": roof_dram,
        "fraction_of_dram_roofline": mlups / roof_dram,
        "rounds": _ROUNDS,
        "nxp": lat.nxp,
        "load_avg_1min_at_start": load,
        "threading_layer": nb.threading_layer(),
        **record.fields(),
    }


def run(o: Options) -> dict:
    """``ibframe bench lbm``: MLUPS of the fused stream-collide kernel, size x size channel."""
    return bench_kernel(o.size, precision=o.precision, threads=o.threads, steps=o.steps,
                        with_force=o.with_force)


BENCHMARK = Benchmark("lbm", "MLUPS of the fused AA lattice Boltzmann kernels on an N x N "
                      "channel, with bandwidth rooflines", Options, run, check)


if __name__ == "__main__":
    import json
    import sys

    n = int(sys.argv[1]) if len(sys.argv) > 1 else 1024
    for prec in ("float64", "float32"):
        print(json.dumps(bench_kernel(n, prec), indent=1))
