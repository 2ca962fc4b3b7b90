"""`ibframe run` end to end: HDF5 layout readable with plain h5py, PNG written, paths printed."""
import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from ibframe.flow import channel_profile
from tests.conftest import EXAMPLES


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    r = subprocess.run(
        [sys.executable, "-m", "ibframe.cli", "run", str(EXAMPLES / "poiseuille.toml"),
         "--set", "time.duration='1 ms'", "--set", "output.interval='0.25 ms'",
         "--set", "output.name=short", "--output", str(out)],
        capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return out, r


def test_run_prints_where_it_wrote(run_dir):
    out, r = run_dir
    assert f"wrote {out / 'short.h5'}" in r.stdout
    assert f"wrote {out / 'short_profile.png'}" in r.stdout
    assert "tau = 1.004" in r.stdout and "density variation" in r.stdout
    assert (out / "short_profile.png").stat().st_size > 10_000
    assert "step" in r.stderr  # the progress bar (tqdm writes to stderr)


def test_hdf5_layout_and_values(run_dir):
    out, _ = run_dir
    with h5py.File(out / "short.h5", "r") as f:
        attrs = dict(f.attrs)
        scene = json.loads(attrs["scene"])
        assert scene["fluid"]["viscosity"] == "0.0012 Pa*s"
        assert scene["time"]["duration"] == "0.001 s"
        assert attrs["solver"] == "lbm" and attrs["ibframe_version"] == "0.1.0"
        assert len(attrs["git_revision"]) >= 7
        rep = json.loads(attrs["solver_report"])
        assert rep["tau"] == pytest.approx(1.004, abs=1e-9)
        t = f["frames/time"][:]
        # frames every 0.25 ms = 1786 steps of 1.4e-7 s from t = 0; the run ends at step 7143
        np.testing.assert_allclose(t[:4], np.arange(4) * 1786 * 1.4e-7, rtol=1e-12)
        assert len(t) == 5 and t[-1] == pytest.approx(7143 * 1.4e-7, rel=1e-12)
        assert f["frames/velocity"].shape == (5, 2, 50, 20)
        assert f["frames/density"].shape == (5, 50, 20)
        assert f["frames/velocity"].attrs["units"] == "m/s"
        y = f["grid/y"][:]
        np.testing.assert_allclose(y, (np.arange(50) + 0.5) * 1e-6, rtol=1e-12)
        ux = f["frames/velocity"][-1, 0].mean(axis=1)
        rho = f["frames/density"][-1]
    # the start-up transient at t = 1 ms against the analytic series (TRT, 50 rows)
    G = 2 * 1.2e-3 * 1100 / 50e-6
    exact = channel_profile(y, t[-1], 50e-6, 1.2e-3, 1000.0, G=G)
    assert np.linalg.norm(ux - exact) / np.linalg.norm(exact) < 1e-3
    assert np.max(np.abs(rho - 1000.0)) / 1000.0 < 1e-6
    assert np.all(t[1:] > t[:-1])


def test_unknown_solver_is_a_one_line_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "run", str(EXAMPLES / "poiseuille.toml"),
                        "--solver", "nope", "--output", str(tmp_path / "o")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2 and r.stderr.startswith("error: solver = 'nope': unknown solver")
    assert not (tmp_path / "o").exists()


def test_read_frames_loads_the_run(run_dir):
    from ibframe.io import read_frames
    out, _ = run_dir
    d = read_frames(out / "short.h5")
    assert d["velocity"].shape == (5, 2, 50, 20) and len(d["time"]) == 5
    assert d["attrs"]["solver"] == "lbm" and d["y"][0] == pytest.approx(0.5e-6, rel=1e-12)


def test_validate_rejects_a_non_positive_t_end(tmp_path):
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "validate", "ellipse-relaxation",
                        "--t-end", "-1", "--json", str(tmp_path / "x.json")],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "--t-end must be > 0 s" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.json").exists()


_HOLD = """
import os, socket, sys, time
import h5py, numpy as np
f = h5py.File(sys.argv[1], "w", libver="latest")
f.attrs["writer_pid"] = os.getpid()
f.attrs["writer_host"] = socket.gethostname()
f.create_dataset("frames/time", data=np.arange(4000.0), maxshape=(None,), chunks=(1000,))
f.swmr_mode = True
f.flush()
print("ready", flush=True)
time.sleep(120)
"""


def test_a_live_run_file_that_looks_truncated_is_read_and_a_dead_one_refused(tmp_path):
    """While its writer is alive a run's file can look truncated for a moment (the superblock's
    end of file ahead of the bytes on disk): open_for_reading then reads it in SWMR mode; once
    the writer is gone the same file is refused as truncated."""
    import signal

    from ibframe.io import open_for_reading
    path = tmp_path / "live.h5"
    p = subprocess.Popen([sys.executable, "-c", _HOLD, str(path)], stdout=subprocess.PIPE,
                         text=True)
    try:
        assert p.stdout.readline().strip() == "ready"
        with open(path, "r+b") as fh:
            fh.truncate(path.stat().st_size - 500)
        with pytest.raises(OSError, match="truncated"):
            h5py.File(path, "r")
        with open_for_reading(path) as f:
            assert f.swmr_mode and f["frames/time"].shape == (4000,)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    with pytest.raises(OSError, match="truncated"):
        open_for_reading(path)
