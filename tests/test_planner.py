"""ibframe plan (ibframe.planner) and ``ibframe run``'s refusal of a scene predicted unstable."""
import json
import math
import subprocess
import sys

import pytest

import ibframe
from ibframe.planner import SAFE_FRACTION, capillary_numbers, flow_numbers, plan
from ibframe.registry import available_solvers
from ibframe.stepping import available_schemes

from .scenes import scene_dict, write_toml

PLATELET = {"kind": "platelet", "center": ["4 um", "8 um"]}


def _channel(**kw):
    """The suite's 8 x 16 um channel (h = 1 um) at 1100 1/s wall shear rate, one platelet, 20
    steps."""
    return scene_dict("channel", flow={"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s",
                                       "initial": "developed"},
                      time={"duration": "2e-6 s"}, cells=[PLATELET], **kw)


def test_flow_numbers_are_the_poiseuille_channel_s():
    """The wall shear rate drive: the profile's largest |du/dy| is the wall shear rate (to the
    401-point gradient's first-order end error, 1e-2 relative), u_max = gamma W / 4, Re =
    rho u_max W / mu."""
    sc = ibframe.load_scene(_channel())
    f = flow_numbers(sc)
    W, mu, rho = 16e-6, 1.2e-3, 1000.0
    assert f["shear_rate_1_s"] == pytest.approx(1100.0, rel=1e-2)
    assert f["u_max_m_s"] == pytest.approx(1100.0 * W / 4, rel=1e-12)
    assert f["reynolds"] == pytest.approx(rho * 1100.0 * W / 4 * W / mu, rel=1e-12)


def test_capillary_number_of_a_platelet_is_mu_gamma_a_over_S():
    sim = ibframe.build(ibframe.load_scene(_channel()))
    ca = capillary_numbers(sim, 1100.0)
    assert ca["platelet"]["count"] == 1
    S = 1e-1 * 1e-3                                      # Table II, N/m
    assert ca["platelet"]["capillary_number"] == pytest.approx(1.2e-3 * 1100.0 * 1e-6 / S,
                                                               rel=1e-12)


def test_plan_has_a_row_per_solver_and_scheme_with_the_model_s_limits(tmp_path):
    """Every registered solver x scheme gets a row; where it runs, its limits are the model's
    and its calibrated wall time is the scene's steps times the seconds per step; the soonest
    is the least of them."""
    raw = _channel()
    p = plan(raw, steps=3)
    assert [(r["solver"], r["scheme"]) for r in p["rows"]] == \
        [(s, k) for s in available_solvers() for k in available_schemes()]
    walls = []
    for r in p["rows"]:
        if "error" in r:
            continue
        sim = ibframe.build(ibframe.load_scene(raw, overrides=[f"ib.scheme={r['scheme']!r}"]
                                               + (["fftns.advection=false"]
                                                  if r["changed"] else []),
                                               solver=r["solver"]))
        assert r["limits"] == sim.model.stability_limits()
        assert r["predicted_stable"]
        first = r["at"][0]
        assert first["dt_s"] == sim.scene.time.dt
        assert first["wall_seconds_for_duration"] == pytest.approx(
            20 * first["seconds_per_step"], rel=1e-9)
        walls += [a["wall_seconds_for_duration"] for a in r["at"]
                  if "wall_seconds_for_duration" in a]
    assert p["soonest"]["wall_seconds_for_duration"] == min(walls)
    json.dumps(p)                                          # JSON-ready as it is


@pytest.mark.parametrize("solver", available_solvers())
def test_the_plan_s_explicit_limit_is_within_a_factor_two_of_the_measured_one(solver):
    """The seed's red cell in shear at h = 1/7 um (the stiff-membrane case's scene): a
    2000-step run at half the plan's explicit limit is stable, at twice it is not."""
    from validation.cases.stiff_membrane import stiff_run_is_stable, stiff_scene
    p = plan(stiff_scene(solver, "explicit", 2e-9, 10), solvers=[solver], schemes=["explicit"],
             steps=2)
    (row,) = p["rows"]
    (lim,) = [d for d in row["limits"] if d["what"] == "cells[0] (rbc)"]
    assert lim["kind"] == "estimate"
    # (the case's FFT walls take a tether stiffness tied to the dt, so they follow each trial)
    assert stiff_run_is_stable(solver, "explicit", 0.5 * lim["dt_s"])
    assert not stiff_run_is_stable(solver, "explicit", 2.0 * lim["dt_s"])
    assert row["largest_planned_dt_s"] == pytest.approx(
        SAFE_FRACTION * min(d["dt_s"] for d in row["limits"]), rel=1e-12)


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ibframe.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=cwd)


