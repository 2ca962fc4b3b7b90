"""The near-wall treatment: does a body near the LBM's ghost-row wall move as it does near the FFT
solver's tethered-point wall? Crowl & Fogelson 2010, section 2.4, say the ghost rows give
near-wall IB motion "very much like" tethered walls; this case measures it.

    ibframe validate near-wall --json results/near_wall.json
    ibframe validate near-wall --kind rbc --gaps 1,2,4 --json results/near_wall_rbc.json

A cell (a platelet of the seed's Table II, 2 um, or a red cell of the 'reduced' preset, 8 um) is
released at rest with its lowest point ``gap`` above the bottom wall of a Couette channel (bottom
wall at rest, the top one moving at gamma W, so the undisturbed flow is u = gamma y), on each
solver and each grid, all at one dt per grid (the smallest of the solvers' automatic ones: the
LBM at the seed's tau, the FFT solver's wall Courant number, 0.7 of the cell's explicit limit),
so that the runs differ in the wall treatment alone. Measured over the second half of the run
(after the spin-up): the lateral position against time and its drift, the centroid's x-velocity
against the undisturbed gamma y_c, and the rotation rate of a tracked marker about the centroid
against the free-space rigid value -gamma / 2 (a red cell's membrane tank-treads instead).
Then, per gap and grid, the FFT solver's numbers against the LBM's.
"""
from __future__ import annotations

import math

import numpy as np

from ..base import Case, Choice, Integers, OptionError, Real, Reals, SolverNames, Threads, options, \
    plan_steps
from . import _cell_motion as cm
from ._common import couette_box_scene

#: the channel [m]: width W (walls at y = 0 and W) and periodic length, by kind
SIZES = {"platelet": (16e-6, 16e-6), "rbc": (32e-6, 32e-6)}
#: the cell's rest diameter [m], by kind (the scene's defaults)
DIAMETERS = {"platelet": 2e-6, "rbc": 8e-6}


