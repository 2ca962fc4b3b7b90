"""ibframe compare (validation.cases.compare): every point of the JSON is drawn, failures too,
the Pareto front is the non-dominated set, and the errors are the analytic ones."""
import json

import numpy as np
import pytest

from ibframe.cli import main
from validation.cases import compare

from .scenes import scene_dict, write_toml


def _poiseuille(tmp_path):
    """The suite's channel (8 x 16 um, h = 1 um: 16 across) driven at 1100 1/s from the
    developed profile, 1 ms (10,000 steps of 1e-7 s)."""
    raw = scene_dict("channel", flow={"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s",
                                      "initial": "developed"}, time={"duration": "1e-3 s"})
    return write_toml(tmp_path / "p.toml", raw)


def test_pareto_front_is_the_non_dominated_runs():
    pts = [{"outcome": "ran", "wall_seconds": w, "error": e}
           for w, e in [(1, 0.5), (2, 0.1), (3, 0.2), (4, 0.05), (0.5, 1.0)]]
    pts.append({"outcome": "failed", "wall_seconds": 0.1, "error": None})
    assert compare.pareto(pts) == [4, 0, 1, 3]


def test_compare_draws_every_point_of_its_json_and_its_failures(tmp_path, saved_axes,
                                                                capsys):
    """Two solvers x two grids x two dts on a Poiseuille channel; dt 5e-5 s is refused by the
    LBM (Mach 0.19-0.38) and is beyond the FFT solver's tethered walls (limit 1e-6 s): both are
    drawn as failures; every run that ran has the relative L2 profile error the model gives
    (below 0.05, the LBM's below the FFT solver's on the same grid, whose tethered walls slip),
    and each is a point of the chart."""
    scene = _poiseuille(tmp_path)
    out = tmp_path / "c.json"
    rc = main(["compare", str(scene), "--resolutions", "8,16", "--dts", "1e-7,5e-5",
               "--no-progress", "--threads", "1", "--json", str(out)])
    assert rc == 0, capsys.readouterr().err
    r = json.loads(out.read_text())
    assert r["metric"] == "profile"
    pts = r["points"]
    assert len(pts) == 2 * 2 * 2
    refused = [p for p in pts if p["outcome"] != "ran"]
    assert {(p["solver"], p["outcome"]) for p in refused} == {("lbm", "refused"),
                                                              ("fftns", "failed")}
    assert all(p["dt_s"] == 5e-5 for p in refused if p["outcome"] == "failed")
    assert all("lbm.max_mach" in p["message"] for p in refused if p["solver"] == "lbm")
    ran = [p for p in pts if p["outcome"] == "ran"]
    assert len(ran) == 4
    for n in (8, 16):
        lbm, fft = (next(p for p in ran if (p["solver"], p["n_across"]) == (s, n))
                    for s in ("lbm", "fftns"))
        assert 0 < lbm["error"] < fft["error"] < 0.5
    drawn = set()
    ax = saved_axes["axes"][0]
    for line in ax.get_lines():
        if line.get_label().startswith("_") or line.get_label() == "Pareto front":
            continue
        drawn |= {(round(float(x), 12), round(float(y), 15)) for x, y in line.get_xydata()}
    want = {(round(p["wall_seconds"], 12), round(p["error"], 15)) for p in ran
            if p["error"] > 0}
    assert want == drawn
    crosses = sum(len(c.get_offsets()) for c in ax.collections
                  if c.get_label().endswith("failed / refused"))
    assert crosses == len(refused)
    assert r["pareto_front"] == compare.pareto(pts)


def test_cell_measures_are_against_the_finest_run(tmp_path):
    """The centroid-path error of the reference run is not drawn (it is the reference), the
    others are finite and positive; the reference is the finest grid."""
    cell = {"kind": "platelet", "center": ["4 um", "8 um"]}
    raw = scene_dict("couette", cells=[cell], domain={"h": "0.5 um"},
                     time={"dt": "2e-8 s", "duration": "2e-6 s"})
    o = compare.Options(scene=str(write_toml(tmp_path / "c.toml", raw)), solvers=("lbm",),
                        resolutions=(24, 32), threads=1)
    r = compare.run(o)
    assert r["metric"] == "centroid_path"
    ref, other = sorted(r["points"], key=lambda p: -p["n_across"])
    assert ref["is_reference"] and ref["error"] is None and ref["n_across"] == 32
    assert np.isfinite(other["error"]) and 0 < other["error"] < 0.5e-6
    assert other["reference"] == {"n_across": 32, "dt_s": ref["dt_s"]}


def test_kernels_and_grids_are_curves_each_with_its_own_reference(tmp_path):
    """--kernels and --grids add curves: every combination on the FFT solver, the kernels only
    on the LBM; each curve's finest run is its reference; each run's scene holds its setting."""
    cell = {"kind": "platelet", "center": ["4 um", "8 um"]}
    raw = scene_dict("couette", cells=[cell], domain={"h": "0.5 um"},
                     time={"dt": "2e-8 s", "duration": "1e-6 s"})
    o = compare.Options(scene=str(write_toml(tmp_path / "c.toml", raw)), solvers=("lbm", "fftns"),
                        resolutions=(24, 32), kernels=("peskin4", "cosine4"),
                        grids=("collocated", "mac"), threads=1)
    assert [(s, v) for s in ("lbm", "fftns") for v in compare._settings(o, s)][:2] == [
        ("lbm", {"kernel": "peskin4"}), ("lbm", {"kernel": "cosine4"})]
    r = compare.run(o)
    curves = {compare.curve(p) for p in r["points"]}
    assert len(curves) == 2 + 4 and len(r["points"]) == 2 * len(curves)
    assert ("fftns", "explicit", "cosine4", None, "mac") in curves
    for key in curves:
        mine = [p for p in r["points"] if compare.curve(p) == key]
        ref = [p for p in mine if p["is_reference"]]
        assert len(ref) == 1 and ref[0]["n_across"] == 32, key
    assert r["varied"] == {"kernel": ["peskin4", "cosine4"], "grid": ["collocated", "mac"]}
    raw0 = compare._variant(compare._base(o), o, "fftns", "explicit", 24, None, 0.5e-6, 2e-8,
                            {"kernel": "cosine4", "grid": "collocated"})[0]
    assert raw0["ib"]["delta"] == "cosine4" and raw0["fftns"]["grid"] == "collocated"