def test_run_refuses_a_scene_predicted_unstable_unless_forced(tmp_path):
    """The seed's red cell at 2e-8 s on the LBM (its explicit limit is 2.9e-9 s): refused
    before any work, naming time.dt, the cell and a stable dt; with --force it runs."""
    from validation.cases.stiff_membrane import stiff_scene
    raw = stiff_scene("lbm", "explicit", 2e-8, 2)
    path = write_toml(tmp_path / "stiff.toml", raw)
    r = _cli("run", str(path), "--no-progress", "--output", str(tmp_path / "out"))
    assert r.returncode != 0
    line = r.stderr.strip().splitlines()[-1]
    assert "time.dt = 2e-08 s" in line and "cells[0] (rbc)" in line and "--force" in line
    lim = ibframe.build(ibframe.load_scene(raw)).model.predicted_unstable()["dt_s"]
    assert f"at most {0.7 * lim:.3g} s" in line
    assert not (tmp_path / "out").exists()                 # nothing was written
    r = _cli("run", str(path), "--no-progress", "--force", "--output", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    assert "exceeds the estimated explicit-IB limit" in r.stderr   # still warned


def test_plan_command_prints_and_writes_json(tmp_path):
    path = write_toml(tmp_path / "c.toml", _channel())
    out = tmp_path / "plan.json"
    r = _cli("plan", str(path), "--solvers", "lbm", "--schemes", "explicit", "--steps", "2",
             "--json", str(out))
    assert r.returncode == 0, r.stderr
    p = json.loads(out.read_text())
    assert len(p["rows"]) == 1 and p["soonest"]["solver"] == "lbm"
    assert "soonest to the scene's duration: lbm, explicit" in r.stdout
    bad = _cli("plan", str(path), "--solvers", "lbm,nope")
    assert bad.returncode != 0 and "--solvers 'lbm,nope'" in bad.stderr
    assert math.isfinite(p["rows"][0]["at"][0]["seconds_per_step"])


def test_bisection_finds_the_known_limit_of_a_stiff_spring():
    """The stability bisection (validation.cases._common.log_bisect) on a synthetic stiff
    spring: a mass m on a spring k stepped by symplectic (semi-implicit) Euler, v += -dt k/m x,
    x += dt v, is stable exactly for dt < 2 / omega, omega = sqrt(k / m) (the eigenvalues of its
    step matrix leave the unit circle there). The trial: 2000 steps from x = 1, stable while |x|
    stays below 10. Ten halvings in log dt between 1e-6 and 1 s bracket 2 / omega = 2e-3 s to
    within a factor (1e6)^(1/1024) = 1.0136."""
    from validation.cases._common import log_bisect
    k, m = 1e6, 1.0
    exact = 2.0 / math.sqrt(k / m)

    def stable(dt):
        x, v = 1.0, 0.0
        for _ in range(2000):
            v -= dt * k / m * x
            x += dt * v
            if abs(x) > 10.0:
                return False
        return True

    a, b = log_bisect(stable, 1e-6, 1.0, 10)
    assert a < exact <= b * (1 + 1e-12)
    assert b / a == pytest.approx(1e6 ** (1 / 1024), rel=1e-9)


def _point(solver, n, error, wall, steps=100, dt=1e-7, outcome="ran", ref=False):
    return {"solver": solver, "scheme": "explicit", "n_across": n, "error": error,
            "wall_seconds": wall, "steps": steps, "dt_s": dt, "outcome": outcome,
            "is_reference": ref}


def test_the_accuracy_plan_picks_the_cheapest_run_within_the_target():
    """Per solver the compared run within the target that costs least per simulated second,
    scaled to the scene's duration; blow-ups, references and runs outside the target left out."""
    from ibframe.planner import accuracy_plan
    cmp = {"case": "compare", "metric": "profile", "reference": "analytic", "points": [
        _point("lbm", 16, 0.05, 1.0), _point("lbm", 32, 0.01, 4.0),
        _point("lbm", 64, 0.002, 16.0, dt=2.5e-8, steps=400),
        _point("fftns", 32, 0.02, 2.0), _point("fftns", 64, 0.008, 9.0),
        _point("fftns", 128, None, 1.0, outcome="blew up"),
        _point("fftns", 256, 0.0, 50.0, ref=True)]}
    a = accuracy_plan(cmp, 0.01, 1e-3)
    assert [(r["solver"], r["n_across"]) for r in a["rows"]] == [("lbm", 32), ("fftns", 64)]
    assert a["rows"][0]["wall_seconds_for_duration"] == pytest.approx(4.0 / 1e-5 * 1e-3)
    assert a["soonest"]["solver"] == "lbm"
    none = accuracy_plan(cmp, 1e-4, 1e-3)
    assert none["soonest"] is None and {e["solver"]: e["error"] for e in none["best_error"]} == \
        {"lbm": 0.002, "fftns": 0.008}


def test_plan_command_takes_a_target_with_a_compare_json_only(tmp_path):
    path = write_toml(tmp_path / "c.toml", _channel())
    cmp = tmp_path / "cmp.json"
    cmp.write_text(json.dumps({"case": "compare", "metric": "profile", "points": [
        _point("lbm", 16, 0.05, 1.0)]}))
    r = _cli("plan", str(path), "--solvers", "lbm", "--schemes", "explicit", "--steps", "2",
             "--target", "0.1", "--accuracy", str(cmp))
    assert r.returncode == 0, r.stderr
    assert "soonest within the accuracy target 0.1: lbm, explicit at 16 across" in r.stdout
    bad = _cli("plan", str(path), "--target", "0.1")
    assert bad.returncode != 0 and "--target and --accuracy go together" in bad.stderr
    cmp.write_text(json.dumps({"case": "rbc-shear"}))
    bad = _cli("plan", str(path), "--target", "0.1", "--accuracy", str(cmp))
    assert bad.returncode != 0 and "not the JSON of `ibframe compare`" in bad.stderr
    bad = _cli("plan", str(path), "--target", "-1", "--accuracy", str(cmp))
    assert bad.returncode != 0 and "a finite number > 0" in bad.stderr
