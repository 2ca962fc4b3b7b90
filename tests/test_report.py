"""validation/charts.py and validation/report.py: the report gathers each command's summary,
figures and wall time, and says which failed."""
import json

from validation import charts, report


def test_the_quick_set_names_both_solvers_and_every_entry():
    cmds = charts.commands(quick=True)
    labels = [label for label, _ in cmds]
    assert "couette_lbm" in labels and "couette_fftns" in labels and "poiseuille" in labels
    assert {label.split("_")[0] for label in labels} == set(charts.ENTRIES)
    assert all(args[0] in ("validate", "compare") for _, args in cmds)


def test_report_gathers_summaries_figures_and_failures(tmp_path):
    from validation.cases import compare
    res = {"case": "compare", "scene": "p", "metric": "profile", "points": [
        {"solver": "lbm", "scheme": "explicit", "n_across": 8, "outcome": "ran", "dt_s": 1e-7,
         "dt_rule": "given", "error": 0.02, "is_reference": False, "wall_seconds": 0.5,
         "pareto": True}], "pareto_front": [0]}
    (tmp_path / "poiseuille.json").write_text(json.dumps(res))
    (tmp_path / "poiseuille.png").write_bytes(b"png")
    (tmp_path / "charts.json").write_text(json.dumps({"quick": True, "runs": [
        {"label": "poiseuille", "command": "ibframe compare x.toml", "rc": 0,
         "wall_seconds": 12.5, "error": None},
        {"label": "couette_lbm", "command": "ibframe validate couette", "rc": 2,
         "wall_seconds": 1.0, "error": "error: validate couette: --x is not an option"}]}))
    text = report.build(tmp_path, tmp_path / "REPORT.md")
    for line in compare.summary(res):
        assert line in text
    assert "![poiseuille](./poiseuille.png)" in text
    assert "Failed: error: validate couette: --x is not an option" in text
    assert "| total | | 14 s |" in text
    assert "| poiseuille | lbm | profile error, 8 across (explicit) | 2.00e-02 in 0.5 s | 12.5 s |" in text


def test_headline_rows_of_a_convergence_study_and_the_fft_grid_ratios():
    rows = report.headline({"case": "couette", "solver": "fftns", "h": [2e-6, 1e-6],
                            "errors": [0.1, 0.05], "observed_order": 1.0})
    assert rows == [("fftns", "finest-grid L2 error (h = 1e-06 m), order", "5.00e-02, 1.00")]
    rows = report.headline({"case": "fft-grid", "mac_over_collocated": {"x": [0.5, None]}})
    assert rows == [("fftns mac / collocated", "x", "0.5, -")]
    assert report.headline({"case": "unknown"}) == []
