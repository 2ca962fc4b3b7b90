"""Threads on a busy machine: how fast a run and a benchmark go beside a competing busy process,
with one thread, with every core, and with the automatic count (``machine.threads = 0``).

    python validation/threads_busy_machine.py [--repeats 3] [--json PATH]

Each measurement is a fresh ``ibframe`` process (the numba cache warm), so the thread pool and
the automatic count start as a user's would. "busy" runs one ``python -c 'while True: pass'``
beside it from before the start; "busy-late" starts it 1 s after the run has begun (the
governor must notice). Run it with nothing else on the machine: the one-thread run alone is the
reference, and the target is that the automatic count beside a busy process keeps at least half
of its speed.
"""
from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "examples" / "poiseuille.toml"


def _busy():
    return subprocess.Popen([sys.executable, "-c", "while True: pass"])


def _run(cmd, load: str) -> str:
    other = _busy() if load == "busy" else None
    try:
        time.sleep(0.3 if other else 0.0)
        p = subprocess.Popen(cmd, cwd="/tmp", stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
        if load == "busy-late":
            time.sleep(1.0)
            other = _busy()
        out, err = p.communicate(timeout=900)
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(cmd)}: {err.strip()[-300:]}")
        return out
    finally:
        if other is not None:
            other.kill()
            other.wait()


def demo(threads: int, load: str, duration: str) -> float:
    """Seconds of the Poiseuille demo's time loop (ibframe's own figure)."""
    out = _run([sys.executable, "-m", "ibframe.cli", "run", str(DEMO), "--no-progress",
                "--threads", str(threads), "--output", "/tmp/ibframe_threads_demo",
                "--set", f"time.duration='{duration}'"], load)
    return float(re.search(r"steps to t = \S+ s in ([0-9.]+) s", out).group(1))


def bench(threads: int, load: str, size: int) -> float:
    """MLUPS of ``ibframe bench lbm --size SIZE``."""
    out = _run([sys.executable, "-m", "ibframe.cli", "bench", "lbm", "--size", str(size),
                "--threads", str(threads)], load)
    start = out.index("{")
    return float(json.loads(out[start:out.rindex("}") + 1])["mlups"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--size", type=int, default=512, help="bench lbm size")
    ap.add_argument("--duration", default="5 ms", help="simulated time of the demo")
    ap.add_argument("--json", help="write the measurements here")
    a = ap.parse_args(argv)
    from ibframe.threads import cores
    n = cores()
    rows = [(1, "idle"), (n, "idle"), (0, "idle"), (1, "busy"), (n, "busy"), (0, "busy"),
            (0, "busy-late")]
    res = {"cores": n, "demo_seconds": {}, "bench_lbm_mlups": {}}
    for threads, load in rows:
        key = f"threads={threads} {load}"
        res["demo_seconds"][key] = [demo(threads, load, a.duration) for _ in range(a.repeats)]
        res["bench_lbm_mlups"][key] = [bench(threads, load, a.size) for _ in range(a.repeats)]
        d, b = res["demo_seconds"][key], res["bench_lbm_mlups"][key]
        print(f"{key:22s} demo {min(d):6.2f}-{max(d):6.2f} s   bench lbm {a.size}: "
              f"{min(b):6.1f}-{max(b):6.1f} MLUPS", flush=True)
    ref_d = min(res["demo_seconds"]["threads=1 idle"])
    ref_b = max(res["bench_lbm_mlups"]["threads=1 idle"])
    for load in ("busy", "busy-late"):
        key = f"threads=0 {load}"
        print(f"automatic beside a busy process ({load}): demo at "
              f"{ref_d / max(res['demo_seconds'][key]):.2f} of the one-thread speed, bench at "
              f"{min(res['bench_lbm_mlups'][key]) / ref_b:.2f} (worst run of each; target >= 0.5)")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
