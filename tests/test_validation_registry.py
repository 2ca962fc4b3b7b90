"""Validation cases and benchmarks are found through the registry (entry points or an explicit
``register``), and the CLI is generic over them: ``--list``, one-line errors for options a case or
benchmark does not take or values it refuses, and a real run whose JSON carries the result."""
import dataclasses
import json
from pathlib import Path

import pytest

from ibframe.cli import main
from ibframe.registry import BENCHMARKS, CASES, available, lookup, register, unregister
from validation.base import Case, Integer, options

SEVEN_CASES = {"poiseuille", "couette", "taylor-green", "tether-stability", "stiff-membrane",
               "ellipse-relaxation", "platelet-shear", "rbc-shear", "rbc-stiffness",
               "rbc-regimes", "kernel-mobility", "cell-free-layer", "compare", "near-wall", "fft-grid"}
THREE_BENCHMARKS = {"lbm", "fftns", "coupled", "whole-blood"}

#: a refused value for each option name the cases and benchmarks use (each must be refused)
BAD_VALUES = {
    "solver": "nope", "fluid": "nope", "resolutions": "0,-4", "tau": "0.4", "collision": "mrt",
    "time": "-1", "precision": "float16", "t_end": "-1", "dt": "0 s", "marker_spacing": "5",
    "schemes": "nope", "stiffnesses": "-1e9", "shear_rates": "0", "steps": "0",
    "iterations": "0", "temporal_n": "2", "temporal_steps": "8,x", "t_end_decay": "0",
    "advection": "maybe", "resolutions_only": "2", "size": "1", "threads": "-1", "blocks": "0",
    "with_force": "sometimes", "stiffness": "0", "offsets": "-1", "kernels": "gauss",
    "points": "3", "shear_rate": "0", "confinement": "1", "preset": "soft", "area_modulus": "0",
    "shear_modulus": "0", "bending_modulus": "-1", "delta": "gauss", "angle_deg": "91",
    "rows": "/dev/null/rows.jsonl", "quick": "maybe", "area_moduli": "0,1", "marker_spacings": "0", "spacing_modulus": "0",
    "stability_steps": "1", "measure_stability": "maybe", "bending_moduli": "0",
    "strain": "0", "hematocrit": "0.7", "platelets": "-1", "width": "0", "length": "0",
    "sample": "0", "seed": "-1", "solvers": "nope", "presets": "soft", "precisions": "half", "arrangement": "lattice",
    "implicit_dts": "0", "scheme": "nope", "krylov_tolerance": "1",
    "kind": "cube", "gaps": "0", "shear_moduli": "0", "platelet_stiffnesses": "-1", "scene": "/nonexistent/scene.toml", "dts": "0", "metric": "nope", "reference": "nope",
    "grids": "hexagonal", "couette_resolutions": "4", "grid": "hexagonal",
    "viscosities": "0", "tether_stiffnesses": "-1",
}


def _flags(app) -> list[str]:
    return [f.name for f in dataclasses.fields(app.options)]


def _one_line_error(capsys, argv) -> str:
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 2, (argv, out, err)
    assert out == "" and err.startswith("error: ") and err.count("\n") == 1, err
    return err.strip()


