"""Checkpoint and restart: a restarted run equals an uninterrupted one bit for bit (one thread);
signals write a checkpoint; a killed run leaves a readable file and a restartable checkpoint."""
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

import ibframe
from ibframe.registry import available_solvers
from tests.scenes import merged, scene_dict


#: an RBC (tilted, softer in area) and a platelet, as in a scene file
CELLS = [{"kind": "rbc", "center": ["8 um", "8 um"], "angle_deg": 30,
          "area_modulus": "1e-1 dyn/cm"},
         {"kind": "platelet", "center": ["3 um", "12 um"]}]


def scene(solver, cells=True, **over):
    """Couette flow at the cells' scale, written and checkpointed: 16 um by 16 um, h = 0.5 um,
    walls at +-8 mm/s (shear rate 1000 1/s), 1.2 cP, dt = 2e-8 s, 150 steps (3e-6 s); frames
    every 4e-7 s, a checkpoint every 1e-6 s, one thread; TRT collision, FFT tethers of
    1e9 N/m^3. Sections in ``over`` are merged key by key (None removes a key)."""
    return ibframe.load_scene(merged(scene_dict(
        "couette", solver, name="ck", cells=CELLS if cells else (),
        domain={"length": "16 um", "width": "16 um", "h": "0.5 um"},
        flow={"top_wall_velocity": "8 mm/s", "bottom_wall_velocity": "-8 mm/s"},
        time={"dt": "2e-8 s", "duration": "3e-6 s"},
        lbm={"collision": "trt"}, fftns={"tether_stiffness": "1e9 N/m^3"},
        output={"interval": "4e-7 s"}, checkpoint={"interval": "1e-6 s"},
        machine={"threads": 1}), **over))


def frames(path):
    with h5py.File(path) as f:
        out = {k: f["frames"][k][...] for k in f["frames"]}
        if "markers" in f:
            out["X"] = f["markers/X"][...]
            out["area"] = f["cells/area"][...]
    return out


@pytest.mark.parametrize("solver", available_solvers())
def test_restart_equals_uninterrupted_run_bit_for_bit(solver, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    ibframe.build(scene(solver)).run(progress=False, directory=a)
    # an "interrupted" run: stops at 1.7 us (after the checkpoint at 1 us), then restarts
    ibframe.build(scene(solver)).run(duration=1.7e-6, progress=False, directory=b)
    cks = sorted(b.glob("ck_step*.ckpt.h5"))
    # the scheduled checkpoint, and the one every run leaves at its end
    assert [p.name for p in cks] == ["ck_step0000000050.ckpt.h5", "ck_step0000000085.ckpt.h5"]
    # from the scheduled one: the frames at 1.2 and 1.6 us written after it are dropped
    ibframe.build(scene(solver)).run(progress=False, directory=b, restart=cks[0])
    fa, fb = frames(a / "ck.h5"), frames(b / "ck.h5")
    assert set(fa) == set(fb)
    for k in fa:
        assert fa[k].shape == fb[k].shape, k
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)
    assert len(fa["time"]) == 9  # 0, 0.4, ..., 2.8 us and the end at 3 us, no duplicates


def test_checkpoints_are_kept_and_pruned(tmp_path):
    sim = ibframe.build(scene("lbm", cells=False, checkpoint={"interval": "4e-7 s", "keep": 2}))
    sim.run(progress=False, directory=tmp_path)
    names = sorted(p.name for p in tmp_path.glob("*.ckpt.h5"))
    # every 20 steps, and the end of the run (step 150); the newest two kept
    assert names == ["ck_step0000000140.ckpt.h5", "ck_step0000000150.ckpt.h5"]
    assert not list(tmp_path.glob("*.tmp"))


def test_restart_refuses_another_scene(tmp_path):
    sim = ibframe.build(scene("lbm", cells=False))
    sim.run(progress=False, directory=tmp_path)
    ck = sorted(tmp_path.glob("*.ckpt.h5"))[-1]
    other = ibframe.build(scene("lbm", cells=False, fluid={"viscosity": "1.3 cP"}))
    with pytest.raises(ibframe.SceneError, match="different scene .*fluid"):
        other.run(progress=False, directory=tmp_path / "x", restart=ck)


SCRIPT = """
import sys, ibframe
sys.path.insert(0, {root!r})
from tests.test_checkpoint import scene
s = scene("lbm", time={{"duration": "2e-3 s"}}, checkpoint={{"interval": "2e-6 s"}},
          output={{"interval": "1e-6 s"}})
ibframe.build(s).run(progress=False, directory={out!r})
"""


def _start(tmp_path):
    out = tmp_path / "run"
    code = SCRIPT.format(root=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                         out=str(out))
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    for _ in range(600):  # wait until two checkpoints exist
        time.sleep(0.1)
        if len(list(out.glob("*.ckpt.h5"))) >= 2:
            break
    return p, out


