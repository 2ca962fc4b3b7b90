"""Ensembles on Dask (ibframe.ensemble, ``ibframe ensemble``): runs that differ in their random
placements, one HDF5 file each, the pooled platelet statistics against the same statistics
computed from the files directly, a failed run that does not stop the others, a resumed run that
equals the uninterrupted one bit for bit, and bad arguments refused before any work."""
import json

import h5py
import numpy as np
import pytest

from ibframe.blood import blood_series, near_wall_excess
from ibframe.errors import IbframeError, SceneError
from ibframe import ensemble as en

SCENE = """
name = "tiny_blood"
solver = "lbm"
seed = 5

[domain]
length = "24 um"
width = "20 um"
h = "0.5 um"

[fluid]
viscosity = "1.2 cP"

[flow]
drive = "wall_shear_rate"
wall_shear_rate = "500 1/s"

[time]
dt = "1e-7 s"
duration = "4e-6 s"

[packing]
hematocrit = 0.1
platelets = 3
preset = "reduced"

[output]
interval = "1e-6 s"
profile_plot = false
"""


@pytest.fixture
def scene(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(SCENE)
    return p


@pytest.fixture(scope="module")
def scheduler():
    """A Dask LocalCluster started here, passed by address (the --scheduler path)."""
    import logging

    from distributed import LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0", silence_logs=logging.ERROR) as cluster:
        yield cluster.scheduler_address


def test_runs_differ_and_the_pool_equals_the_files_statistics(scene, tmp_path, scheduler,
                                                               capsys):
    """Three runs (seeds 5, 6, 7) on an existing scheduler: three files whose first-frame
    platelet positions differ; 9 platelets pooled; the pooled excess and its interval equal
    near_wall_excess of the files' platelets over the later half (to round-off: same bootstrap
    seed); each run's series (layer, platelets, wall shear rate, mean velocity) is its file's;
    the mean velocity over runs is the mean of the runs' window means; a rerun reads every run
    back and gives the same aggregate."""
    out = tmp_path / "ens"
    r = en.run_ensemble(scene, 3, scheduler=scheduler, output=out, progress=False,
                        log=lambda *a: None)
    assert r["finished"] == 3 and not r["failed"]
    assert [m["seed"] for m in r["members"]] == [5, 6, 7]
    first = [blood_series(out / f"run_{i:03d}" / "tiny_blood.h5")["platelet_y"][0]
             for i in range(3)]
    assert not np.allclose(first[0], first[1]) and not np.allclose(first[1], first[2])
    assert r["platelets_pooled"] == 9
    units = []
    for i in range(3):
        s = blood_series(out / f"run_{i:03d}" / "tiny_blood.h5")
        use = s["t"] >= 2e-6 - 1e-12
        units += [s["platelet_y"][use, k] for k in range(3)]
    ref = near_wall_excess(units, 0.0, 20e-6, 25, n_boot=2000, seed=0)
    assert r["excess"]["excess_ratio"] == pytest.approx(ref["excess_ratio"], rel=1e-12)
    assert r["excess"]["excess_ratio_ci"] == pytest.approx(ref["excess_ratio_ci"], rel=1e-12)
    from ibframe.blood import near_wall_enrichment      # platelets of 2 um: d_min 1 um
    enr = near_wall_enrichment(units, 0.0, 20e-6, en.ENRICHMENT_WITHIN, 1e-6, seed=0)
    assert r["enrichment"]["ratio"] == pytest.approx(enr["ratio"], rel=1e-12)
    assert r["excess_null"]["n_units"] == 9
    with h5py.File(out / "ensemble.h5") as f:
        assert f["histogram"].attrs["units"] == 9
        np.testing.assert_allclose(f["histogram/concentration"][...], ref["concentration"])
        # the time series of each run, as blood_series reads them from its file
        for i in range(3):
            s = blood_series(out / f"run_{i:03d}" / "tiny_blood.h5")
            g = f[f"series/run_{i:03d}"]
            assert g.attrs["seed"] == 5 + i
            np.testing.assert_array_equal(g["t"][...], s["t"])
            np.testing.assert_array_equal(g["platelet_y"][...], s["platelet_y"])
            np.testing.assert_array_equal(g["cfl_membrane_top"][...], s["cfl_membrane_top"])
            np.testing.assert_array_equal(g["mean_velocity"][...], s["mean_velocity"])
            np.testing.assert_array_equal(g["wall_shear_rate_top"][...], s["wall_shear_rate_top"])
            np.testing.assert_array_equal(g["wall_gap_bottom"][...], s["wall_gap_bottom"])
    # the closest approach of a membrane to a wall: the smallest over the window and the runs
    gaps = []
    for i in range(3):
        s = blood_series(out / f"run_{i:03d}" / "tiny_blood.h5")
        use = s["t"] >= 2e-6 - 1e-12
        gaps += [s["wall_gap_bottom"][use].min(), s["wall_gap_top"][use].min()]
    assert r["wall_gap_min_um"] == pytest.approx(min(gaps) * 1e6, rel=1e-12)
    assert 0 < r["wall_gap_min_um"] < 10 and r["h_m"] > 0
    assert any("closest approach of a membrane to a wall" in x for x in en.summary_lines(r))
    # the channel-mean velocity: the mean over runs of each run's window mean, and the start
    v = [blood_series(out / f"run_{i:03d}" / "tiny_blood.h5")["mean_velocity"] for i in range(3)]
    assert np.isfinite(v[0]).all()
    window = [np.mean(x[blood_series(out / "run_000" / "tiny_blood.h5")["t"] >= 2e-6 - 1e-12])
              for x in v]
    assert r["mean_velocity_m_s"]["mean"] == pytest.approx(np.mean(window), rel=1e-12)
    assert r["mean_velocity_start_m_s"]["mean"] == pytest.approx(np.mean([x[0] for x in v]),
                                                                 rel=1e-12)
    assert json.loads((out / "ensemble.json").read_text())["platelets_pooled"] == 9
    assert "series" not in json.loads((out / "ensemble.json").read_text())
    assert (out / "ensemble.png").stat().st_size > 1000
    assert (out / "ensemble_series.png").stat().st_size > 1000
    again = en.run_ensemble(scene, 3, scheduler=scheduler, output=out, progress=False,
                            log=lambda *a: None)
    assert all(m.get("read_back") for m in again["members"])
    assert again["excess"]["excess_ratio"] == r["excess"]["excess_ratio"]
    # ibframe blood on the three files: the same pool over the same window (their last frame)
    from ibframe.cli import main
    files = [str(out / f"run_{i:03d}" / "tiny_blood.h5") for i in range(3)]
    assert main(["blood", *files, "--output", str(tmp_path / "bl")]) == 0
    b = json.loads((tmp_path / "bl" / "blood.json").read_text())
    assert b["window_s"] == pytest.approx([2e-6, 4e-6], rel=1e-9)
    assert b["excess"]["excess_ratio"] == pytest.approx(r["excess"]["excess_ratio"], rel=1e-12)
    assert b["cfl_membrane_um"]["mean"] == pytest.approx(r["cfl_membrane_um"]["mean"], rel=1e-12)
    assert (tmp_path / "bl" / "blood_series.png").stat().st_size > 1000
    # an aggregate pooled again: blood.h5 of runs 0-1 (its scene attribute removed, as in files
    # written before it was stored) beside run 2's own file gives the three files' pool exactly;
    # the ensemble's own ensemble.h5 (which stores its scene) alone gives it too; an aggregate
    # beside a run it already holds, and an old aggregate with no run file, are refused
    en.pool_runs(files[:2], output=tmp_path / "bl01")
    with h5py.File(tmp_path / "bl01" / "blood.h5", "a") as f:
        assert "scene" in f.attrs
        del f.attrs["scene"]
    again = en.pool_runs([str(tmp_path / "bl01" / "blood.h5"), files[2]],
                         output=tmp_path / "bl012")
    ens_only = en.pool_runs([str(out / "ensemble.h5")], output=tmp_path / "blens")
    for res in (again, ens_only):
        assert res["platelets_pooled"] == 9 and res["finished"] == 3
        assert [m["seed"] for m in res["members"]] == [5, 6, 7]
        assert res["window_s"] == pytest.approx(b["window_s"], rel=1e-12)
        assert res["excess"]["excess_ratio"] == pytest.approx(b["excess"]["excess_ratio"],
                                                              rel=1e-12)
        assert res["excess"]["excess_ratio_ci"] == pytest.approx(
            b["excess"]["excess_ratio_ci"], rel=1e-12)
        for k in ("cfl_membrane_um", "cfl_centres_um", "mean_velocity_m_s",
                  "wall_shear_rate_1_s"):
            assert res[k]["mean"] == pytest.approx(b[k]["mean"], rel=1e-12), k
        assert res["enrichment"]["ratio"] == pytest.approx(b["enrichment"]["ratio"], rel=1e-12)
        assert res["wall_gap_min_um"] == pytest.approx(b["wall_gap_min_um"], rel=1e-12)
    capsys.readouterr()
    assert main(["blood", str(out / "ensemble.h5"), files[0]]) == 2
    assert "seed 5 is already pooled from" in capsys.readouterr().err
    assert main(["blood", str(tmp_path / "bl01" / "blood.h5")]) == 2
    assert "does not store its scene" in capsys.readouterr().err
    # an aggregate of another channel width is refused whichever comes first; one with no
    # series is refused; one from before the wall gap was kept pools with that series NaN
    import shutil
    for name, edit in (("wide", "width"), ("empty", "empty"), ("old", "old")):
        q = tmp_path / f"{name}.h5"
        shutil.copy(tmp_path / "bl01" / "blood.h5", q)
        with h5py.File(q, "a") as f:
            if edit == "width":
                summ = json.loads(f.attrs["summary"])
                summ["width_m"] = 30e-6
                f.attrs["summary"] = json.dumps(summ)
            elif edit == "empty":
                del f["series/run_000"], f["series/run_001"]
            else:
                for r in ("run_000", "run_001"):
                    del f[f"series/{r}/wall_gap_bottom"], f[f"series/{r}/wall_gap_top"]
        if edit == "width":
            for order in ([str(q), files[2]], [files[2], str(q)]):
                assert main(["blood", *order, "--output", str(tmp_path / "x")]) == 2
                assert "its channel is" in capsys.readouterr().err
        elif edit == "empty":
            assert main(["blood", str(q), files[2], "--output", str(tmp_path / "x")]) == 2
            assert "holds no run's series" in capsys.readouterr().err
        else:
            old = en.pool_runs([str(q), files[2]], output=tmp_path / "x")
            assert old["excess"]["excess_ratio"] == pytest.approx(b["excess"]["excess_ratio"],
                                                                  rel=1e-12)
            s2 = blood_series(files[2])
            use = s2["t"] >= 2e-6 - 1e-12
            assert old["wall_gap_min_um"] == pytest.approx(
                min(s2["wall_gap_bottom"][use].min(), s2["wall_gap_top"][use].min()) * 1e6,
                rel=1e-12)
    # a shorter run beside a longer one: the window ends at the shorter's end, and no frame of
    # the longer run after it is pooled (frames at 1e-6 and 2e-6 s of each: 4 frames)
    ov = en.member_overrides(['time.duration="2e-6 s"'], 8, 1, None)
    short = en.run_member(str(scene), ov, str(tmp_path / "short"), 0)
    p = en.pool_runs([files[0], short["h5"]], output=tmp_path / "bl2")
    assert p["window_s"] == pytest.approx([1e-6, 2e-6], rel=1e-9)
    assert p["frames_used"] == 4
    units = []
    for f in (files[0], short["h5"]):
        s = blood_series(f)
        use = (s["t"] >= 1e-6 - 1e-12) & (s["t"] <= 2e-6 * (1 + 1e-9))
        units += [s["platelet_y"][use, k] for k in range(3)]
    ref = near_wall_excess(units, 0.0, 20e-6, 25, n_boot=2000, seed=0)
    assert p["excess"]["excess_ratio"] == pytest.approx(ref["excess_ratio"], rel=1e-12)
    # --average-to: the two long runs over the short one's span pool those frames alone
    units = []
    for f in files[:2]:
        s = blood_series(f)
        use = (s["t"] >= 1e-6 - 1e-12) & (s["t"] <= 2e-6 * (1 + 1e-9))
        units += [s["platelet_y"][use, k] for k in range(3)]
    q = en.pool_runs(files[:2], average_from=1e-6, average_to=2e-6, output=tmp_path / "bl3")
    assert q["window_s"] == pytest.approx([1e-6, 2e-6], rel=1e-9) and q["frames_used"] == 4
    ref = near_wall_excess(units, 0.0, 20e-6, 25, n_boot=2000, seed=0)
    assert q["excess"]["excess_ratio"] == pytest.approx(ref["excess_ratio"], rel=1e-12)
    for bad in ("5e-6 s", "0 s"):
        assert main(["blood", *files, "--average-to", bad]) == 2
    assert main(["blood", *files, "--average-from", "3 us", "--average-to", "2 us"]) == 2
    # the layer of the first frame is the first frame's layer, both walls, each run
    s0 = blood_series(files[0])
    assert p["members"][0]["cfl_membrane_start_um"] == pytest.approx(
        [s0["cfl_membrane_bottom"][0] * 1e6, s0["cfl_membrane_top"][0] * 1e6], rel=1e-12)


def test_a_failed_run_is_reported_and_the_others_are_kept(scene, tmp_path):
    """Run 1's folder is taken by a file, so that run cannot write: it is reported with its
    error, runs 0 and 2 finish (the default local cluster) and are pooled (6 platelets)."""
    out = tmp_path / "ens"
    out.mkdir()
    (out / "run_001").write_text("in the way")
    r = en.run_ensemble(scene, 3, output=out, progress=False, workers=2, log=lambda *a: None)
    assert [f["index"] for f in r["failed"]] == [1]
    assert "FileExistsError" in r["failed"][0]["error"] or "Error" in r["failed"][0]["error"]
    assert [m["index"] for m in r["members"]] == [0, 2]
    assert r["platelets_pooled"] == 6


def test_an_unfinished_run_resumes_from_its_checkpoint_bit_for_bit(scene, tmp_path, scheduler):
    """Run 0 stopped at half its duration (its end checkpoint there, as a killed run leaves
    one, and as a run of an earlier, shorter stage of the study ends: member.json at 2e-6 s);
    the ensemble continues it from that checkpoint and its file equals the file of an
    ensemble that ran it in one go, frame for frame, bit for bit."""
    whole = tmp_path / "whole"
    en.run_ensemble(scene, 1, scheduler=scheduler, output=whole, progress=False,
                    log=lambda *a: None)
    part = tmp_path / "part"
    ov = en.member_overrides(['time.duration="2e-6 s"'], 5, 1, en.DEFAULT_CHECKPOINT_S)
    half = en.run_member(str(scene), ov, str(part / "run_000"), 0)
    assert half["t"] == pytest.approx(2e-6)
    r = en.run_ensemble(scene, 1, scheduler=scheduler, output=part, progress=False,
                        log=lambda *a: None)
    assert r["members"][0]["resumed_from"].endswith("tiny_blood_step0000000020.ckpt.h5")
    with h5py.File(whole / "run_000/tiny_blood.h5") as a, \
            h5py.File(part / "run_000/tiny_blood.h5") as b:
        assert a["markers/X"].shape == b["markers/X"].shape == (5,) + a["markers/X"].shape[1:]
        assert np.array_equal(a["markers/X"][...], b["markers/X"][...])


def test_sigterm_stops_the_ensemble_as_ctrl_c_does_and_the_command_resumes(scene, tmp_path):
    """SIGTERM to the command (how a batch system, or a shell's background job, is stopped):
    exit code 130 with the resume hint, run 0 keeps the checkpoints it wrote; the same command
    then resumes run 0 from its newest checkpoint and finishes both runs. (Run 0 lasts 1.6e-2 s
    of flow, about 13 wall seconds here, so that it cannot finish in the shutdown window: at
    4e-3 s it did, on a fast machine, and there was nothing left to resume.)"""
    import os
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "ens"
    cmd = [sys.executable, "-m", "ibframe.cli", "ensemble", str(scene), "--runs", "2",
           "--workers", "1", "--output", str(out), "--no-progress", "--checkpoint-every", "1 s",
           "--set", 'time.duration="1.6e-2 s"', "--set", 'output.interval="2e-3 s"']
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while not list((out / "run_000").glob("*.ckpt.h5")) and time.time() - t0 < 120:
        time.sleep(0.2)
    assert list((out / "run_000").glob("*.ckpt.h5")), "no checkpoint within 120 s"
    os.kill(p.pid, signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert "rerun the same command to resume them" in err
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    agg = json.loads((out / "ensemble.json").read_text())
    assert agg["finished"] == 2
    m0 = next(m for m in agg["members"] if m["index"] == 0)
    assert m0["resumed_from"] is not None and m0["t"] == pytest.approx(1.6e-2, rel=1e-6)


def test_bad_arguments_are_refused_before_any_work(scene, tmp_path, monkeypatch):
    nopack = tmp_path / "nopack.toml"
    nopack.write_text(SCENE.split("[packing]")[0] + SCENE.split('preset = "reduced"')[1])
    for kwargs, match in (({"runs": 0}, "--runs 0: must be a whole number >= 1"),
                          ({"runs": 2, "seed": -1}, "--seed -1"),
                          ({"runs": 2, "workers": 0}, "--workers 0"),
                          ({"runs": 2, "average_from": 1.0}, "--average-from 1.0 s: must be")):
        with pytest.raises(IbframeError, match=match):
            en.run_ensemble(scene, output=tmp_path / "x", progress=False, **kwargs)
    with pytest.raises(SceneError, match=r"no \[packing\] table"):
        en.run_ensemble(nopack, 2, output=tmp_path / "y", progress=False)
    monkeypatch.setattr(en, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(IbframeError, match=r"--scheduler 'tcp://127.0.0.1:9': no Dask "
                                           r"scheduler answered within 1 s"):
        en.run_ensemble(scene, 2, scheduler="tcp://127.0.0.1:9", output=tmp_path / "z",
                        progress=False, log=lambda *a: None)
    assert not (tmp_path / "x").exists()


def test_a_scene_predicted_unstable_is_refused_before_dispatch_unless_forced(scene, tmp_path,
                                                                          monkeypatch, capsys):
    """The seed's stiff red cell at the tiny scene's dt (1e-7 s) is far above its explicit-IB
    limit: run_ensemble refuses it before any cluster starts or run folder is written, with the
    refusal `ibframe run` gives for the first run (Model.refusal of that run's own scene), its
    index and seed in front; the command exits 2 with it; with force the check is skipped and
    the dispatch is reached (here a stand-in that raises)."""
    import warnings

    from ibframe.cli import main
    from ibframe.scene import load_scene
    from ibframe.simulation import build
    ov = ['packing.preset="seed"']
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        first = build(load_scene(scene, overrides=en.member_overrides(
            ov, 5, 1, en.DEFAULT_CHECKPOINT_S))).model
    ref = first.refusal(str(scene))
    assert ref is not None and first.dt > first.predicted_unstable()["dt_s"]
    reached = []

    def no_cluster(*a):
        reached.append(a)
        raise RuntimeError("dispatch reached")
    monkeypatch.setattr(en, "_client", no_cluster)
    out = tmp_path / "ens"
    with pytest.raises(SceneError) as e:
        en.run_ensemble(scene, 2, overrides=ov, output=out, progress=False, log=lambda *a: None)
    assert str(e.value) == f"run 0 (seed 5): {ref}"
    assert "cells[" in ref and "--force" in ref
    assert not reached and not (out / "run_000").exists()
    capsys.readouterr()
    assert main(["ensemble", str(scene), "--runs", "2", "--set", ov[0], "--output", str(out),
                 "--no-progress"]) == 2
    assert "run 0 (seed 5): time.dt = 1e-07 s exceeds the estimated stability limit" in \
        capsys.readouterr().err
    with pytest.raises(RuntimeError, match="dispatch reached"):
        en.run_ensemble(scene, 2, overrides=ov, output=out, progress=False,
                        log=lambda *a: None, force=True)
    assert len(reached) == 1


def test_blood_without_platelets_still_writes_the_layer_and_its_series(tmp_path):
    """Red cells and no platelets: no histogram, but blood.h5 holds the series and
    blood_series.png is drawn; the layer is the file's own."""
    p = tmp_path / "rbc.toml"
    p.write_text(SCENE.replace("platelets = 3", "platelets = 0"))
    m = en.run_member(str(p), en.member_overrides([], 5, 1, None), str(tmp_path / "r"), 0)
    r = en.pool_runs([m["h5"]], output=tmp_path / "o")
    assert r["excess"] is None and r["platelets_pooled"] == 0
    s = blood_series(m["h5"])
    use = s["t"] >= 2e-6 - 1e-12
    assert r["cfl_membrane_um"]["mean"] == pytest.approx(
        np.mean([np.nanmean(s["cfl_membrane_bottom"][use]),
                 np.nanmean(s["cfl_membrane_top"][use])]) * 1e6, rel=1e-12)
    with h5py.File(tmp_path / "o" / "blood.h5") as f:
        assert "histogram" not in f
        np.testing.assert_array_equal(f["series/run_000/cfl_centres_bottom"][...],
                                      s["cfl_centres_bottom"])
    assert (tmp_path / "o" / "blood_series.png").stat().st_size > 1000
    assert not (tmp_path / "o" / "blood.png").exists()


def test_blood_reads_a_run_while_it_is_being_written(scene, tmp_path):
    """A callback of the run itself pools the run's file mid-run (the file open for writing,
    read in SWMR mode): the window ends at the last frame written then, and the layer equals
    the finished file's over the same frames."""
    import ibframe
    from ibframe.simulation import TimeInterval
    sim = ibframe.build(ibframe.load_scene(scene))
    seen = []

    def look(s):
        if s.solver.t > 2.5e-6 and not seen:
            seen.append(en.pool_runs([str(tmp_path / "o" / "tiny_blood.h5")],
                                     output=tmp_path / "mid"))
    sim.add_callback(look, TimeInterval(1e-6), "look")
    sim.run(progress=False, directory=tmp_path / "o")
    mid = seen[0]
    assert mid["window_s"][1] == pytest.approx(3e-6, rel=1e-6)      # frames 0..3 written
    done = en.pool_runs([str(tmp_path / "o" / "tiny_blood.h5")], average_from=1.5e-6,
                        output=tmp_path / "end")
    s = blood_series(tmp_path / "o" / "tiny_blood.h5")
    use = (s["t"] >= 1.5e-6 - 1e-12) & (s["t"] <= 3e-6 * (1 + 1e-9))
    assert mid["cfl_membrane_um"]["mean"] == pytest.approx(
        np.mean([np.nanmean(s["cfl_membrane_bottom"][use]),
                 np.nanmean(s["cfl_membrane_top"][use])]) * 1e6, rel=1e-12)
    assert done["window_s"][1] == pytest.approx(4e-6, rel=1e-6)


def test_blood_refuses_what_is_not_a_run_with_cells(tmp_path, capsys):
    """ibframe blood: a missing file, a file that is not HDF5, and a run without cells each get
    one line naming the file."""
    from ibframe.cli import main
    (tmp_path / "x.h5").write_text("not hdf5")
    with h5py.File(tmp_path / "flow.h5", "w") as f:
        f.attrs["scene"] = json.dumps({"name": "f", "domain": {"length": "10 um", "width":
                                       "10 um", "h": "1 um"}, "fluid": {"viscosity": "1 cP"},
                                       "time": {"dt": "1e-8 s", "duration": "1e-7 s"}})
        f.create_dataset("frames/time", data=np.zeros(1))
    for path, words in ((tmp_path / "none.h5", "no such file"),
                        (tmp_path / "x.h5", "not a run's output file"),
                        (tmp_path / "flow.h5", "a run without cells or without walls")):
        assert main(["blood", str(path)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith(f"error: {str(path)!r}: {words}")


def test_the_command_refuses_a_time_without_its_unit(scene, capsys):
    from ibframe.cli import main
    assert main(["ensemble", str(scene), "--runs", "2", "--checkpoint-every", "5"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --checkpoint-every '5': must be a time with its unit")
    assert main(["ensemble", str(scene), "--runs", "2", "--average-from", "1 m"]) == 2
    assert "--average-from '1 m': must be a time" in capsys.readouterr().err