@options
class Options:
    solvers: SolverNames() = ("lbm", "fftns")
    """Fluid solvers, written a,b: the first is the reference. Default lbm,fftns."""
    kind: Choice("platelet", "rbc") = "platelet"
    """The cell: platelet (Table II, 2 um; channel 16 um wide) or rbc (the 'reduced' preset,
    8 um, released flat; channel 32 um wide). Default platelet."""
    gaps: Reals(gt=0, unit="um", example="0.5,1,2,5") = (0.5, 1.0, 2.0, 5.0)
    """Distances [um] from the bottom wall to the cell's lowest point at release, each once.
    Default 0.5,1,2,5."""
    resolutions: Integers(ge=16, example="64,112") = (64, 112)
    """Nodes across the channel's width, each a grid (112 across 16 um is the seed's h = 1/7
    um). Default 64,112."""
    shear_rate: Real(gt=0, le=1e5) = 1100.0
    """Shear rate gamma [1/s] of the undisturbed flow. Default 1100 (the seed's wall shear
    rate)."""
    strain: Real(gt=0) = 5.0
    """Strain gamma t of each run. Default 5."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""


def _centre_height(o: Options, gap: float) -> float:
    """The centroid's height [m] at release: gap + the cell's half thickness (a platelet's
    radius; the red cell lies flat, its half thickness at the rim about 1.28 um)."""
    return gap * 1e-6 + (DIAMETERS["platelet"] / 2 if o.kind == "platelet" else RBC_HALF_THICK)


#: the biconcave red cell's largest half thickness [m] (Crowl & Fogelson 2010, eq. 14-15 give a
#: rim thickness of about 2.56 um for an 8 um cell)
RBC_HALF_THICK = 1.28e-6


def _scene(o: Options, solver: str, n: int, gap: float, dt: float) -> dict:
    W, L = SIZES[o.kind]
    cell = {"kind": o.kind, "center": [f"{L / 2!r} m", f"{_centre_height(o, gap)!r} m"]}
    if o.kind == "rbc":
        cell["preset"] = "reduced"
    return couette_box_scene(f"near_wall_{o.kind}", solver, L, W, W / n, 0.0, o.shear_rate * W,
                             dt, o.strain / o.shear_rate, [cell], threads=o.threads)


def grid_dt(o: Options, n: int) -> tuple[float, str]:
    """The one dt of grid n: the smallest of the solvers' automatic dts (module docstring), at
    the largest gap (the cell's limit does not depend on where it is)."""
    W = SIZES[o.kind][0]
    picks = [cm.capped_dt(_scene(o, s, n, max(o.gaps), 1e-9), s, W / n,
                          wall_speed=o.shear_rate * W) for s in o.solvers]
    return min(picks)


def check(o: Options) -> None:
    W = SIZES[o.kind][0]
    D = DIAMETERS[o.kind]
    top = max(o.gaps) * 1e-6 + 2 * _centre_height(o, 0.0)
    if top > W / 2:
        raise OptionError(f"--gaps {max(o.gaps):g}: the cell would reach {top * 1e6:.3g} um, "
                          f"past the channel's middle ({W / 2 * 1e6:.3g} um of {W * 1e6:.3g}); "
                          f"the gaps must be <= {(W / 2 - 2 * _centre_height(o, 0.0)) * 1e6:.3g}"
                          " um")
    for n in o.resolutions:
        if W / n > D / 4:
            raise OptionError(f"--resolutions {n}: h = {W / n * 1e6:.3g} um is coarser than a "
                              f"quarter of the {o.kind}'s {D * 1e6:g} um; use >= "
                              f"{math.ceil(4 * W / D)}")


def _unwrap(x: np.ndarray, period: float) -> np.ndarray:
    return x + period * np.concatenate([[0.0], np.cumsum(np.round(-np.diff(x) / period))])


def measure(series: dict, o: Options) -> dict:
    """Lateral position, drift, velocity and rotation over the second half of a run."""
    t = np.asarray(series["t"])
    L = SIZES[o.kind][1]
    x = _unwrap(np.asarray(series["cx"]), L)
    y = np.asarray(series["cy"])
    psi = np.unwrap(np.asarray(series["marker_angle"]))
    half = t >= t[-1] / 2
    g = o.shear_rate
    u = float(np.polyfit(t[half], x[half], 1)[0])
    w = float(np.polyfit(t[half], psi[half], 1)[0])
    yc = float(np.mean(y[half]))
    return {"y0_m": float(y[0]), "y_end_m": float(y[-1]), "drift_m": float(y[-1] - y[0]),
            "y_mean_second_half_m": yc, "velocity_m_s": u,
            "velocity_over_shear": u / (g * yc), "rotation_1_s": w,
            "rotation_over_rigid": w / (-g / 2),
            "series": {"t": t.tolist(), "y": y.tolist()}}


def run(o: Options) -> dict:
    rows = []
    dts = {n: grid_dt(o, n) for n in o.resolutions}
    plan_steps(sum(len(o.solvers) * len(o.gaps) * int(round(o.strain / o.shear_rate / dts[n][0]))
                   for n in o.resolutions))
    for n in o.resolutions:
        dt, why = dts[n]
        for gap in o.gaps:
            for s in o.solvers:
                sim, series, wall, warns = cm.run_cell(
                    _scene(o, s, n, gap, dt), f"{s} {n} across gap {gap:g} um",
                    1.0 / (cm.SAMPLES_PER_STRAIN * o.shear_rate))
                rows.append({"solver": s, "n_across": n, "h_m": SIZES[o.kind][0] / n,
                             "gap_um": gap, "dt_s": dt, "dt_rule": why, "wall_seconds": wall,
                             "shear_rate_measured_1_s": cm.measured_shear_rate(sim),
                             "area_drift": float(series["area"][-1] / series["area"][0] - 1),
                             "warnings": warns, **measure(series, o)})
    ref = o.solvers[0]
    diffs = []
    for r in rows:
        if r["solver"] == ref:
            continue
        b = next(q for q in rows if q["solver"] == ref and q["n_across"] == r["n_across"]
                 and q["gap_um"] == r["gap_um"])
        diffs.append({"solver": r["solver"], "against": ref, "n_across": r["n_across"],
                      "gap_um": r["gap_um"],
                      "drift_difference_m": r["drift_m"] - b["drift_m"],
                      "velocity_relative_difference": r["velocity_m_s"] / b["velocity_m_s"] - 1,
                      "rotation_relative_difference": r["rotation_1_s"] / b["rotation_1_s"] - 1,
                      "y_mean_difference_m": r["y_mean_second_half_m"]
                      - b["y_mean_second_half_m"]})
    return {"case": "near-wall", "kind": o.kind, "solvers": list(o.solvers),
            "shear_rate_1_s": o.shear_rate, "strain": o.strain,
            "channel_m": list(SIZES[o.kind]), "runs": rows, "differences": diffs}


def summary(r: dict) -> list[str]:
    out = [f"  near-wall, {r['kind']}, {r['shear_rate_1_s']:g} 1/s, strain {r['strain']:g}: "
           "over the second half: u / (gamma y), rotation / (-gamma/2), lateral drift"]
    for x in r["runs"]:
        out.append(f"  {x['solver']:6s} {x['n_across']:4d} across, gap {x['gap_um']:g} um: "
                   f"u/(gamma y) {x['velocity_over_shear']:.4f}, rotation "
                   f"{x['rotation_over_rigid']:.4f}, drift {x['drift_m'] * 1e6:+.4f} um "
                   f"(y {x['y0_m'] * 1e6:.3f} -> {x['y_end_m'] * 1e6:.3f} um), "
                   f"{x['wall_seconds']:.3g} s")
    for d in r["differences"]:
        out.append(f"  {d['solver']} - {d['against']}, {d['n_across']} across, gap "
                   f"{d['gap_um']:g} um: velocity {d['velocity_relative_difference']:+.2%}, "
                   f"rotation {d['rotation_relative_difference']:+.2%}, drift "
                   f"{d['drift_difference_m'] * 1e6:+.4f} um")
    out += [f"  verdict: {line}" for line in verdict(r)]
    return out


#: the differences within which the near-wall motion counts as "very much like" (the seed's
#: words, section 2.4): rotation and translation rates within 5 %, lateral drift within 0.05 um
ALIKE = {"rate": 0.05, "drift_m": 0.05e-6}


def verdict(r: dict) -> list[str]:
    """The seed's claim tested at the finest grid, one line per solver pair: within :data:`ALIKE`
    for rotation (a platelet's; not a red cell's, whose membrane tank-treads) and lateral drift
    at every gap, and from which gap on for translation."""
    out = []
    if not r["differences"]:
        return out
    n = max(d["n_across"] for d in r["differences"])
    pairs = sorted({(d["solver"], d["against"]) for d in r["differences"]})
    for s, a in pairs:
        dd = sorted((d for d in r["differences"] if d["n_across"] == n and d["solver"] == s
                     and d["against"] == a), key=lambda d: d["gap_um"])
        drift = max(abs(d["drift_difference_m"]) for d in dd)
        far = [d["gap_um"] for d in dd if all(abs(e["velocity_relative_difference"])
                                              <= ALIKE["rate"] for e in dd
                                              if e["gap_um"] >= d["gap_um"])]
        if r.get("kind", "platelet") == "rbc":
            # a red cell's membrane tank-treads: its marker's turning rate is near 0, not a
            # rigid rotation, and its relative difference says nothing
            turn = "rotation not compared (the membrane tank-treads)"
        else:
            rot = max(abs(d["rotation_relative_difference"]) for d in dd)
            turn = (f"rotation within {rot:.1%} "
                    f"({'alike' if rot <= ALIKE['rate'] else 'NOT alike'})")
        out.append(f"{s} against {a} at {n} across: {turn}, lateral drift within "
                   f"{drift * 1e6:.3f} um ({'alike' if drift <= ALIKE['drift_m'] else 'NOT alike'}),"
                   " translation within " f"{ALIKE['rate']:.0%} "
                   + (f"from a gap of {min(far):g} um" if far else "at no gap measured"))
    return out


def figure(r: dict, path) -> list:
    """Lateral position against strain (one panel per grid; colour per gap, line style per
    solver), and u / (gamma y) and rotation / (-gamma / 2) against the gap."""
    from pathlib import Path

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ns = sorted({x["n_across"] for x in r["runs"]})
    gaps = sorted({x["gap_um"] for x in r["runs"]})
    styles = ["-", "--", ":", "-."]
    fig, axes = plt.subplots(1, len(ns) + 2, figsize=(4.2 * (len(ns) + 2), 3.8))
    for ax, n in zip(axes, ns):
        for x in r["runs"]:
            if x["n_across"] != n:
                continue
            c = f"C{gaps.index(x['gap_um'])}"
            ls = styles[r["solvers"].index(x["solver"]) % len(styles)]
            t = np.asarray(x["series"]["t"]) * r["shear_rate_1_s"]
            ax.plot(t, (np.asarray(x["series"]["y"]) - x["y0_m"]) * 1e6, ls, color=c,
                    label=f"{x['solver']}, gap {x['gap_um']:g} um")
        ax.set_title(f"{n} across (h = {r['channel_m'][0] / n * 1e6:.3g} um)", fontsize=9)
        ax.set_xlabel("strain gamma t")
        ax.set_ylabel("lateral drift y - y0 [um]")
        ax.legend(fontsize=6)
    for ax, key, lab in ((axes[-2], "velocity_over_shear", "u / (gamma y)"),
                         (axes[-1], "rotation_over_rigid", "rotation / (-gamma / 2)")):
        for s in r["solvers"]:
            for n in ns:
                xs = [x for x in r["runs"] if x["solver"] == s and x["n_across"] == n]
                xs.sort(key=lambda x: x["gap_um"])
                ax.plot([x["gap_um"] for x in xs], [x[key] for x in xs],
                        "o" + styles[r["solvers"].index(s) % len(styles)],
                        label=f"{s}, {n} across")
        ax.set_xscale("log")
        ax.set_xlabel("gap to the wall at release [um]")
        ax.set_ylabel(lab)
        ax.legend(fontsize=6)
        ax.grid(True, alpha=0.3)
    fig.suptitle(f"near-wall {r['kind']}: ghost-row walls ({r['solvers'][0]}) against the "
                 "others", fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return [path]


CASE = Case("near-wall", "a platelet or red cell released near a wall in shear on each solver: "
            "lateral drift, velocity, rotation; the ghost-row wall against the tethered wall",
            Options, run, summary, figure, check)
