"""A tool people trust: threads on a busy machine, runs watched while they write, runs extended,
outputs that stay where they belong and never mismatch, and the CLI's own paths (version, list,
JSON, broken pipes, README commands)."""
import contextlib
import io
import json
import math
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

import ibframe
from ibframe import threads as th
from ibframe.cli import catalogue, json_text, main
from ibframe.errors import IbframeWarning
from tests.scenes import make_scene, scene_dict, write_toml as _write_toml

ROOT = Path(__file__).resolve().parents[1]


def cli(argv, cwd=None):
    """(exit code, stdout, stderr) of ``ibframe ARGV`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    old = os.getcwd()
    try:
        if cwd is not None:
            os.chdir(cwd)
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    finally:
        os.chdir(old)
    return rc, out.getvalue(), err.getvalue()


# --------------------------------------------------------------------------------------------
# threads
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("other, total, expected", [
    (0.0, 2, 2), (0.3, 2, 2), (0.7, 2, 1), (1.0, 2, 1), (1.9, 2, 1), (7.0, 2, 1),
    (0.0, 16, 16), (3.2, 16, 13), (15.9, 16, 1)])
def test_free_cores_are_the_cores_left_rounded_at_least_one(other, total, expected):
    assert th.free_cores(other, total) == expected


def test_load_meter_sees_a_busy_process():
    """A busy loop in another process keeps one core busy: the meter reads 0.6..1.2 cores
    (the lower bound leaves room for a machine shared with other work; the busy loop gets at
    least the core this test leaves idle while it sleeps)."""
    meter = th.LoadMeter()
    p = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)
        meter.other_cores()
        time.sleep(0.8)
        other = meter.other_cores()
    finally:
        p.kill()
        p.wait()
    assert 0.6 <= other <= th.cores() + 0.2


def test_governor_follows_the_load_and_an_lbm_run_does_not_change(monkeypatch):
    """The governor drops to the cores left free when another process takes one and climbs
    back when it goes; an LBM run whose thread count changed is bitwise the run on a fixed
    count (its kernels do not depend on the count)."""
    import numba
    if th.cores() < 2:
        pytest.skip("needs 2 cores")
    # threads fixed at 2, so that only this test's governor (with its scripted load) acts
    sc = make_scene("couette", time={"duration": "4e-5 s"}, machine={"threads": 2})
    fixed = ibframe.build(make_scene("couette", time={"duration": "4e-5 s"},
                                     machine={"threads": 1}))
    fixed.run(progress=False, output=False)
    sim = ibframe.build(sc)
    readings = iter([1.0, 1.0, 0.0] + [0.0] * 1000)
    gov = th.ThreadGovernor(total=2)
    gov.meter.other_cores = lambda: next(readings)
    from ibframe.simulation import IterationInterval
    numba.set_num_threads(2)
    sim.add_callback(gov, IterationInterval(100))
    sim.run(progress=False, output=False)
    assert gov.changes[0][1:] == (1, 1.0) and gov.changes[1][1:] == (2, 0.0)
    np.testing.assert_array_equal(sim.solver.fields()["velocity"],
                                  fixed.solver.fields()["velocity"])


def test_threads_beyond_the_cores_and_bad_threads_flag_are_one_line_errors(tmp_path):
    path = tmp_path / "s.toml"
    _write_toml(path, scene_dict("couette", machine={"threads": th.cores() + 1}))
    rc, _, err = cli(["run", str(path), "--no-progress", "--output", str(tmp_path / "o")])
    assert rc == 2 and err.strip() == (f"error: machine.threads = {th.cores() + 1}: this "
                                       f"machine has {th.cores()} core(s); use 0 (automatic) "
                                       f"or 1..{th.cores()}")
    rc, _, err = cli(["run", str(path), "--threads", "-1"])
    assert rc == 2 and err.count("\n") == 1 and "--threads" in err and "0 (automatic)" in err
    assert not (tmp_path / "o").exists()


# --------------------------------------------------------------------------------------------
# runs: header, estimate, extension, legs, reruns, live readers
# --------------------------------------------------------------------------------------------

def test_header_says_where_a_run_that_is_not_whole_steps_ends(tmp_path):
    """2.05e-5 s at dt = 1e-7 s is 205 steps; 2.04e-5 s is 204 steps; 2.045e-5 s is 204.5
    steps: the run takes 205 and ends at 2.05e-5 s, and the header says so."""
    path = _write_toml(tmp_path / "s.toml",
                       scene_dict("couette", time={"duration": "2.045e-5 s"},
                                  output={"interval": "1e-5 s"}))
    rc, out, _ = cli(["run", str(path), "--no-progress", "--output", str(tmp_path / "o")])
    assert rc == 0
    assert ("205 steps of 1e-07 s to t = 2.05e-05 s (time.duration = 2.045e-05 s is 204.5 "
            "steps: the run ends at the next whole step)") in out
    # frames at 0, 1e-5, 2e-5 s and the end: the estimate printed is the count written
    m = re.search(r"output: (\d+) frames, about ([0-9.]+) (kB|MB)", out)
    with h5py.File(tmp_path / "o" / "c.h5") as f:
        n = f["frames/time"].shape[0]
    assert m and int(m.group(1)) == n == 4


def test_output_estimate_matches_what_a_run_writes(tmp_path):
    """frames exactly; bytes within 25 % of the HDF5 file plus one checkpoint (HDF5's own
    metadata is the difference)."""
    from tests.test_cells_scene import PLT, RBC, scene as cells_scene
    sim = ibframe.build(ibframe.load_scene(cells_scene([RBC, PLT],
                                                       output={"interval": "5e-8 s"})))
    frames, size = sim.output_estimate()
    sim.run(progress=False, directory=tmp_path)
    h5 = tmp_path / "cells.h5"
    with h5py.File(h5) as f:
        assert f["frames/time"].shape[0] == frames
    written = h5.stat().st_size + sum(p.stat().st_size for p in tmp_path.glob("*.ckpt.h5")) \
        / max(1, len(list(tmp_path.glob("*.ckpt.h5"))))
    assert size == pytest.approx(written, rel=0.25)


def test_large_output_is_warned_about_before_the_run(tmp_path, monkeypatch):
    import ibframe.cli as C
    monkeypatch.setattr(C, "LARGE_OUTPUT_BYTES", 1000)
    path = _write_toml(tmp_path / "s.toml", scene_dict("couette"))
    rc, _, err = cli(["run", str(path), "--no-progress", "--output", str(tmp_path / "o")])
    assert rc == 0
    assert re.search(r"warning: the output will be about [0-9.]+ kB \(11 frames\), more than "
                     r"1 kB; raise output.interval", err)


def _frames(path):
    with h5py.File(path) as f:
        return {k: f["frames"][k][...] for k in f["frames"]}, float(f.attrs["wall_seconds"])


@pytest.mark.parametrize("solver", ["lbm", "fftns"])
def test_restart_with_a_longer_duration_extends_the_run_bit_for_bit(solver, tmp_path):
    """A finished run of 2e-5 s extended to 3e-5 s from its end checkpoint equals a run of
    3e-5 s frame for frame (one thread); its wall_seconds is both legs'."""
    over = dict(output={"interval": "5e-6 s"}, machine={"threads": 1})
    long_ = ibframe.build(make_scene("couette", solver, time={"duration": "3e-5 s"}, **over))
    long_.run(progress=False, directory=tmp_path / "a")
    first = ibframe.build(make_scene("couette", solver, **over))
    r1 = first.run(progress=False, directory=tmp_path / "b")
    assert r1.checkpoint is not None and r1.checkpoint.name == "c_step0000000200.ckpt.h5"
    second = ibframe.build(make_scene("couette", solver, time={"duration": "3e-5 s"}, **over))
    r2 = second.run(progress=False, directory=tmp_path / "b", restart=r1.checkpoint)
    fa, _ = _frames(tmp_path / "a" / "c.h5")
    fb, wall = _frames(tmp_path / "b" / "c.h5")
    for k in fa:
        np.testing.assert_array_equal(fa[k], fb[k], err_msg=k)
    assert len(fa["time"]) == 7
    # leg 1 up to its end checkpoint, then leg 2
    assert wall == pytest.approx(r2.wall_seconds_total, rel=1e-9)
    # leg 1 counts up to its end checkpoint, a part of its whole wall time (how large a part
    # depends on the machine's load, so only the order is asserted)
    assert r2.wall_seconds < r2.wall_seconds_total <= r2.wall_seconds + r1.wall_seconds + 1e-9
    with h5py.File(tmp_path / "b" / "c.h5") as f:
        assert json.loads(f.attrs["scene"])["time"]["duration"].startswith("3e-05")


