"""``ibframe validate`` and ``ibframe bench`` as a user meets them: every refused option value is
one line ``error: ...`` (exit code 2, no traceback, nothing written) before any work; the
tether-stability case of the README measures its constant (a blow-up during a probe is a
result, not the end of the case); a case shows one progress bar over all its runs, and is silent
when run from Python; a benchmark records the other processes' load and says when its figure
is not to be trusted."""
import contextlib
import io
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

import ibframe.threads
from ibframe.cli import main
from ibframe.errors import SimulationError
from validation.base import LoadRecord, TRUSTED_OTHER_CORES, case_progress, load_fields

ROOT = Path(__file__).resolve().parents[1]

#: argv -> a substring of its one-line error (each found by trying it; see the case modules for
#: the bounds and why)
ERRORS = [
    # resolutions: zero, negative, not numbers, empty, repeated, a single one, below the bound
    (["validate", "poiseuille", "--resolutions", "0"],
     "--resolutions must be comma-separated whole numbers >= 4, e.g. 16,32,64, got '0'"),
    (["validate", "poiseuille", "--resolutions", "-4,8"], "--resolutions must be comma-separated"),
    (["validate", "poiseuille", "--resolutions", "a,b"], "got 'a,b'"),
    (["validate", "poiseuille", "--resolutions", ""], "--resolutions must be comma-separated"),
    (["validate", "poiseuille", "--resolutions", "16,"], "got '16,'"),
    (["validate", "poiseuille", "--resolutions", "16,16"], "each once (16 is repeated)"),
    (["validate", "poiseuille", "--resolutions", "16"],
     "--resolutions must be at least two resolutions for an observed order"),
    (["validate", "poiseuille", "--resolutions", "3,6"], "whole numbers >= 4"),
    (["validate", "couette", "--resolutions", "8"], "at least two resolutions for an observed order"),
    (["validate", "taylor-green", "--resolutions", "16"], "at least two resolutions"),
    (["validate", "taylor-green", "--resolutions", "32,32"], "each once (32 is repeated)"),
    (["validate", "ellipse-relaxation", "--resolutions", "20"], "at least two resolutions"),
    (["validate", "ellipse-relaxation", "--resolutions", "10,20"], "whole numbers >= 12"),
    (["validate", "tether-stability", "--resolutions", "16,16"], "each once (16 is repeated)"),
    (["validate", "tether-stability", "--resolutions", "2"], "whole numbers >= 4"),
    # tau: LBM stability, and the Mach number it gives on the coarsest grid
    (["validate", "poiseuille", "--tau", "0.5"],
     "--tau must be a number > 1/2 (LBM stability: tau must be > 1/2), got '0.5'"),
    (["validate", "couette", "--tau", "0.2"], "tau must be > 1/2"),
    (["validate", "taylor-green", "--tau", "0.5"], "tau must be > 1/2"),
    (["validate", "poiseuille", "--tau", "10", "--resolutions", "4,8"],
     "--tau 10 with 4 nodes across gives the LBM a lattice Mach number 0.786"),
    (["validate", "couette", "--tau", "100", "--resolutions", "16,32"],
     "--tau must be <= 40.41 at 16 nodes"),
    (["validate", "taylor-green", "--tau", "9", "--resolutions", "16,32"],
     "--tau must be <= 4.491 at 16 nodes"),
    # grids the FFT solver cannot plan (refused by the solver's own check, named by the flag)
    (["validate", "taylor-green", "--solver", "fftns", "--resolutions", "17,34"],
     "--resolutions 17 (--solver fftns): the run's scene is refused: domain.length: 17 grid "
     "points has the prime factor 17"),
    (["validate", "taylor-green", "--solver", "fftns", "--temporal-n", "17"],
     "--temporal-n 17 (--solver fftns)"),
    (["validate", "ellipse-relaxation", "--solver", "fftns", "--resolutions", "17,34"],
     "--resolutions 17 (--solver fftns)"),
    # times, step counts and the other bounded numbers
    (["validate", "poiseuille", "--time", "0"], "--time must be a number > 0, got '0'"),
    (["validate", "couette", "--time", "inf"], "--time must be a number > 0"),
    (["validate", "taylor-green", "--t-end-decay", "-1"], "--t-end-decay must be a number > 0"),
    (["validate", "taylor-green", "--temporal-steps", "8"],
     "--temporal-steps must be at least two step counts for an observed temporal order"),
    (["validate", "taylor-green", "--temporal-steps", "8,8"], "each once (8 is repeated)"),
    (["validate", "taylor-green", "--temporal-steps", "0,8"], "whole numbers >= 1"),
    (["validate", "taylor-green", "--temporal-n", "2"], "--temporal-n must be a whole number >= 4"),
    (["validate", "tether-stability", "--steps", "50"],
     "--steps must be a whole number >= 200, got '50'"),
    (["validate", "tether-stability", "--iterations", "0"], "--iterations must be a whole number >= 1"),
    (["validate", "tether-stability", "--stiffnesses", "0"], "--stiffnesses must be comma-separated numbers > 0"),
    (["validate", "tether-stability", "--stiffnesses", "1e9,1e9"], "each once (1e+09 is repeated)"),
    (["validate", "tether-stability", "--stiffnesses", "1e6"],
     "outside the bisection's bracket [1e-10, 0.0001] s: at 32 rows --stiffnesses must be in "
     "(1.66e+06, 1.66e+18) N/m^3"),
    (["validate", "tether-stability", "--stiffnesses", "1e21"], "outside the bisection's bracket"),
    (["validate", "stiff-membrane", "--steps", "100"], "--steps must be a whole number >= 500"),
    (["validate", "rbc-shear", "--scheme", "nope"], "--scheme must be one of 'explicit', 'midpoint', 'implicit'"),
    (["validate", "rbc-shear", "--advection", "maybe"], "--advection must be true or false"),
    (["validate", "rbc-shear", "--solver", "fftns", "--quick", "--preset", "seed", "--scheme",
      "implicit", "--dt", "1e-4"], "above the largest dt measured stable for the implicit IB step on the fftns solver"),
    (["validate", "stiff-membrane", "--area-moduli", "0"], "--area-moduli must be comma-separated numbers > 0 dyn/cm"),
    (["validate", "stiff-membrane", "--iterations", "-1"], "--iterations must be a whole number >= 1"),
    (["validate", "stiff-membrane", "--schemes", "explicit,nope"], "--schemes must be comma-separated IB schemes"),
    (["validate", "ellipse-relaxation", "--t-end", "1e-9"],
     "--t-end 1e-09 s is shorter than one time step at 20 nodes"),
    (["validate", "ellipse-relaxation", "--t-end", "3 m"], "--t-end must be a time > 0 s"),
    (["validate", "ellipse-relaxation", "--marker-spacing", "0"], "--marker-spacing must be a number > 0 and <= 4"),
    (["validate", "ellipse-relaxation", "--marker-spacing", "3", "--resolutions", "12,24"],
     "--marker-spacing 3 at 12 nodes puts only 5 markers"),
    (["validate", "platelet-shear", "--shear-rates", "0"], "--shear-rates must be comma-separated numbers > 0 1/s"),
    (["validate", "platelet-shear", "--shear-rates", "100,100"], "each once (100 is repeated)"),
    (["validate", "platelet-shear", "--shear-rates", "3e5"],
     "--shear-rates must be <= 2.474e+05 1/s at this --dt"),
    (["validate", "platelet-shear", "--dt", "0"], "--dt must be > 0 s"),
    (["validate", "platelet-shear", "--t-end", "1e-9"], "--t-end must be >= --dt"),
    (["validate", "platelet-shear", "--solver", "fftns", "--dt", "1e-4", "--t-end", "1e-3"],
     "--dt must be <= 9.06e-07 s"),
    # the single red cell, its stiffness sweep and regime map, the kernels' mobility
    (["validate", "rbc-shear", "--points", "5"], "--points must be a whole number >= 10 and <= 200"),
    (["validate", "rbc-shear", "--t-end", "0"], "--t-end must be > 0 s"),
    (["validate", "rbc-shear", "--solver", "fftns", "--points", "25", "--quick"],
     "--points 25, --confinement 2.5 (--solver fftns): the run's scene is refused: domain.length"),
    (["validate", "rbc-shear", "--t-end", "1e-9"], "is shorter than one time step"),
    (["validate", "rbc-shear", "--dt", "-1"], "--dt must be > 0 s"),
    (["validate", "rbc-shear", "--dt", "1e-6"],
     "--dt 1e-06 s is above the estimated explicit-IB limit of the cell"),
    (["validate", "rbc-shear", "--shear-rate", "2e5"], "--shear-rate must be a number > 0 and <= 100000"),
    (["validate", "rbc-shear", "--confinement", "1"], "--confinement must be a number >= 1.5"),
    (["validate", "rbc-shear", "--area-modulus", "0"], "--area-modulus must be a number > 0"),
    (["validate", "rbc-shear", "--shear-modulus", "-1"], "--shear-modulus must be a number > 0"),
    (["validate", "rbc-shear", "--bending-modulus", "-1"], "--bending-modulus must be a number >= 0"),
    (["validate", "rbc-shear", "--marker-spacing", "0"], "--marker-spacing must be a number > 0 and <= 2"),
    (["validate", "rbc-shear", "--angle-deg", "100"], "--angle-deg must be a number >= -90 and <= 90"),
    (["validate", "rbc-shear", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "rbc-shear", "--t-end"], "--t-end needs a value"),
    (["validate", "rbc-stiffness", "--area-moduli", "500"], "at least two area moduli to compare"),
    (["validate", "rbc-stiffness", "--area-moduli", "0,1"], "numbers > 0 dyn/cm"),
    (["validate", "rbc-stiffness", "--marker-spacings", "0"], "--marker-spacings must be comma-separated numbers > 0"),
    (["validate", "rbc-stiffness", "--spacing-modulus", "0"], "--spacing-modulus must be a number > 0"),
    (["validate", "rbc-stiffness", "--points", "5"], "--points must be a whole number >= 10"),
    (["validate", "rbc-stiffness", "--confinement", "1"], "--confinement must be a number >= 1.5 and <= 20"),
    (["validate", "cell-free-layer", "--resolutions", "10,20"], "--resolutions must be comma-separated whole numbers >= 20"),
    (["validate", "cell-free-layer", "--resolutions", "100"], "at least two resolutions to compare"),
    (["validate", "cell-free-layer", "--hematocrit", "0.7"], "--hematocrit must be a number > 0 and < 0.6"),
    (["validate", "cell-free-layer", "--platelets", "-1"], "--platelets must be a whole number >= 0"),
    (["validate", "cell-free-layer", "--width", "0"], "--width must be a number > 0"),
    (["validate", "cell-free-layer", "--length", "0"], "--length must be a number > 0"),
    (["validate", "cell-free-layer", "--t-end", "0"], "--t-end must be > 0 s"),
    (["validate", "cell-free-layer", "--sample", "1", "--t-end", "0.01"], "--sample must be <= --t-end"),
    (["validate", "cell-free-layer", "--seed", "-1"], "--seed must be a whole number >= 0"),
    (["validate", "cell-free-layer", "--rows", ""], "--rows must be a file path"),
    (["validate", "cell-free-layer", "--arrangement", "x"], "--arrangement must be one of 'structured', 'random'"),
    (["validate", "cell-free-layer", "--threads", "-1"], "--threads must be"),
    (["validate", "rbc-stiffness", "--t-end", "0"], "--t-end must be > 0 s"),
    (["validate", "rbc-stiffness", "--shear-rate", "-1"], "--shear-rate must be a number > 0"),
    (["validate", "rbc-stiffness", "--stability-steps", "10"], "--stability-steps must be a whole number >= 100"),
    (["validate", "rbc-stiffness", "--dt", "0"], "--dt must be > 0 s"),
    (["validate", "rbc-stiffness", "--dt", "5e-8"],
     "--dt 5e-08 s is above the estimated explicit-IB limit of the cell, 2.85e-08 s"),
    (["validate", "rbc-stiffness", "--rows", "/dev/null/rows.jsonl"],
     "--rows must be a file path whose folder can be made"),
    (["validate", "rbc-regimes", "--rows", ""], "--rows must be a file path, got ''"),
    (["validate", "rbc-stiffness", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "rbc-regimes", "--bending-moduli", "0"], "numbers > 0 dyn cm"),
    (["validate", "rbc-regimes", "--shear-rates", "0"], "numbers > 0 1/s"),
    (["validate", "rbc-regimes", "--strain", "0"], "--strain must be a number > 0"),
    (["validate", "rbc-regimes", "--points", "3"], "--points must be a whole number >= 10"),
    (["validate", "rbc-regimes", "--area-modulus", "0"], "--area-modulus must be a number > 0"),
    (["validate", "rbc-regimes", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "rbc-regimes", "--confinement", "1"], "--confinement must be a number >= 1.5"),
    (["validate", "kernel-mobility", "--stiffness", "0"], "--stiffness must be comma-separated numbers > 0"),
    (["validate", "kernel-mobility", "--offsets", "-1"], "--offsets must be comma-separated numbers >= 0"),
    (["validate", "kernel-mobility", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "kernel-mobility", "--kernels", "x,cosine4"],
     "--kernels must be comma-separated delta kernels from: cosine4"),
    (["validate", "stiff-membrane", "--shear-moduli", "0"], "numbers > 0 dyn/cm"),
    (["validate", "stiff-membrane", "--bending-moduli", "-1"], "numbers > 0 dyn cm"),
    (["validate", "stiff-membrane", "--platelet-stiffnesses", "0,1"], "numbers > 0 dyn/cm"),
    (["validate", "near-wall", "--gaps", "0"], "--gaps must be comma-separated numbers > 0 um"),
    (["validate", "near-wall", "--gaps", "9"], "--gaps 9: the cell would reach 11 um, past the channel's middle"),
    (["validate", "near-wall", "--resolutions", "20"], "--resolutions 20: h = 0.8 um is coarser than a quarter"),
    (["validate", "near-wall", "--shear-rate", "0"], "--shear-rate must be a number > 0"),
    (["validate", "near-wall", "--strain", "0"], "--strain must be a number > 0"),
    (["validate", "near-wall", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "near-wall", "--solvers", "lbm,nope"], "--solvers must be"),
    (["validate", "fft-grid", "--grids", "mac,hexagonal"], "--grids must be comma-separated names from: collocated, mac"),
    (["validate", "fft-grid", "--resolutions", "8"], "--resolutions must be"),
    (["validate", "fft-grid", "--t-end", "1e-9"], "--t-end 1e-09 s is shorter than one time step"),
    (["validate", "fft-grid", "--couette-resolutions", "4"], "--couette-resolutions must be"),
    (["validate", "fft-grid", "--threads", "99"], "--threads must be a whole number from 0"),
    (["validate", "stiff-membrane", "--viscosities", "0"], "--viscosities must be comma-separated numbers > 0 cP"),
    (["validate", "stiff-membrane", "--tether-stiffnesses", "1e10"], "--tether-stiffnesses: the solver 'lbm' has no tethered walls"),
    (["validate", "couette", "--set", "grid=mac"], "--set 'grid=mac': must be SECTION.KEY=VALUE"),
    (["validate", "couette", "--set"], "--set needs SECTION.KEY=VALUE"),
    (["bench", "fftns", "--grid", "hexagonal"], "--grid must be one of 'collocated', 'mac'"),
    (["validate", "compare", "--scene", "/nonexistent/s.toml"],
     "--scene must be a scene TOML file that exists"),
    (["validate", "compare"], "--scene: give the scene file (ibframe compare SCENE)"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--resolutions", "2"],
     "--resolutions must be comma-separated whole numbers >= 4"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--resolutions", "12,25"],
     "--resolutions 12: h = W / n = 4.167e-06 m does not divide the scene's length"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--dts", "0"], "--dts must be comma-separated numbers > 0"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--t-end", "0"], "--t-end must be > 0 s"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--threads", "99"], "--threads must be a whole number from 0"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--kernels", "gauss"], "--kernels must be"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--presets", "soft"], "--presets must be comma-separated names from: seed, reduced"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--grids", "hexagonal"], "--grids must be comma-separated names from: collocated, mac"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--metric", "speed"], "--metric must be one of"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--reference", "best"], "--reference must be one of"),
    (["compare", str(ROOT / "examples/poiseuille.toml"), "--solvers", "nope"], "--solvers must be"),
    # benchmarks: sizes, threads, steps, blocks
    (["bench", "lbm", "--size", "-4"], "--size must be a whole number >= 3, got '-4'"),
    (["bench", "lbm", "--size", "2"], "--size must be a whole number >= 3"),
    (["bench", "lbm", "--size", "100000"], "--size 100000 needs about"),
    (["bench", "lbm", "--threads", "99"],
     "--threads must be a whole number from 0 (automatic) to"),
    (["bench", "lbm", "--threads", "-1"], "--threads must be a whole number from 0 (automatic)"),
    (["bench", "lbm", "--steps", "0"], "--steps must be a whole number >= 1"),
    (["bench", "fftns", "--size", "11"], "--size must be a whole number >= 12, got '11'"),
    (["bench", "fftns", "--size", "17"],
     "--size 17 has the prime factor 17: the FFT solver plans only sizes whose prime factors "
     "are <= 13 (e.g. 16 or 18)"),
    (["bench", "fftns", "--size", "100000"], "--size 100000 needs about"),
    (["bench", "fftns", "--threads", "99"], "--threads must be a whole number from 0"),
    (["bench", "fftns", "--steps", "-2"], "--steps must be a whole number >= 1"),
    (["bench", "coupled", "--threads", "99"], "--threads must be a whole number from 0"),
    (["bench", "coupled", "--steps", "0"], "--steps must be a whole number >= 1"),
    (["bench", "coupled", "--blocks", "0"], "--blocks must be a whole number >= 1"),
    (["bench", "coupled", "--precision", "half"], "--precision must be one of"),
    (["bench", "coupled", "--fluid", "fftns", "--precision", "float32"],
     "--precision float32: only the LBM has a storage precision"),
    (["bench", "whole-blood", "--solvers", "nope"], "--solvers must be comma-separated solvers from: fftns, lbm"),
    (["bench", "whole-blood", "--resolutions", "10"], "--resolutions must be comma-separated whole numbers >= 20"),
    (["bench", "whole-blood", "--presets", "soft"], "--presets must be comma-separated names from: seed, reduced"),
    (["bench", "whole-blood", "--hematocrit", "0.7"], "--hematocrit must be a number >= 0 and < 0.6"),
    (["bench", "whole-blood", "--steps", "0"], "--steps must be a whole number >= 1"),
    (["bench", "whole-blood", "--blocks", "0"], "--blocks must be a whole number >= 1"),
    (["bench", "whole-blood", "--threads", "-1"], "--threads must be a whole number from 0"),
    (["bench", "whole-blood", "--precisions", "half"], "--precisions must be comma-separated names from: float64, float32"),
    (["bench", "whole-blood", "--schemes", "nope"], "--schemes must be comma-separated IB schemes from: explicit, midpoint, implicit"),
    (["bench", "whole-blood", "--implicit-dts", "0"], "--implicit-dts must be comma-separated numbers > 0 s"),
    (["bench", "whole-blood", "--krylov-tolerance", "0"], "--krylov-tolerance must be a number > 0 and < 1"),
    (["bench", "whole-blood", "--solvers", "lbm", "--precisions", "float32", "--schemes",
      "implicit"], "--schemes implicit needs a fluid step linear in the force: add fftns to "
     "--solvers, or float64 to --precisions for the LBM"),
]


