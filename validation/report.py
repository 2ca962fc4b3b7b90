"""The validation report: REPORT.md from the outputs of ``validation/charts.py`` (issue 16).

    python validation/report.py results/charts [--report validation/REPORT.md]

For every command that ``charts.py`` ran (``DIR/charts.json``): the command, its exit code and
wall time (one table), each case's error against its reference and its cost (a second table,
:func:`headline`), then per command the case's own summary of its JSON (the lines ``ibframe
validate`` prints, from the registered case's ``summary``) and its figures.
Nothing is measured here: the report only gathers what the runs wrote.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import sys
from pathlib import Path


def _summary(result: dict) -> list[str]:
    from ibframe.registry import CASES, available, lookup
    name = result.get("case")
    if name in available(CASES):
        try:
            return lookup(CASES, name).summary(result)
        except (KeyError, TypeError, ValueError) as exc:   # a result of an older version
            return [f"(summary unavailable: {type(exc).__name__}: {exc})"]
    return [f"(no registered case {name!r})"]


def _finest(r: dict, key: str = "errors"):
    k = min(range(len(r["h"])), key=lambda i: r["h"][i])
    return r[key][k]


def headline(result: dict) -> list[tuple[str, str, str]]:
    """(solver, what is measured, the value) rows of one case's result for the report's table:
    each case's error against its reference (analytic, the seed, the rigid body, the finest
    run) and the numbers its issue asks for. Unknown cases give no row."""
    name, solver = result.get("case"), result.get("solver", "")
    rows = []
    if name == "compare":
        for p in result["points"]:
            if p.get("outcome") == "ran" and p.get("error") is not None:
                rows.append((p["solver"], f"{result['metric']} error, {p['n_across']} across "
                             f"({p['scheme']})", f"{p['error']:.2e} in {p['wall_seconds']:.1f} s"))
    elif name in ("couette", "taylor-green", "poiseuille"):
        rows.append((solver, f"finest-grid L2 error (h = {min(result['h']):.3g} m), order",
                     f"{_finest(result):.2e}, {result['observed_order']:.2f}"))
    elif name == "ellipse-relaxation":
        for sch, r in result["schemes"].items():
            rows.append((solver, f"{sch}: radius error, area drift at h = {min(r['h']):.3g} m",
                         f"{_finest(r, 'radius_error'):.2e}, {_finest(r, 'area_drift_per_s'):+.2e} /s"))
    elif name == "rbc-shear":
        if result.get("inclination_deg") is not None:
            c = result["compared"]
            rows.append((solver, f"{result['regime']}: inclination, axis ratio (minus the seed's "
                         "17 deg, 5.3)", f"{result['inclination_deg']:.2f} deg ({c['seed']['inclination_deg']:+.2f}), "
                         f"{result['axis_ratio']:.3f} ({c['seed']['axis_ratio']:+.2f})"))
        else:
            rows.append((solver, "regime", str(result.get("regime"))))
    elif name == "kernel-mobility":      # the stiffest bodies: motion over the rigid body's
        top = max(x["stiffness_factor"] for x in result["summary"])
        for x in result["summary"]:
            if x["stiffness_factor"] == top:
                v = x["mean_ratio"]
                rows.append((solver, f"{x['kernel']}: {x['shape']} in {x['flow']} flow, "
                             f"x{top:g} stiff: motion / rigid body's",
                             "blew up" if v is None else f"{v:.3f}"))
    elif name == "cell-free-layer":
        runs = result["runs"]
        for r in runs:
            rows.append((solver, f"{r['n_across']} across: layer (membrane), mean velocity",
                         f"{r['cfl_membrane_mean_um']:.2f} um, {r['mean_velocity_m_s'] * 1e3:.2f} mm/s"))
    elif name == "stiff-membrane":
        for r in result["results"]:
            rows.append((solver, f"{r['scheme']}, {r['modulus']} {r['value']:g}: dt_max, "
                         "the seed's 2e-8 s", f"{r['dt_max_s']:.3g} s, "
                         + ("stable" if r.get("seed_dt_stable") else
                            f"unstable ({r.get('seed_dt_over_limit', float('nan')):.2g}x)")))
    elif name == "near-wall":
        for d in result["differences"]:
            rows.append((f"{d['solver']} - {d['against']}", f"gap {d['gap_um']:g} um, "
                         f"{d['n_across']} across: velocity, rotation",
                         f"{d['velocity_relative_difference']:+.1%}, "
                         f"{d['rotation_relative_difference']:+.1%}"))
    elif name == "fft-grid":
        for k, v in result.get("mac_over_collocated", {}).items():
            rows.append(("fftns mac / collocated", k, ", ".join(
                "-" if q is None else f"{q:.3g}" for q in v)))
    return rows


def build(folder: Path, report: Path) -> str:
    """The report's Markdown text (module docstring); figure paths relative to ``report``."""
    rec = json.loads((folder / "charts.json").read_text())
    rel = os.path.relpath(folder, report.parent)
    lines = [f"# Validation report ({'quick' if rec['quick'] else 'default'} set)", "",
             f"Generated by `python validation/report.py {folder}` on "
             f"{datetime.date.today().isoformat()} from the outputs of `python validation/"
             f"charts.py{' --quick' if rec['quick'] else ''} --out {folder}`; every figure and "
             "number is the run's own.", "",
             "| command | exit code | wall |", "|---|---|---|"]
    for r in rec["runs"]:
        lines.append(f"| `{r['command']}` | {r['rc']} | {r['wall_seconds']:.1f} s |")
    lines.append(f"| total | | {sum(r['wall_seconds'] for r in rec['runs']):.0f} s |")
    lines += ["", "## Error and cost per case", "",
              "| command | solver | measured | value | command wall |", "|---|---|---|---|---|"]
    for r in rec["runs"]:
        j = folder / f"{r['label']}.json"
        if r["rc"] or not j.exists():
            continue
        try:
            rows = headline(json.loads(j.read_text()))
        except (KeyError, TypeError, ValueError, IndexError) as exc:   # an older result
            rows = [("", "(unreadable)", f"{type(exc).__name__}: {exc}")]
        for solver, what, value in rows:
            lines.append(f"| {r['label']} | {solver} | {what} | {value} | "
                         f"{r['wall_seconds']:.1f} s |")
    for r in rec["runs"]:
        lines += ["", f"## {r['label']}", "", f"`{r['command']}`: exit code {r['rc']}, "
                  f"{r['wall_seconds']:.1f} s"]
        if r["rc"]:
            lines += ["", f"Failed: {r['error']}"]
            continue
        j = folder / f"{r['label']}.json"
        if j.exists():
            lines += ["", "```text", *_summary(json.loads(j.read_text())), "```"]
        for png in sorted(folder.glob(f"{r['label']}*.png")):
            lines += ["", f"![{png.stem}]({rel}/{png.name})"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("folder", help="the --out folder of validation/charts.py")
    ap.add_argument("--report", help="the Markdown file (default: FOLDER/REPORT.md)")
    a = ap.parse_args(argv)
    folder = Path(a.folder)
    if not (folder / "charts.json").exists():
        print(f"error: {folder}: no charts.json (run validation/charts.py --out {folder} "
              "first)", file=sys.stderr)
        return 2
    report = Path(a.report) if a.report else folder / "REPORT.md"
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(build(folder, report))
    print(f"wrote {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