def test_restart_refuses_a_shorter_duration_than_the_checkpoint(tmp_path):
    r = ibframe.build(make_scene("couette")).run(progress=False, directory=tmp_path)
    short = ibframe.build(make_scene("couette", time={"duration": "1e-5 s"}))
    with pytest.raises(ibframe.SceneError, match=r"the checkpoint is at t = 2e-05 s, after the "
                       r"end of the run \(time.duration = 1e-05 s\)"):
        short.run(progress=False, directory=tmp_path, restart=r.checkpoint)


def test_a_rerun_replaces_the_earlier_runs_files_and_keeps_others(tmp_path):
    ibframe.build(make_scene("couette", output={"profile_plot": True})).run(
        progress=False, directory=tmp_path)
    stale = [tmp_path / n for n in ("c_speed_t0.010ms.png", "c_speed.gif", "c_cells.png",
                                    "c_step0000000999.ckpt.h5")]
    for p in stale:
        p.write_bytes(b"old")
    keep = [tmp_path / "notes.txt", tmp_path / "cc.h5", tmp_path / "c-other.png"]
    for p in keep:
        p.write_bytes(b"mine")
    before = (tmp_path / "c.h5").stat().st_mtime_ns
    ibframe.build(make_scene("couette", time={"duration": "1e-5 s"})).run(
        progress=False, directory=tmp_path)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)
    assert (tmp_path / "c.h5").stat().st_mtime_ns >= before
    assert sorted(p.name for p in tmp_path.glob("c_step*.ckpt.h5")) == \
        ["c_step0000000100.ckpt.h5"]
    with h5py.File(tmp_path / "c.h5") as f:            # the new run's file, whole
        assert f["frames/time"][-1] == pytest.approx(1e-5)