def _cli(argv):
    """(exit code, stdout, stderr) of ``ibframe ARGV`` run in this process."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(argv)
    return rc, out.getvalue(), err.getvalue()


@pytest.mark.parametrize("argv,expected", ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_a_bad_option_is_one_line_before_any_work(argv, expected, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    t0 = time.perf_counter()
    rc, out, err = _cli(argv + ["--json", str(tmp_path / "out.json")])
    assert rc == 2, (out, err)
    assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err
    head = "compare" if argv[0] == "compare" else f"{argv[0]} {argv[1]}"
    assert err.startswith(f"error: {head}: --"), err                  # names the flag
    assert expected in err, err
    assert list(tmp_path.iterdir()) == []                             # nothing written
    assert time.perf_counter() - t0 < 10                              # refused, not run


def test_every_flag_of_every_case_and_benchmark_has_an_error_in_the_table():
    """The table above covers each option that takes a number (the words: solver, collision,
    precision, schemes, switches, are refused by their types, tests/test_validation_registry)."""
    import dataclasses

    from ibframe.registry import BENCHMARKS, CASES, available, lookup
    words = {"solver", "fluid", "collision", "precision", "schemes", "advection",
             "resolutions_only", "with_force", "quick", "preset", "delta", "kernels", "arrangement",
             "measure_stability", "kind"}
    for group, command in ((CASES, "validate"), (BENCHMARKS, "bench")):
        for name in available(group):
            flags = {f.name for f in dataclasses.fields(lookup(group, name).options)} - words
            tried = {a[i][2:].replace("-", "_") for a, _ in ERRORS
                     if a[:2] == [command, name] for i in range(2, len(a), 2)}
            if name == "compare":            # ibframe compare SCENE --flag value: the same case
                tried |= {a[i][2:].replace("-", "_") for a, _ in ERRORS
                          if a[0] == "compare" for i in range(2, len(a), 2)}
            assert flags <= tried, (name, flags - tried)


# ---- tether-stability: the README's command ------------------------------------------------

def test_tether_stability_measures_its_constant(tmp_path, monkeypatch):
    """The path of ``ibframe validate tether-stability --solver fftns --resolutions 16,32`` (its
    bisection probes blow up on purpose, then the slip study) on one grid and one stiffness:
    C in dt_max = C sqrt(rho h / kappa) measured 3.2644 at 16 rows with 800 steps per trial
    (3.264-3.274 over the README's grids and stiffnesses); asserted within 0.5 % of 3.26. The
    progress bar (on by default) ends at its total, the slip run named."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "tether.json"
    rc, text, err = _cli(["validate", "tether-stability", "--solver", "fftns", "--resolutions",
                          "16", "--stiffnesses", "1e10", "--steps", "800", "--json", str(out)])
    assert rc == 0, err
    assert "error" not in err and "Traceback" not in err
    r = json.loads(out.read_text())
    (row,) = r["stability"]
    assert row["coefficient"] == pytest.approx(3.26, rel=0.005)
    assert row["dt_max_s"] < row["dt_unstable_s"] < 1.001 * row["dt_max_s"]
    assert r["dt_coefficient_min"] == row["coefficient"]
    assert "error" not in r["slip"][0] and r["slip"][0]["max_slip_velocity_m_s"] < 1e-9
    assert "C = 3.26" in text
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("tether-stability slip n=16") and "100%" in last, last


def test_a_probe_that_the_guards_stop_counts_as_unstable():
    """At 55x the tethers' limit the guard raises (a SimulationError) inside the probe: the
    probe says 'unstable' and does not raise."""
    from ibframe.simulation import build
    from validation.cases.tether_stability import tether_run_is_stable, tether_scene
    with pytest.warns(Warning):
        sim = build(tether_scene(16, 1e-4, 200, 1e10))
    with pytest.raises(SimulationError):
        sim.run(progress=False, output=False)
    assert tether_run_is_stable(16, 1e-4, 1e10, steps=200) is False


@pytest.mark.filterwarnings("ignore:time.dt = 5e-05 s exceeds")
def test_a_slip_run_that_blows_up_is_reported_not_raised(monkeypatch):
    """If the bisection's limit were wrong (here: forced to 1e-4 s, 55x the real one), the
    slip study's run blows up: its row says so and the case still returns C."""
    from validation.cases import tether_stability as T
    monkeypatch.setattr(T, "largest_stable_dt", lambda *a, **k: (1e-4, 2e-4))
    r = T.run(T.Options(resolutions=(16,), stiffnesses=(1e10,), steps=200, iterations=1))
    (slip,) = r["slip"]
    assert slip["error"].startswith("step ") and slip["profile_error"] != slip["profile_error"]
    assert any("slip run at dt = 5e-05 s stopped: step" in ln for ln in T.summary(r))


# ---- progress --------------------------------------------------------------------------------

def _small_poiseuille():
    from validation.cases import poiseuille
    return poiseuille, poiseuille.Options(resolutions=(8, 16), tau=4.03, time=0.3)


def test_a_case_shows_one_bar_over_all_its_runs():
    m, o = _small_poiseuille()
    buf = io.StringIO()
    with case_progress("poiseuille", file=buf) as p:
        r = m.run(o)
    assert p.bar.total == sum(r["steps"]) == p.bar.n > 0         # planned = done = reached
    text = buf.getvalue()
    assert "poiseuille lbm n=8" in text and "poiseuille lbm n=16" in text
    assert "100%" in text and f"{p.bar.total}/{p.bar.total}" in text


def test_a_bar_whose_plan_shrinks_still_ends_at_its_total():
    """stiff-membrane plans a bisection per scheme and drops it when the top of the bracket is
    stable (here: a soft cell, every trial stable)."""
    from validation.base import plan_steps, run_sim
    import ibframe
    from validation.cases.stiff_membrane import stiff_scene
    buf = io.StringIO()
    with case_progress("toy", file=buf) as p:
        plan_steps(3 * 20)
        sim = ibframe.build(ibframe.load_scene(stiff_scene("lbm", "explicit", 1e-9, 20,
                                                           area_modulus="1e-1 dyn/cm")))
        run_sim(sim, "one trial")
        plan_steps(-2 * 20)
    assert p.bar.n == p.bar.total == 20


def test_cases_are_silent_from_python_and_with_no_progress(capsys, tmp_path, monkeypatch):
    m, o = _small_poiseuille()
    m.run(o)
    assert capsys.readouterr() == ("", "")
    monkeypatch.chdir(tmp_path)
    args = ["validate", "poiseuille", "--resolutions", "8,16", "--tau", "4.03", "--time", "0.3",
            "--json", str(tmp_path / "p.json")]
    rc, out, err = _cli(args + ["--no-progress"])
    assert rc == 0 and err == "", err
    rc, out, err = _cli(args)
    assert rc == 0 and "poiseuille lbm n=16" in err and "100%" in err


# ---- benchmarks: the load beside a timing -----------------------------------------------------

class _FakeMeter:
    reading = 0.0

    def other_cores(self):
        return _FakeMeter.reading


def _fake_load(monkeypatch, before, during):
    monkeypatch.setattr(ibframe.threads, "busy_elsewhere", lambda *a, **k: before)
    monkeypatch.setattr(ibframe.threads, "LoadMeter", _FakeMeter)
    _FakeMeter.reading = during


@pytest.mark.parametrize("before,during,trusted", [(0.0, 0.1, True), (0.25, 0.25, True),
                                                   (0.3, 0.0, False), (0.0, 1.0, False)])
def test_trusted_means_at_most_a_quarter_core_busy_elsewhere(before, during, trusted,
                                                             monkeypatch):
    _fake_load(monkeypatch, before, during)
    rec = LoadRecord()
    rec.start()
    rec.stop()
    f = rec.fields()
    assert f["trusted"] is trusted and TRUSTED_OTHER_CORES == 0.25
    assert f["load"]["other_cores_before"] == before and f["load"]["other_cores_during"] == during
    assert f["load"]["cores"] == ibframe.threads.cores() and f["load"]["loadavg_1min"] >= 0
    if trusted:
        assert "warning" not in f
    else:
        assert f["warning"].startswith("measured beside other work: other processes kept "
                                       f"{before:.2f} of ") and f"{during:.2f} during" in f["warning"]
    assert load_fields(2, 0.0, None)["trusted"] is False     # never measured: not trusted


def test_a_benchmark_reports_a_fake_load(monkeypatch, tmp_path):
    _fake_load(monkeypatch, 0.6, 0.9)
    out = tmp_path / "b.json"
    rc, text, err = _cli(["bench", "fftns", "--size", "12", "--steps", "2", "--json", str(out)])
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["trusted"] is False and r["load"]["other_cores_before"] == 0.6
    assert r["load"]["other_cores_during"] == 0.9 and "0.60 of" in r["warning"]
    assert r["threads"] >= 1 and r["threads_requested"] == 0


def test_a_busy_loop_beside_a_benchmark_makes_it_untrusted(tmp_path):
    """A real busy loop (one core) beside ``bench fftns``: the load meter sees it."""
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.5)
        out = tmp_path / "b.json"
        rc, text, err = _cli(["bench", "fftns", "--size", "32", "--steps", "3000", "--json",
                              str(out)])
    finally:
        busy.kill()
        busy.wait()
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["trusted"] is False and "measured beside other work" in r["warning"]
    assert r["load"]["other_cores_during"] >= 0.5 and r["load"]["other_cores_before"] >= 0.5
