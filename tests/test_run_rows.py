"""RunRows (validation.base): the finished runs of a many-run case are kept as they end and read
back by a rerun with the same file, so a killed sweep resumes instead of starting over."""
import json

import pytest

from validation.base import RunRows
from validation.cases import _cell_motion as cm
from validation.cases import rbc_regimes


def test_rows_are_kept_and_read_back_by_key(tmp_path):
    f = tmp_path / "rows.jsonl"
    kept = RunRows(str(f))
    kept.put({"K": 4.0, "points": 30}, {"inclination_deg": 16.7, "series": (1.0, 2.0)})
    kept.put({"K": 0.8, "points": 30}, {"inclination_deg": 13.5})
    with open(f, "a") as fh:                      # a line cut short by a kill
        fh.write('{"key": {"K": 0.16}, "row": {"incl')
    again = RunRows(str(f))
    assert again.get({"points": 30, "K": 4.0}) == {"inclination_deg": 16.7, "series": [1.0, 2.0]}
    assert again.get({"K": 0.8, "points": 30}) == {"inclination_deg": 13.5}
    assert again.get({"K": 0.16}) is None         # the cut line is not a result
    assert again.get({"K": 4.0, "points": 40}) is None
    assert again.reused == 2
    assert len(f.read_text().splitlines()) == 3
    assert RunRows(None).get({"K": 4.0}) is None



def test_rows_kept_before_a_setting_existed_match_its_default_only(tmp_path):
    """A row kept before ``scheme`` was a setting ran at its default: a run at the default
    reads it back, a run at another value does not."""
    f = tmp_path / "rows.jsonl"
    RunRows(str(f)).put({"run": {"K": 4.0}, "steps": 10}, {"inclination_deg": 17.1})
    kept = RunRows(str(f), added={"scheme": "explicit"})
    assert kept.get({"run": {"K": 4.0, "scheme": "explicit"}, "steps": 10}) == \
        {"inclination_deg": 17.1}
    assert kept.get({"run": {"K": 4.0, "scheme": "implicit"}, "steps": 10}) is None
    assert RunRows(str(f)).get({"run": {"K": 4.0, "scheme": "explicit"}, "steps": 10}) is None


def test_a_rerun_of_rbc_regimes_reads_its_runs_back(tmp_path, monkeypatch):
    """Two tiny runs (10 points, strain 0.05), then the same command again: no simulation is
    made (run_cell would raise) and the rows are the same."""
    f = tmp_path / "rows.jsonl"
    o = rbc_regimes.Options(bending_moduli=(2e-12, 1e-10), shear_rates=(1200.0,), strain=0.05,
                            points=10, threads=1, rows=str(f))
    first = rbc_regimes.run(o)
    assert first["runs_read_back"] == 0
    assert len(f.read_text().splitlines()) == 2

    def no_run(*a, **k):
        raise AssertionError("a kept run was made again")

    monkeypatch.setattr(cm, "run_cell", no_run)
    second = rbc_regimes.run(o)
    assert second["runs_read_back"] == 2
    strip = lambda rows: json.loads(json.dumps(rows, default=float))  # noqa: E731
    for a, b in zip(strip(first["runs"]), second["runs"]):
        assert a["regime"] == b["regime"]
        assert a["turned_deg"] == pytest.approx(b["turned_deg"], rel=0, abs=0)
        assert a["steps"] == b["steps"]


def test_regime_map_lists_the_points_the_solvers_classify_differently(tmp_path):
    """validation/regime_map.py: two synthetic results, one point differs; the figure is
    written and the disagreement printed."""
    import subprocess
    import sys
    from pathlib import Path

    from validation import regime_map

    def res(solver, regimes):
        return {"case": "rbc-regimes", "solver": solver, "sui_transition_dyn_cm": 3e-11,
                "runs": [{"bending_modulus_dyn_cm": eb, "shear_rate_1_s": 1200.0, "regime": r}
                         for eb, r in zip((2e-12, 1e-10), regimes)]}
    a, b = res("lbm", ("tank-treading", "tumbling")), res("fftns", ("tank-treading",
                                                                  "tank-treading"))
    assert regime_map.disagreements([a, b]) == [(1e-10, 1200.0, {"lbm": "tumbling",
                                                                  "fftns": "tank-treading"})]
    pa, pb = tmp_path / "a.json", tmp_path / "b.json"
    pa.write_text(json.dumps(a))
    pb.write_text(json.dumps(b))
    r = subprocess.run([sys.executable, str(Path(regime_map.__file__)), str(pa), str(pb),
                        "--png", str(tmp_path / "m.png")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    assert "E_B = 1e-10 dyn cm, 1200 1/s: lbm tumbling, fftns tank-treading" in r.stdout
    assert (tmp_path / "m.png").stat().st_size > 5000


def test_rows_made_under_scene_overrides_are_kept_apart(tmp_path):
    """A run made with ``--set`` (scene_overrides) is another run: its row is not read back
    without the same overrides, nor a plain row under them."""
    from ibframe.scene import scene_overrides
    path = tmp_path / "rows.jsonl"
    RunRows(path).put({"a": 1}, {"x": 1})
    with scene_overrides(['ib.delta="cosine4"']):
        rows = RunRows(path)
        assert rows.get({"a": 1}) is None
        rows.put({"a": 1}, {"x": 2})
        assert RunRows(path).get({"a": 1}) == {"x": 2}
    assert RunRows(path).get({"a": 1}) == {"x": 1}


def test_fft_rows_kept_before_the_grid_entry_are_collocated_runs(tmp_path):
    """solver_settings puts the FFT grid in the key: a row kept without it (collocated, the
    default until 2026-12-24) is read back under --set fftns.grid=collocated only, not as a run
    on today's default grid (mac); LBM keys are left as they were."""
    from ibframe.scene import scene_overrides
    from validation.base import SOLVER_SETTINGS_ADDED, solver_settings
    path = tmp_path / "rows.jsonl"
    RunRows(path).put({"solver": "fftns", "a": 1}, {"x": 1})
    rows = RunRows(path, added=SOLVER_SETTINGS_ADDED)
    assert solver_settings("fftns") == {"fftns_grid": "mac"} and solver_settings("lbm") == {}
    assert rows.get({"solver": "fftns", "a": 1, **solver_settings("fftns")}) is None
    with scene_overrides(["fftns.grid=collocated"]):
        key = {"solver": "fftns", "a": 1, **solver_settings("fftns")}
        assert RunRows(path, added=SOLVER_SETTINGS_ADDED).get(key) == {"x": 1}