_LIVE = """
import sys
import ibframe
from tests.scenes import make_scene
sc = make_scene("couette", name="live", time={"duration": "1 s"}, output={"interval": "2e-6 s"},
                machine={"threads": 1})
ibframe.build(sc).run(progress=False, directory=sys.argv[1])
"""


def test_a_second_process_reads_the_frames_of_a_run_while_it_writes(tmp_path):
    """The run writes in SWMR mode: this process (the reader) sees its frames grow, each frame
    listed in /frames/time complete, and ``ibframe plot`` draws the frames so far."""
    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-c", _LIVE, str(out)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        h5 = out / "live.h5"
        seen = []
        deadline = time.time() + 120
        while time.time() < deadline and len(set(seen)) < 3:
            time.sleep(0.2)
            if not h5.exists():
                continue
            try:
                with h5py.File(h5, "r", swmr=True) as f:
                    t = f["frames/time"]
                    t.refresh()
                    n = t.shape[0]
                    u = f["frames/velocity"]
                    u.refresh()
                    if n >= 2:
                        assert u.shape[0] >= n
                        last = u[n - 1]
                        # a frame listed is written: the moving wall's shear has reached it
                        assert np.all(np.isfinite(last)) and np.abs(last[0]).max() > 0
                        seen.append(n)
            except (OSError, KeyError):
                continue        # the file, or its frames group, is being created
        assert len(set(seen)) >= 3 and seen == sorted(seen)
        rc, out_, err = cli(["plot", str(h5), "--output", str(tmp_path / "fig")])
        assert rc == 0, err
        assert len(list((tmp_path / "fig").glob("live_speed_t*.png"))) >= 2
        assert p.poll() is None          # the run was still going
        # a second run into the same file is refused, and the first one's file is kept
        second = ibframe.build(make_scene("couette", name="live", machine={"threads": 1}))
        with pytest.raises(ibframe.SimulationError, match=r"is being written by another run "
                           rf"\(process {p.pid}\); give this run another output.name"):
            second.run(progress=False, directory=out)
        assert h5.exists() and p.poll() is None
    finally:
        p.kill()
        p.wait()


