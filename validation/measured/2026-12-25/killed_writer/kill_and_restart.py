"""Runs killed outright at random moments, then restarted into their own files: how often the
killed writer leaves the superblock's end of allocated space (EOA) away from the file's size,
and whether the restart raises anything from HDF5 (the errors that, unraised, preceded CI's
worker crash). The writer is the checkpoint test's scene (tests/test_checkpoint.py: frames every
1 us, a checkpoint every 2 us); each is killed 0-0.8 s after its second checkpoint.

    python validation/measured/2026-12-25/killed_writer/kill_and_restart.py N [OUT]

Prints one line per run: the frames in the killed file, the EOA, the file's size, where the
last frame's velocity chunk starts, the frames kept from the checkpoint and after the restart,
and the errors HDF5 raised unraisably while the restarted run's objects closed. 2026-12-25:
N = 60 with two long runs on the machine's two cores (kill_and_restart.txt).
"""
import gc
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

root = Path(__file__).resolve().parents[4]
sys.path.insert(0, str(root))

import h5py  # noqa: E402

import ibframe  # noqa: E402
from tests.test_checkpoint import SCRIPT, scene  # noqa: E402

n_runs = int(sys.argv[1])
base = Path(sys.argv[2] if len(sys.argv) > 2 else "/tmp/kill_and_restart")
shutil.rmtree(base, ignore_errors=True)
errors = []
sys.unraisablehook = lambda u: errors.append(repr(u.exc_value))
sc = scene("lbm", time={"duration": "2e-3 s"}, checkpoint={"interval": "2e-6 s"},
           output={"interval": "1e-6 s"})
short = 0
for k in range(n_runs):
    out = base / f"r{k}"
    p = subprocess.Popen([sys.executable, "-c", SCRIPT.format(root=str(root), out=str(out))],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    for _ in range(600):
        time.sleep(0.1)
        if len(list(out.glob("*.ckpt.h5"))) >= 2:
            break
    time.sleep(random.uniform(0.0, 0.8))
    p.send_signal(signal.SIGKILL)
    p.wait()
    path = out / "ck.h5"
    head = path.read_bytes()[:48]
    eoa, size = int.from_bytes(head[28:36], "little"), path.stat().st_size
    with h5py.File(path, "r", swmr=True) as f:
        v = f["frames/velocity"]
        n, last = v.shape[0], v.id.get_chunk_info(v.shape[0] - 1).byte_offset
    short += eoa < size
    ck = sorted(out.glob("*.ckpt.h5"))[-1]
    sim = ibframe.build(sc)
    kept = sim.restore(ck)
    n0 = len(errors)
    ibframe.build(sc).run(until=sim.solver.t + 2e-6, restart=ck, directory=out, progress=False)
    gc.collect()
    with h5py.File(path, "r") as f:
        after = f["frames/time"].shape[0]
    print(f"run {k:2d}: {n} frames, EOA {eoa} {'<' if eoa < size else '>' if eoa > size else '='} "
          f"size {size}, last velocity chunk at {last}; kept {kept}, after restart {after}; "
          f"HDF5 errors {errors[n0:]}", flush=True)
print(f"{short} of {n_runs} killed files had EOA short of the file's size; "
      f"{len(errors)} HDF5 errors in all the restarts")