def test_sigkill_leaves_readable_output_and_a_restartable_checkpoint(tmp_path, monkeypatch):
    """A run killed outright at a random moment: its file reads in SWMR mode and its newest
    checkpoint restarts into it; HDF5 raises nothing as the restarted run's objects close (an
    error there, unraisable, once preceded a segfault of the test process)."""
    import gc
    errors = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: errors.append(repr(u.exc_value)))
    p, out = _start(tmp_path)
    time.sleep(0.3)
    p.send_signal(signal.SIGKILL)
    p.wait(timeout=30)
    # the writer was killed in SWMR mode: a SWMR reader reads every frame flushed so far
    with h5py.File(out / "ck.h5", "r", swmr=True) as f:
        n = f["frames/time"].shape[0]
        assert n >= 2 and np.all(np.isfinite(f["frames/velocity"][: n - 1]))
    ck = sorted(out.glob("*.ckpt.h5"))[-1]
    sc = scene("lbm", time={"duration": "2e-3 s"}, checkpoint={"interval": "2e-6 s"},
               output={"interval": "1e-6 s"})
    sim = ibframe.build(sc)
    frames_ck = sim.restore(ck)
    assert sim.solver.step_count > 0 and frames_ck >= 1
    # the restart clears the killed writer's mark and appends: 2 more frames, 1 us apart
    t_ck = sim.solver.t
    ibframe.build(sc).run(until=t_ck + 2e-6, restart=ck, directory=out, progress=False)
    with h5py.File(out / "ck.h5", "r") as f:           # a plain reader, once it is closed
        t = f["frames/time"][...]
    assert len(t) == frames_ck + 2 and t[-1] == pytest.approx(t_ck + 2e-6, rel=1e-9)
    gc.collect()
    assert errors == []


def _killed_state(path, eoa=None, cut=None):
    """Make a run's file look like a killed SWMR writer's: the "open for writing" mark set, the
    superblock's EOA (8-byte offsets: base, extension, then the EOA) moved to ``eoa``, the
    checksum recomputed, and the file cut to ``cut`` bytes."""
    from ibframe.io import _superblock, _write_superblock
    data = bytearray(_superblock(path)[0])
    data[11] = 5                                    # SWMR writer: file open for writing
    if eoa is not None:
        data[28:36] = eoa.to_bytes(8, "little")
    _write_superblock(path, data)
    if cut is not None:
        os.truncate(path, cut)


def _chunk_start(path, name, frame):
    with h5py.File(path, "r", swmr=True) as f:
        return f[name].id.get_chunk_info(frame).byte_offset


@pytest.mark.parametrize("eoa_at", ["at the last frame", "past the end"])
def test_restart_repairs_the_end_of_space_a_killed_writer_left(tmp_path, monkeypatch, eoa_at):
    """A writer killed while it flushed a frame can leave the superblock's end of allocated space
    (EOA) short of chunks that the file's index points to (5 of 60 runs killed at random here,
    with both cores busy, left it at the start of the last frame's velocity chunk; CI, twice:
    "addr overflow" when the restarted run's datasets closed, then a segfault in the same process
    at the next file it closed) or past the bytes it wrote (HDF5: "truncated file"). Both made
    here from a run's file (:func:`_killed_state`). clear_swmr_mark on a copy: the mark cleared,
    EOA = max(EOA, file size), the file padded to it, the checksum right. The restart raises no
    HDF5 error on any close, and its file equals an uninterrupted run's frame for frame, bit for
    bit."""
    import gc
    import shutil

    from ibframe.io import _superblock, clear_swmr_mark, superblock_checksum_ok
    a, c = tmp_path / "a", tmp_path / "c"
    ibframe.build(scene("lbm")).run(duration=1.7e-6, progress=False, directory=a)
    ibframe.build(scene("lbm")).run(progress=False, directory=c)
    path = a / "ck.h5"
    size = path.stat().st_size
    last = _chunk_start(path, "frames/velocity", 5)       # 6 frames: 0, 0.4, ..., 1.7 us
    eoa = last if eoa_at == "at the last frame" else size + 50000
    _killed_state(path, eoa=eoa)
    copy = tmp_path / "copy.h5"
    shutil.copy(path, copy)
    assert clear_swmr_mark(copy)
    data, n = _superblock(copy)
    assert data[11] == 0 and superblock_checksum_ok(copy)
    assert int.from_bytes(data[28:36], "little") == max(eoa, size) == copy.stat().st_size
    errors = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: errors.append(repr(u.exc_value)))
    ck = sorted(a.glob("ck_step*.ckpt.h5"))[0]      # at 1 us: the frames after it are dropped
    ibframe.build(scene("lbm")).run(progress=False, directory=a, restart=ck)
    gc.collect()
    assert errors == []
    fa, fc = frames(path), frames(c / "ck.h5")
    assert set(fa) == set(fc) and len(fa["time"]) == 9
    for k in fa:
        np.testing.assert_array_equal(fa[k], fc[k], err_msg=k)