# --------------------------------------------------------------------------------------------
# the CLI's own paths
# --------------------------------------------------------------------------------------------

def test_version_names_the_package_and_revision():
    r = subprocess.run([sys.executable, "-m", "ibframe.cli", "--version"], capture_output=True,
                       text=True, cwd=ROOT)
    from ibframe.io import package_version
    assert r.returncode == 0 and r.stdout.startswith(f"ibframe {package_version()} (git ")


def test_list_names_everything_registered_with_one_line_each():
    from ibframe.delta import DELTA_KERNELS
    from ibframe.registry import BENCHMARKS, CASES, available, available_solvers
    from ibframe.stepping import available_schemes
    cat = catalogue()
    flat = {name: line for items in cat.values() for name, line in items.items()}
    want = (available_solvers() + available_schemes() + list(DELTA_KERNELS) + available(CASES)
            + available(BENCHMARKS) + ["bgk", "trt", "rbc", "platelet", "ellipse", "couette",
                                       "wall_shear_rate", "pressure", "body_force", "none"])
    for name in want:
        assert name in flat and 10 < len(flat[name]) and "\n" not in flat[name], name
    rc, out, _ = cli(["list"])
    assert rc == 0 and all(re.search(rf"^  {re.escape(n)}\s", out, re.M) for n in want)


def test_json_output_is_standard_json():
    text = json_text({"a": float("nan"), "b": [1.0, float("inf")], "c": np.float64(2.5),
                      "d": np.arange(3), "e": (np.int64(4), None), "f": Path("x")})
    assert json.loads(text) == {"a": None, "b": [1.0, None], "c": 2.5, "d": [0, 1, 2],
                                "e": [4, None], "f": "x"}
    assert "NaN" not in text and "Infinity" not in text


