"""Thread counts that survive a busy machine.

Why this exists (measured on the 2-core development machine, 2026-12-16,
``validation/threads_busy_machine.py``): numba's OpenMP layer (GNU libgomp) splits every
parallel loop into one static chunk per thread and ends it at a barrier, so a loop takes as long
as its slowest thread. When other processes occupy the cores, one of our threads waits for its
share of a core (the scheduler's time slice is milliseconds) while its partner spins at the
barrier. Beside two busy-loop processes the Poiseuille demo (20 x 54 nodes, 0.05 ms per step)
took 221-354 s on 2 threads against 2.4 s on one; beside one, 3.2-4.1 s against 1.6 s, and
``bench fftns --size 256`` 9.4 ms per step against 3.3 ms (FFTW's pool has the same barrier). A
passive wait policy (``OMP_WAIT_POLICY=passive``) only shrinks the loss and slows the unloaded
small runs by 1.7x (threads must be woken for every loop); the work-queue layer is no better.
The cure is not to ask for a core that is not free.

So ``machine.threads = 0`` (the default) means *automatic*: the run starts with as many threads
as cores left free by other processes (measured over 0.1 s from the system's and this process's
CPU times, psutil) and a :class:`ThreadGovernor` re-measures every second of wall time while it
runs, lowering or raising numba's thread count. A fixed ``machine.threads = N`` is obeyed as
given. Changing the thread count never changes an LBM result (its kernels and the spreading are
bitwise independent of it); FFTW's threads are fixed when its plans are made.
"""
from __future__ import annotations

import os
import time

#: wall seconds a measurement of the other processes' load is reused for
_CACHE_S = 5.0
_cached: "tuple[float, float] | None" = None


def cores() -> int:
    """The cores numba may use (its NUMBA_NUM_THREADS: this process's CPU affinity by
    default)."""
    import numba
    return int(numba.config.NUMBA_NUM_THREADS)


class LoadMeter:
    """The number of cores kept busy by *other* processes, averaged between two readings.

    Busy time is the system's non-idle CPU time (user, nice, system, interrupts, steal) minus
    this process's own user and system time (all its threads), per wall second. Resolution: the
    kernel's clock tick (10 ms per core), so read it over 0.1 s or more.
    """

    def __init__(self):
        import psutil
        self._psutil = psutil
        self._proc = psutil.Process()
        self._mark = self._read()

    def _read(self):
        ct = self._psutil.cpu_times()
        idle = ct.idle + getattr(ct, "iowait", 0.0)
        guest = getattr(ct, "guest", 0.0) + getattr(ct, "guest_nice", 0.0)  # inside user already
        busy = sum(ct) - idle - guest
        pt = self._proc.cpu_times()
        return time.perf_counter(), busy, pt.user + pt.system

    def other_cores(self) -> float:
        """Cores (>= 0) other processes kept busy since the last call or since creation."""
        t0, busy0, own0 = self._mark
        self._mark = t1, busy1, own1 = self._read()
        wall = t1 - t0
        if wall <= 0:
            return 0.0
        return max(0.0, ((busy1 - busy0) - (own1 - own0)) / wall)


def busy_elsewhere(sample_s: float = 0.1, fresh: bool = False) -> float:
    """Cores other processes keep busy now, measured over ``sample_s`` seconds (this process
    idle meanwhile) and reused for 5 s of wall time unless ``fresh``."""
    global _cached
    now = time.perf_counter()
    if not fresh and _cached is not None and now - _cached[0] < _CACHE_S:
        return _cached[1]
    meter = LoadMeter()
    time.sleep(sample_s)
    value = meter.other_cores()
    _cached = (time.perf_counter(), value)
    return value


def free_cores(other: float, total: "int | None" = None) -> int:
    """Threads to use when ``other`` cores are busy elsewhere: the cores left, rounded, at
    least 1."""
    total = cores() if total is None else total
    return max(1, min(total, int(round(total - other))))


def auto_threads(requested: int) -> int:
    """The thread count for ``machine.threads = requested``: requested itself (clipped to the
    cores) when > 0; for 0, the cores other processes leave free now (:func:`busy_elsewhere`)."""
    if requested:
        return max(1, min(int(requested), cores()))
    if os.environ.get("IBFRAME_AUTO_THREADS", "1") == "0":  # measurement switched off
        return cores()
    return free_cores(busy_elsewhere())


def set_numba_threads(n: int) -> int:
    """Set numba's thread count to n, clipped to [1, cores]; returns it."""
    import numba
    n = max(1, min(int(n), cores()))
    numba.set_num_threads(n)
    return n


class ThreadGovernor:
    """A run callback (every second of wall time) that keeps numba's thread count at the cores
    other processes leave free (:func:`free_cores` of a :class:`LoadMeter` reading).

    ``changes`` lists (step, threads, other_cores) for every change made.
    """

    def __init__(self, total: "int | None" = None):
        self.total = cores() if total is None else int(total)
        self.meter = LoadMeter()
        self.changes: list = []

    def __call__(self, sim) -> None:
        import numba
        other = self.meter.other_cores()
        current = int(numba.get_num_threads())
        new = free_cores(other, self.total)    # our own (spinning) threads count as ours
        if new != current:
            set_numba_threads(new)
            self.changes.append((int(sim.solver.step_count), new, round(other, 2)))