def test_list_shows_the_seven_cases_and_three_benchmarks(capsys):
    assert main(["validate", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert {ln.split()[0] for ln in lines} == SEVEN_CASES == set(available(CASES))
    assert all(len(ln.split()) > 3 for ln in lines)          # name + a one-line description
    assert main(["bench", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert {ln.split()[0] for ln in lines} == THREE_BENCHMARKS == set(available(BENCHMARKS))


def test_the_errors_of_the_issue_are_one_line(capsys):
    err = _one_line_error(capsys, ["validate", "poiseuille", "--marker-spacing", "1"])
    assert err == ("error: validate poiseuille: --marker-spacing is not an option of this case "
                   "(it takes: --solver, --resolutions, --tau, --collision, --time, --precision)")
    err = _one_line_error(capsys, ["validate", "taylor-green", "--t-end", "1e-3"])
    assert err.startswith("error: validate taylor-green: --t-end is not an option of this case")
    err = _one_line_error(capsys, ["validate", "stiff-membrane", "--tau", "4"])
    assert err.startswith("error: validate stiff-membrane: --tau is not an option of this case")
    err = _one_line_error(capsys, ["validate", "nope"])
    assert err.startswith("error: validate: unknown case 'nope' (available: cell-free-layer, compare, couette,")


@pytest.mark.parametrize("group,command", [(CASES, "validate"), (BENCHMARKS, "bench")])
def test_an_option_not_taken_is_a_one_line_error(group, command, capsys):
    every = {f for name in available(group) for f in _flags(lookup(group, name))}
    for name in available(group):
        own = set(_flags(lookup(group, name)))
        other = sorted(every - own)[0] if every - own else "no_such_option"
        flag = "--" + other.replace("_", "-")
        err = _one_line_error(capsys, [command, name, flag, "1"])
        assert err.startswith(f"error: {command} {name}: {flag} is not an option of this "), err
        assert all(f"--{o.replace('_', '-')}" in err for o in own)


@pytest.mark.parametrize("group,command", [(CASES, "validate"), (BENCHMARKS, "bench")])
def test_a_refused_value_is_a_one_line_error(group, command, capsys, tmp_path):
    for name in available(group):
        own = _flags(lookup(group, name))
        assert set(own) <= set(BAD_VALUES), f"{name}: add a bad value for {set(own) - set(BAD_VALUES)}"
        for opt in own:
            flag = "--" + opt.replace("_", "-")
            err = _one_line_error(capsys, [command, name, flag, BAD_VALUES[opt],
                                           "--json", str(tmp_path / "x.json")])
            assert err.startswith(f"error: {command} {name}: {flag} must be "), err
            assert repr(BAD_VALUES[opt]) in err, err
    assert not (tmp_path / "x.json").exists()


def test_poiseuille_through_the_cli_has_the_known_order(tmp_path, capsys):
    """BGK at Crowl & Fogelson's tau = 4.03 (8 and 16 rows): the halfway bounce-back error is
    O(h^2); measured: 2.000 (README: 2.00 at 16, 32, 64)."""
    out = tmp_path / "p.json"
    assert main(["validate", "poiseuille", "--resolutions", "8,16", "--tau", "4.03",
                 "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "poiseuille (lbm): observed order" in text and f"wrote {out}" in text
    r = json.loads(out.read_text())
    assert r["case"] == "poiseuille" and r["solver"] == "lbm" and r["resolutions"] == [8, 16]
    assert r["observed_order"] == pytest.approx(2.0, abs=0.05)
    assert r["parameters"]["tau"] == 4.03
    assert out.with_suffix(".png").stat().st_size > 10_000


def test_a_former_scheme_name_is_read_as_the_current_one():
    """``--schemes seed,midpoint`` (the explicit scheme's former name, as scenes still read it)
    is ``explicit,midpoint``; a scheme named twice is measured once."""
    for name in ("stiff-membrane", "ellipse-relaxation"):
        case = lookup(CASES, name)
        assert case.parse({"schemes": "seed,midpoint"}).schemes == ("explicit", "midpoint")
        assert case.parse({"schemes": ("explicit", "seed")}).schemes == ("explicit",)
        assert "e.g. explicit,midpoint" in "\n".join(case.usage())


def test_platelet_shear_final_values_are_taken_at_the_end_of_the_run():
    """t_end = 2.3e-6 s at dt = 2e-8 s: 115 steps, shapes sampled every round(5.75) = 6 steps
    (the last at step 114), so the final values need one more measurement after the run."""
    import warnings

    import ibframe
    from validation.cases import platelet_shear as P
    from validation.cases._common import shear_cell_scene

    r = P.run(P.Options(shear_rates=(1200.0,), t_end=2.3e-6))["results"][0]
    assert r["steps"] == 115
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ibframe.errors.IbframeWarning)
        sim = ibframe.build(ibframe.load_scene(shear_cell_scene(
            "platelet_shear", "lbm", 1200.0, 2e-8, 2.3e-6, {"kind": "platelet"})))
    sim.run(until=2.3e-6, progress=False, output=False)
    dev, ar = P.shape_deviation(sim)
    assert (r["final_radial_deviation"], r["final_axis_ratio_minus_1"]) == (dev, ar)
    assert r["max_radial_deviation"] >= dev and r["max_axis_ratio_minus_1"] >= ar


@options
class _ToyOptions:
    n: Integer(ge=1) = 2
    """How many squares (dimensionless). Default 2."""


def _toy_run(o) -> dict:
    return {"case": "toy", "squares": [i * i for i in range(o.n)]}


def _toy_figure(result, path):
    Path(path).write_bytes(b"not really a PNG")
    return [Path(path)]


@pytest.fixture
def toy_case():
    case = Case("toy", "a case registered from the test suite", _ToyOptions, _toy_run,
                lambda r: [f"toy: {len(r['squares'])} squares"], _toy_figure)
    register(CASES, "toy", case)
    try:
        yield case
    finally:
        unregister(CASES, "toy")


def test_a_case_registered_in_the_tests_is_listed_and_runs(toy_case, tmp_path, capsys):
    assert main(["validate", "--list"]) == 0
    assert "  toy " in capsys.readouterr().out
    out = tmp_path / "toy.json"
    assert main(["validate", "toy", "--n", "4", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.splitlines() == ["toy: 4 squares", f"wrote {out}", f"wrote {out.with_suffix('.png')}"]
    assert json.loads(out.read_text()) == {"case": "toy", "squares": [0, 1, 4, 9]}
    err = _one_line_error(capsys, ["validate", "toy", "--n", "0"])
    assert err == "error: validate toy: --n must be a whole number >= 1, got '0'"
    assert main(["validate", "toy", "--help"]) == 0
    assert "--n" in capsys.readouterr().out


def test_a_benchmark_runs_through_the_cli(tmp_path, capsys):
    out = tmp_path / "b.json"
    assert main(["bench", "fftns", "--size", "32", "--steps", "2", "--json", str(out)]) == 0
    r = json.loads(out.read_text())
    assert r["solver"] == "fftns" and r["size"] == 32 and r["steps"] == 2
    assert r["seconds_per_step"] > 0 and set(r["split_seconds"]) >= {"fluid", "spread"}