def test_output_piped_into_head_ends_quietly_and_the_run_still_writes(tmp_path):
    """The reader goes after the first line: no traceback, exit code 0, the run's files whole."""
    path = _write_toml(tmp_path / "s.toml", scene_dict("couette"))
    p = subprocess.Popen([sys.executable, "-m", "ibframe.cli", "run", str(path), "--output",
                          str(tmp_path / "o"), "--no-progress"], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.readline()
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait(timeout=120) == 0 and "Traceback" not in err and "BrokenPipe" not in err
    with h5py.File(tmp_path / "o" / "c.h5") as f:
        assert f["frames/time"][-1] == pytest.approx(2e-5)


def test_usage_errors_are_one_line():
    rc, _, err = cli(["run"])
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error: ")
    rc, _, err = cli(["frobnicate"])
    assert rc == 2 and err.count("\n") == 1 and "invalid choice" in err


def test_a_thin_cell_is_warned_about():
    from tests.test_cells_scene import scene as cells_scene
    plt = {"kind": "platelet", "center": ["8 um", "8 um"]}
    sc = ibframe.load_scene(cells_scene([plt], domain={"h": "1 um"}))
    with pytest.warns(IbframeWarning, match=r"cells\[0\]: thinner than the delta "
                      r"kernel's support \(1.9\d um < 4 h = 4 um"):
        ibframe.build(sc)


# --------------------------------------------------------------------------------------------
# the README's commands
# --------------------------------------------------------------------------------------------

def readme_commands(long: bool = True) -> list:
    """Every ``ibframe ...`` command line of the README's shell blocks (comments stripped);
    ``long=False`` leaves out the lines whose comment starts with ``long:`` (runs of tens of
    minutes that the slow suite does not repeat; their measured time is in that comment)."""
    text = (ROOT / "README.md").read_text()
    cmds = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.splitlines():
            if not long and "# long:" in line:
                continue
            line = line.split("  #")[0].strip()
            for part in line.split("&&"):
                part = part.strip()
                if part.startswith("ibframe "):
                    cmds.append(part)
    return cmds


def test_readme_lists_every_case_and_benchmark():
    from ibframe.registry import BENCHMARKS, CASES, available
    cmds = readme_commands()
    for name in available(CASES):
        assert any(c.startswith(f"ibframe validate {name} ")
                   or (name == "compare" and c.startswith("ibframe compare ")) for c in cmds), name
    for name in available(BENCHMARKS):
        assert any(c.startswith(f"ibframe bench {name}") for c in cmds), name


@pytest.mark.parametrize("cmd", readme_commands())
def test_readme_command_parses(cmd, tmp_path):
    """Each README command names a real subcommand, scene file, case or benchmark and options
    that its parser takes (run: the scene loads and builds; validate / bench: the options
    parse). That the long ones also run is the slow test below."""
    from ibframe.registry import BENCHMARKS, CASES, lookup
    from ibframe.scene import load_scene
    argv = shlex.split(cmd)[1:]
    args = ibframe.cli.make_parser().parse_args(argv)
    if args.command == "run":
        over = list(args.set or [])
        ibframe.build(load_scene(ROOT / args.scene, overrides=over, solver=args.solver))
    elif args.command == "plan":
        load_scene(ROOT / args.scene, overrides=list(args.set or []))
    elif args.command in ("validate", "bench", "compare"):
        group = BENCHMARKS if args.command == "bench" else CASES
        name = {"validate": getattr(args, "case", None), "bench": getattr(args, "name", None),
                "compare": "compare"}[args.command]
        app = lookup(group, name)
        values = ibframe.cli._flag_values(args.options, cmd)
        if args.command == "compare":
            values["scene"] = str(ROOT / args.scene)
        for k in ("json", "png", "no_progress"):
            values.pop(k, None)
        app.parse(values)


@pytest.mark.slow
@pytest.mark.parametrize("cmd", [c for c in readme_commands(long=False)
                                 if c.startswith("ibframe validate")])
def test_readme_validate_command_runs(cmd, tmp_path):
    """Each README validation command runs to its end (the JSON is written under tmp_path),
    except those marked ``# long:`` (each is parsed by the fast test above)."""
    argv = shlex.split(cmd)[1:]
    if "--json" in argv:
        i = argv.index("--json")
        argv[i + 1] = str(tmp_path / Path(argv[i + 1]).name)
    else:
        argv += ["--json", str(tmp_path / "out.json")]
    rc, out, err = cli(argv + ["--no-progress"], cwd=tmp_path)
    assert rc == 0, err
    res = json.loads(next(tmp_path.glob("*.json")).read_text())
    assert res and all(not (isinstance(v, float) and math.isnan(v)) for v in res.values())


def test_readme_synopsis_matches_the_cli():
    """Every subcommand of the parser is in the README's synopsis with every one of its
    options, and the synopsis names no option the parser does not have."""
    import argparse
    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Command line\n\n```text\n(.*?)```", text, re.S).group(1)
    parser = ibframe.cli.make_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    lines = {}
    current = None
    for line in block.splitlines():
        m = re.match(r"ibframe (\S+)", line)
        if m:
            current = m.group(1)
        if current:
            lines.setdefault(current, []).append(line.split("#")[0])
    assert set(sub.choices) <= set(lines), set(sub.choices) - set(lines)
    for name, p in sub.choices.items():
        have = {o for a in p._actions for o in a.option_strings if o not in ("-h", "--help")}
        syn = " ".join(lines[name])
        named = set(re.findall(r"(--[a-z][a-z-]*)", syn))
        assert have <= named, (name, have - named)
        if name not in ("validate", "bench", "compare"):   # they take the case's options too
            assert named <= have, (name, named - have)
    assert "--version" in lines


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished couette run (lbm): (scene file, output folder, its end checkpoint)."""
    d = tmp_path_factory.mktemp("fin")
    path = _write_toml(d / "c.toml", scene_dict("couette"))
    rc, _, err = cli(["run", str(path), "--no-progress", "--output", str(d / "o")])
    assert rc == 0, err
    return path, d / "o", next((d / "o").glob("c_step*.ckpt.h5"))


@pytest.mark.parametrize("extra, message", [
    (["--restart", "{out}/c.h5"], "error: --restart '{out}/c.h5': is a run's output file, not "
     "a checkpoint (checkpoints are <name>_step<N>.ckpt.h5 beside it)"),
    (["--restart", "{out}/none.ckpt.h5"], "error: --restart '{out}/none.ckpt.h5': no such file "
     "(a checkpoint is a file <name>_step<N>.ckpt.h5 beside the output)"),
    (["--restart", "{out}/trunc.ckpt.h5"], "error: --restart '{out}/trunc.ckpt.h5': not a "
     "readable ibframe checkpoint"),
    (["--restart", "{ck}", "--solver", "fftns"], "error: --restart '{ck}': the checkpoint is of "
     "a run on the 'lbm' solver, this scene runs on 'fftns'"),
    (["--restart", "{ck}", "--set", "time.duration='1e-5 s'"], "error: --restart '{ck}': the "
     "checkpoint is at t = 2e-05 s, after the end of the run (time.duration = 1e-05 s)"),
    (["--restart", "{ck}", "--set", "fluid.viscosity='2 cP'"], "error: --restart '{ck}': the "
     "checkpoint is of a different scene (differs in: fluid.viscosity)"),
    (["--set", "time.dt=abc"], "error: time.dt = \"abc\": cannot read 'abc' as a time"),
    (["--set", "nosuch"], "error: --set 'nosuch': expected section.key=value"),
    (["--threads", "x"], "error: ibframe run: argument --threads: 'x': must be 0 (automatic)"),
    (["--output", "{out}/c.h5/sub"], "error: output file '{out}/c.h5/sub/c.h5': cannot be "
     "written"),
])
def test_run_paths_are_one_line_errors(finished_run, extra, message, tmp_path):
    scene, out, ck = finished_run
    trunc = out / "trunc.ckpt.h5"
    trunc.write_bytes(ck.read_bytes()[:3000])
    before = {p: p.stat().st_mtime_ns for p in out.iterdir()}
    argv = ["run", str(scene), "--no-progress"] + [a.format(out=out, ck=ck) for a in extra]
    if "--output" not in extra:
        argv += ["--output", str(out)]
    rc, _, err = cli(argv)
    assert rc == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(message.format(out=out, ck=ck)), err
    trunc.unlink()
    assert {p: p.stat().st_mtime_ns for p in out.iterdir()} == \
        {p: t for p, t in before.items() if p != trunc}          # nothing written or removed


def test_a_scene_file_that_is_an_hdf5_file_says_so(finished_run):
    _, out, _ = finished_run
    rc, _, err = cli(["run", str(out / "c.h5")])
    assert rc == 2 and "is an HDF5 file (a run's output or a checkpoint), not a TOML scene" in err


def test_an_interrupted_validation_says_how_to_rerun_it_and_leaves_nothing(tmp_path):
    import signal
    p = subprocess.Popen([sys.executable, "-m", "ibframe.cli", "validate", "poiseuille",
                          "--resolutions", "32,64,128,256", "--no-progress", "--json",
                          str(tmp_path / "p.json")], cwd=tmp_path, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    time.sleep(6.0)
    assert p.poll() is None
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    assert err.strip().splitlines()[-1] == (
        "error: validate poiseuille: interrupted (a validation keeps no partial results or "
        "checkpoints); rerun it with: ibframe validate poiseuille --resolutions 32,64,128,256 "
        f"--no-progress --json {tmp_path / 'p.json'}")
    assert "Traceback" not in err
    assert not list(tmp_path.rglob("*.ckpt.h5")) and not (tmp_path / "p.json").exists()


def test_readme_figures_match_the_example_files():
    """What the README says of each example file is what the file holds: the demo's 50 um
    channel at 1100 1/s and its outputs; the 40 % scene's size, grid, shear rate, cell counts,
    steps and dt; the Scenes section's sample values."""
    from ibframe.scene import load_scene, steps_of
    text = " ".join((ROOT / "README.md").read_text().split())
    demo = load_scene(ROOT / "examples" / "poiseuille.toml")
    assert demo.domain.width == pytest.approx(50e-6) and demo.flow.wall_shear_rate == 1100
    assert "writes `results/poiseuille.h5` and `results/poiseuille_profile.png`" in text
    m = re.search(r"`examples/whole_blood_40.toml` is the seed's 40 % scene \((\d+) x (\d+) um, "
                  r"h = 1/(\d+) um, (\d+) 1/s\): it packs (\d+) red cells and (\d+) platelets and "
                  r"runs ([\d,]+) steps at dt = ([\d.e-]+) s", text)
    assert m, "the README's sentence on whole_blood_40.toml changed: update this test"
    W, L, inv_h, rate, n_rbc, n_plt, steps, dt = m.groups()
    wb = load_scene(ROOT / "examples" / "whole_blood_40.toml")
    assert (wb.domain.width, wb.domain.length) == (pytest.approx(float(W) * 1e-6),
                                                   pytest.approx(float(L) * 1e-6))
    assert wb.domain.h == pytest.approx(1e-6 / float(inv_h))
    assert wb.flow.wall_shear_rate == float(rate) and wb.packing.platelets == int(n_plt)
    assert wb.time.dt == pytest.approx(float(dt))
    assert steps_of(wb)[0] == int(steps.replace(",", ""))
    sim = ibframe.build(wb)
    kinds = [c.kind for c in sim.scene.cells]
    assert kinds.count("rbc") == int(n_rbc) and kinds.count("platelet") == int(n_plt)
    # the Scenes section's sample: the demo's values where it shows the same keys
    sample = re.search(r"```toml\n(name = \"poiseuille\".*?)```", (ROOT / "README.md").read_text(),
                       re.S).group(1)
    import tomllib
    raw = tomllib.loads(sample)
    for section in ("domain", "fluid", "flow", "time"):
        for key, value in raw[section].items():
            got = getattr(getattr(load_scene(raw), section), key)
            assert got == getattr(getattr(demo, section), key), (section, key, value)


def test_an_interruption_is_not_a_blow_up():
    """A stability trial counts a SimulationError as 'unstable': Ctrl-C must not be one."""
    from ibframe.errors import IbframeError, SimulationError
    from ibframe.simulation import Interrupted
    assert issubclass(Interrupted, IbframeError) and not issubclass(Interrupted, SimulationError)


def test_an_interrupted_stability_bisection_stops_and_writes_nothing(tmp_path):
    """Ctrl-C during `validate stiff-membrane` (whose trials take blow-ups as results) exits
    130 with the rerun line and no JSON, not a wrong limit with exit 0."""
    import signal
    import threading
    p = subprocess.Popen([sys.executable, "-m", "ibframe.cli", "validate", "stiff-membrane",
                          "--steps", "8000", "--json", str(tmp_path / "s.json")],
                         cwd=tmp_path,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    # wait for the progress bar (the trials have begun; a loaded machine may take many seconds
    # to import), then interrupt
    err_parts, started = [], threading.Event()

    def read_err():
        while True:
            c = p.stderr.read(1)
            if not c:
                return
            err_parts.append(c)
            if "%" in c:
                started.set()
    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    assert started.wait(120), "".join(err_parts)
    time.sleep(1.0)
    assert p.poll() is None
    p.send_signal(signal.SIGINT)
    out = p.stdout.read()
    p.wait(timeout=120)
    reader.join(10)
    err = "".join(err_parts)
    assert p.returncode == 130, (out, err)
    assert "rerun it with: ibframe validate stiff-membrane --steps 8000" in err
    assert not (tmp_path / "s.json").exists() and "limit" not in out


def test_restart_continues_in_the_checkpoints_folder_and_refuses_another_runs_file(tmp_path):
    """Without --output a restart appends to the run beside its checkpoint; given a folder
    whose file is another run's (here: a shorter run of the same scene), it refuses."""
    path = _write_toml(tmp_path / "s.toml", scene_dict("couette", output={"interval": "5e-6 s"}))
    rc, _, err = cli(["run", str(path), "--no-progress", "--output", str(tmp_path / "a")])
    assert rc == 0, err
    ck = tmp_path / "a" / "c_step0000000200.ckpt.h5"
    rc, _, err = cli(["run", str(path), "--no-progress", "--output", str(tmp_path / "b"),
                      "--set", "time.duration='5e-6 s'"])
    assert rc == 0, err
    rc, _, err = cli(["run", str(path), "--no-progress", "--restart", str(ck), "--output",
                      str(tmp_path / "b"), "--set", "time.duration='3e-5 s'"])
    assert rc == 2 and "is not the one this checkpoint's run wrote (it has 2 frames, the " \
        "checkpoint's run had written 5)" in err
    rc, _, err = cli(["run", str(path), "--no-progress", "--restart", str(ck), "--set",
                      "time.duration='3e-5 s'"], cwd=tmp_path / "b")
    assert rc == 0, err
    with h5py.File(tmp_path / "a" / "c.h5") as f:
        assert len(f["frames/time"]) == 7
    assert not (tmp_path / "b" / "results").exists()


def test_python_api_wrong_types_name_the_argument():
    from ibframe.scene import load_scene
    sc = make_scene("couette")
    with pytest.raises(TypeError, match=r"Model\(scene\): scene must be a Scene"):
        ibframe.Model("couette.toml")
    with pytest.raises(ibframe.SceneError, match="source must be a path to a TOML file, a dict "
                       "or a Scene, got int"):
        load_scene(42)
    with pytest.raises(ibframe.SceneError, match="overrides: must be a list of"):
        load_scene(sc, overrides="time.dt=3")
    assert load_scene(sc) is sc
    assert load_scene(sc, overrides=["time.duration='1e-5 s'"]).time.duration == 1e-5
    sim = ibframe.build(sc)
    for bad in (float("nan"), float("inf"), "1 ms"):
        with pytest.raises(ValueError, match="until must be a finite number of seconds"):
            sim.run(until=bad, output=False, progress=False)
    with pytest.raises(TypeError, match="func must be callable"):
        sim.add_callback(5, ibframe.simulation.IterationInterval(1))


def test_a_hematocrit_that_rounds_to_no_cell_is_warned_about():
    sc = ibframe.load_scene(scene_dict("channel", packing={"hematocrit": 0.001}))
    with pytest.warns(IbframeWarning, match=r"packing.hematocrit = 0.001 rounds to 0 red cells"):
        ibframe.build(sc)


@pytest.mark.parametrize("extra, message", [
    (["--png", "x.txt"], "error: validate poiseuille: --png 'x.txt': must name a .png file"),
    (["--png", "x.png", "--json", "x.png"], "--png 'x.png': the same file as --json"),
])
def test_validate_figure_paths_are_checked_before_any_work(extra, message, tmp_path):
    rc, _, err = cli(["validate", "poiseuille", "--resolutions", "8,16", "--no-progress"]
                     + extra, cwd=tmp_path)
    assert rc == 2 and message.split("error: validate poiseuille: ")[-1] in err
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("extra, allowed", [(["--dpi", "100000"], "from 30 to 1200"),
                                            (["--fps", "0"], "from 1 to 60")])
def test_plot_numbers_have_bounds(finished_run, extra, allowed, tmp_path):
    _, out, _ = finished_run
    rc, _, err = cli(["plot", str(out / "c.h5"), "--output", str(tmp_path / "f")] + extra)
    assert rc == 2 and allowed in err and err.count("\n") == 1
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize("cut", [5000, 20000, 60000])
def test_plot_refuses_a_truncated_run_file(finished_run, cut, tmp_path):
    _, out, _ = finished_run
    t = tmp_path / "t.h5"
    t.write_bytes((out / "c.h5").read_bytes()[:cut])
    rc, _, err = cli(["plot", str(t), "--output", str(tmp_path / "f")])
    assert rc == 2 and err.count("\n") == 1 and ("truncated" in err or "damaged" in err), err
    assert not (tmp_path / "f").exists()