def test_restart_refuses_a_killed_writer_s_file_cut_inside_the_frames_it_keeps(tmp_path):
    """A marked file cut short inside the frames a restart keeps (a copy taken while it was
    written, a full disk) is refused, naming the first chunk past the end, and left as it was:
    padding it would turn those frames into zeros (raw chunks carry no checksum)."""
    a = tmp_path / "a"
    ibframe.build(scene("lbm")).run(duration=1.7e-6, progress=False, directory=a)
    path = a / "ck.h5"
    cut = _chunk_start(path, "frames/velocity", 1) + 100       # inside frame 1 (0.4 us)
    _killed_state(path, cut=cut)
    before = path.read_bytes()
    ck = sorted(a.glob("ck_step*.ckpt.h5"))[0]      # at 1 us: keeps frames 0-2
    with pytest.raises(ibframe.SimulationError, match=r"is truncated: (/\S+ of frame [0-2] ends "
                       r"at byte \d+, past the file's \d+|it does not open)"):
        ibframe.build(scene("lbm")).run(progress=False, directory=a, restart=ck)
    assert path.read_bytes() == before


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_writes_a_checkpoint_and_says_how_to_resume(tmp_path, sig):
    out = tmp_path / "o"
    toml = tmp_path / "long.toml"
    toml.write_text("""name = "long"
[domain]
length = "16 um"
width = "16 um"
h = "0.25 um"
[fluid]
viscosity = "1.2 cP"
[flow]
drive = "wall_shear_rate"
wall_shear_rate = "1100 1/s"
[time]
dt = "2e-8 s"
duration = "1 s"
[machine]
threads = 1
""")
    p = subprocess.Popen([sys.executable, "-m", "ibframe.cli", "run", str(toml), "--output",
                          str(out), "--no-progress"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    for _ in range(600):
        time.sleep(0.1)
        if (out / "long.h5").exists():
            break
    time.sleep(1.0)
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "interrupted at step" in err and "--restart" in err
    ck = sorted(out.glob("long_step*.ckpt.h5"))
    assert len(ck) == 1 and str(ck[0]) in err
    with h5py.File(out / "long.h5") as f:
        assert f["frames/time"].shape[0] >= 1


@pytest.mark.parametrize("solver", available_solvers())
def test_results_do_not_depend_on_the_thread_count(solver, tmp_path):
    """LBM, spreading (blocks of row bands), interpolation and membrane forces are bitwise
    independent of the thread count; FFTW's threaded plans agree to round-off."""
    out = {}
    for n in (1, 2):
        sim = ibframe.build(scene(solver, machine={"threads": n}, checkpoint={"interval": None}))
        sim.run(progress=False, output=False)
        out[n] = (sim.solver.fields()["velocity"], sim.structures.X.copy())
    if solver == "lbm":
        np.testing.assert_array_equal(out[1][0], out[2][0])
        np.testing.assert_array_equal(out[1][1], out[2][1])
    else:
        np.testing.assert_allclose(out[1][0], out[2][0], rtol=0, atol=1e-12 * np.abs(out[1][0]).max())
        np.testing.assert_allclose(out[1][1], out[2][1], rtol=0, atol=1e-15)


def test_unwritable_output_folder_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    sim = ibframe.build(scene("lbm", cells=False))
    with pytest.raises(ibframe.SimulationError, match="cannot be written"):
        sim.run(progress=False, directory=blocker / "sub")


def test_a_failing_write_keeps_the_checkpoints(tmp_path, monkeypatch):
    from ibframe import io
    sim = ibframe.build(scene("lbm", cells=False))
    real = io.OutputWriter.write_frame
    calls = []

    def full_disk(self, t, step, fields):
        calls.append(step)
        if len(calls) > 4:
            raise ibframe.SimulationError(f"output file {str(self.path)!r}: writing frame "
                                          f"{self.n_frames} failed ([Errno 28] No space left on "
                                          "device)")
        real(self, t, step, fields)

    monkeypatch.setattr(io.OutputWriter, "write_frame", full_disk)
    with pytest.raises(ibframe.SimulationError, match="No space left"):
        sim.run(progress=False, directory=tmp_path)
    assert [p.name for p in tmp_path.glob("*.ckpt.h5")] == ["ck_step0000000050.ckpt.h5"]
    with h5py.File(tmp_path / "ck.h5") as f:
        assert f["frames/time"].shape[0] == 4


def test_wall_clock_checkpoints(tmp_path):
    sim = ibframe.build(scene("lbm", cells=False, checkpoint={"interval": None,
                                                             "wall_interval": "1e-9 s", "keep": 50}))
    sim.run(progress=False, directory=tmp_path)
    # one after every chunk of steps (chunks end at frames every 20 steps, guards every 50, and
    # at the end of the run, step 150)
    steps = sorted(int(p.name[7:17]) for p in tmp_path.glob("*.ckpt.h5"))
    assert steps[:4] == [20, 40, 50, 60] and steps[-1] == 150


def test_checkpoint_from_before_a_new_scene_key_restarts(tmp_path):
    """A checkpoint whose saved scene lacks keys added later (here seed and packing) restarts:
    the missing keys take their defaults before the scenes are compared."""
    import json
    b = tmp_path / "b"
    ibframe.build(scene("lbm")).run(duration=1.2e-6, progress=False, directory=b)
    ck = sorted(b.glob("ck_step*.ckpt.h5"))[-1]
    with h5py.File(ck, "r+") as f:
        raw = json.loads(f.attrs["scene"])
        del raw["seed"], raw["packing"]
        f.attrs["scene"] = json.dumps(raw)
    sim = ibframe.build(scene("lbm"))
    sim.run(progress=False, directory=b, restart=ck)
    assert sim.solver.t == pytest.approx(3e-6) and sim.solver.step_count == 150


def test_an_fft_checkpoint_of_the_other_grid_is_refused_with_the_key(tmp_path):
    """A checkpoint written on the collocated grid before the grid existed (no fftns.grid in
    its scene or state) restarts with fftns.grid = 'collocated' (the solver's former default);
    on today's default (mac) the restart is refused naming fftns.grid, before any step."""
    import json
    b = tmp_path / "b"
    col = scene("fftns", cells=False, fftns={"grid": "collocated"})
    ibframe.build(col).run(duration=1.2e-6, progress=False, directory=b)
    ck = sorted(b.glob("ck_step*.ckpt.h5"))[-1]
    with h5py.File(ck, "r+") as f:        # as written before the grid existed
        del f["solver"].attrs["grid"]
        raw = json.loads(f.attrs["scene"])
        del raw["fftns"]["grid"]
        f.attrs["scene"] = json.dumps(raw)
    sim = ibframe.build(scene("fftns", cells=False))
    assert sim.solver.config.grid == "mac"
    with pytest.raises(ibframe.SceneError, match=r"different scene \(differs in: fftns.grid\)"):
        sim.run(progress=False, directory=b, restart=ck)
    # the solver's own guard, should a state of the other grid reach it
    with pytest.raises(ValueError, match=r"'collocated' grid.*--set fftns.grid=collocated"):
        sim.solver.load_state({**sim.solver.state(), "grid": "collocated"})
    sim = ibframe.build(scene("fftns", cells=False, fftns={"grid": "collocated"}))
    sim.run(progress=False, directory=b, restart=ck)
    assert sim.solver.step_count == 150


@pytest.mark.parametrize("solver", available_solvers())
def test_a_restart_may_loosen_the_blow_up_guards_and_stays_bit_for_bit(solver, tmp_path):
    """The guards (ib.max_stretch, ib.max_area_change, ib.guard_interval and the solver's
    ``guard_keys``, for the LBM lbm.max_density_deviation and lbm.max_mach) stop a run and never
    change it: a restart with other values is accepted and its frames are the uninterrupted
    run's, bit for bit; a physical key is still refused, named."""
    from ibframe.registry import get_solver
    a, b = tmp_path / "a", tmp_path / "b"
    ibframe.build(scene(solver)).run(progress=False, directory=a)
    ibframe.build(scene(solver)).run(duration=1.2e-6, progress=False, directory=b)
    ck = sorted(b.glob("ck_step*.ckpt.h5"))[-1]
    own = {"max_density_deviation": 0.5, "max_mach": 0.3} if solver == "lbm" else {}
    assert set(own) == set(get_solver(solver).guard_keys)
    loose = scene(solver, ib={"max_stretch": 10.0, "max_area_change": 0.9, "guard_interval": 7},
                  **({solver: own} if own else {}))
    ibframe.build(loose).run(progress=False, directory=b, restart=ck)
    fa, fb = frames(a / "ck.h5"), frames(b / "ck.h5")
    assert set(fa) == set(fb)
    for k in fa:
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)
    other = scene(solver, ib={"max_stretch": 10.0}, fluid={"viscosity": "1.3 cP"})
    with pytest.raises(ibframe.SceneError,
                       match=r"different scene \(differs in: fluid.viscosity\)"):
        ibframe.build(other).run(progress=False, directory=tmp_path / "c", restart=ck)
