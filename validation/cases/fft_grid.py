"""The classical solver at its best: the FFT solver's collocated grid against its staggered (MAC)
grid (``fftns.grid``) on the measures where IB methods on collocated grids are known to be weak
(issue 16) -- how much a membrane leaks, how much spurious velocity a membrane at equilibrium
drives, how well the tethered walls hold a Couette flow -- and what each costs per step.

    ibframe validate fft-grid --json results/fft_grid.json --png results/fft_grid.png

Per grid and resolution (nodes across the 10 um periodic box of ``ellipse-relaxation``):

* **leak**: the ellipse-relaxation run (the seed's platelet membrane, Table II, prestretched,
  relaxing from a 2.6 x 1.4 um ellipse): the enclosed area's drift per second, the final radius
  against the circle of the initial area, the final axis ratio;
* **spurious velocity**: the same membrane started as the circle of that area, already at its
  equilibrium shape (a uniform tension S (1/0.9 - 1) held by a pressure jump; the exact flow is
  u = 0): the largest speed in the box at the end and the area drift;
* **cost**: wall seconds per step of the circle run (FFTs and the IB work of one membrane);
* **tethered walls**: the ``couette`` case's start-up flow (top wall 5 mm/s) on the FFT solver at
  ``--couette-resolutions``: the relative L2 error against the analytic series and its order.

The ratios MAC / collocated per resolution are reported beside the numbers.
"""
from __future__ import annotations

import math

from ibframe.scene import load_scene

from ..base import Case, Choices, Integers, Threads, Time, options, plan_steps, scene_steps
from . import couette
from ._common import channel_convergence, check_scenes
from .ellipse_relaxation import AXES, BOX, MIN_NODES, relax_measure, relax_scene, time_step

GRIDS = ("collocated", "mac")


@options
class Options:
    grids: Choices(*GRIDS) = GRIDS
    """FFT-solver grids to compare, written a,b (collocated, mac). Default both."""
    resolutions: Integers(ge=MIN_NODES, example="20,40,80") = (20, 40, 80)
    """Nodes across the 10 um box of the membrane runs (>= 12), each once; dt = 4e-8 s x 20 / n
    (as ellipse-relaxation). Default 20,40,80."""
    t_end: Time(gt=0) = 3e-3
    """Simulated time of each membrane run, e.g. '3 ms'. Default 3 ms."""
    couette_resolutions: Integers(ge=8, example="16,32,64") = (16, 32, 64)
    """Nodes across the 50 um channel of the Couette runs, each once. Default 16,32,64."""
    threads: Threads() = 1
    """Threads of every run (1 gives the per-step cost of one core). Default 1."""


def _grid_sections(grid: str, threads: int) -> dict:
    return {"fftns": {"grid": grid}, "machine": {"threads": threads}}


def membrane_scene(o: Options, grid: str, n: int, circle: bool) -> dict:
    """The scene dict of one membrane run: the ellipse (or, ``circle``, the circle of its area)
    on n nodes across the box, on the FFT solver's ``grid``."""
    r = math.sqrt(AXES[0] * AXES[1])
    raw = relax_scene("fftns", "explicit", BOX / n, time_step(n), o.t_end,
                      axes=(r, r) if circle else AXES)
    raw["name"] = f"fft_grid_{'circle' if circle else 'ellipse'}_{grid}_{n}"
    raw.update(_grid_sections(grid, o.threads))
    return raw


def _couette_options(o: Options):
    return couette.Options(solver="fftns", resolutions=tuple(o.couette_resolutions))


def check(o: Options) -> None:
    """Refuse, before any work, a run shorter than one step and any scene the solver refuses."""
    n0 = min(o.resolutions)
    if o.t_end < time_step(n0):
        from ..base import OptionError
        raise OptionError(f"--t-end {o.t_end:g} s is shorter than one time step at {n0} nodes "
                          f"({time_step(n0):.3g} s): --t-end must be >= {time_step(n0):.3g} s")
    check_scenes(((membrane_scene(o, g, n, c), f"--grids {g} --resolutions {n}")
                  for g in o.grids for n in o.resolutions for c in (False, True)),
                 "fft-grid")
    couette.check(_couette_options(o))


def run(o: Options) -> dict:
    scenes = {(g, n, c): load_scene(membrane_scene(o, g, n, c))
              for g in o.grids for n in o.resolutions for c in (False, True)}
    plan_steps(sum(scene_steps(s) for s in scenes.values()))
    out = {"case": "fft-grid", "grids": {}, "resolutions": list(o.resolutions),
           "h_m": [BOX / n for n in o.resolutions], "t_end_s": o.t_end, "threads": o.threads,
           "couette_resolutions": list(o.couette_resolutions)}
    for g in o.grids:
        rec = {k: [] for k in ("ellipse_area_drift_per_s", "ellipse_radius_error",
                               "ellipse_final_axis_ratio", "circle_max_speed_m_s",
                               "circle_area_drift_per_s", "seconds_per_step")}
        for n in o.resolutions:
            e = relax_measure(scenes[g, n, False], f"{g} ellipse n={n}")
            c = relax_measure(scenes[g, n, True], f"{g} circle n={n}")
            rec["ellipse_area_drift_per_s"].append(e["area_drift_per_s"])
            rec["ellipse_radius_error"].append(e["radius_error"])
            rec["ellipse_final_axis_ratio"].append(e["final_axis_ratio"])
            rec["circle_max_speed_m_s"].append(c["max_speed_m_s"])
            rec["circle_area_drift_per_s"].append(c["area_drift_per_s"])
            rec["seconds_per_step"].append(c["wall_seconds"] / max(c["steps"], 1))
        cc = channel_convergence("couette", _couette_options(o),
                                 overrides=[f"fftns.grid='{g}'"])
        rec["couette"] = {"h_m": cc.h, "errors": cc.errors, "observed_order": cc.observed_order,
                          "tether_stiffness_N_m3": cc.parameters["tether_stiffness_N_m3"],
                          "wall_seconds": cc.wall_seconds}
        out["grids"][g] = rec
    if set(GRIDS) <= set(o.grids):
        m, c = out["grids"]["mac"], out["grids"]["collocated"]
        ratio = lambda a, b: [abs(x) / abs(y) if y else None for x, y in zip(a, b)]  # noqa: E731
        out["mac_over_collocated"] = {
            k: ratio(m[k], c[k]) for k in ("ellipse_area_drift_per_s", "circle_max_speed_m_s",
                                           "circle_area_drift_per_s", "seconds_per_step")}
        out["mac_over_collocated"]["couette_errors"] = ratio(m["couette"]["errors"],
                                                             c["couette"]["errors"])
    return out


def summary(r: dict) -> list[str]:
    lines = []
    for g, x in r["grids"].items():
        for k, n in enumerate(r["resolutions"]):
            lines.append(f"  {g:10s} n = {n:3d}: leak {x['ellipse_area_drift_per_s'][k]:+.3e} /s, "
                         f"radius error {x['ellipse_radius_error'][k]:.2e}, spurious speed "
                         f"{x['circle_max_speed_m_s'][k]:.2e} m/s (circle drift "
                         f"{x['circle_area_drift_per_s'][k]:+.2e} /s), "
                         f"{x['seconds_per_step'][k] * 1e3:.3f} ms/step")
        cc = x["couette"]
        lines.append(f"  {g:10s} Couette errors " + ", ".join(f"{e:.3e}" for e in cc["errors"])
                     + f" (order {cc['observed_order']:.2f})")
    if "mac_over_collocated" in r:
        for k, v in r["mac_over_collocated"].items():
            lines.append(f"  mac / collocated, {k}: " + ", ".join(
                "-" if q is None else f"{q:.3g}" for q in v))
    return lines


def figure(r: dict, path) -> list:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from pathlib import Path

    fig, ax = plt.subplots(2, 2, figsize=(9, 7))
    h = [x * 1e6 for x in r["h_m"]]
    for g, x in r["grids"].items():
        st = {"marker": "o" if g == "mac" else "s", "label": g}
        ax[0, 0].loglog(h, [abs(v) for v in x["ellipse_area_drift_per_s"]], **st)
        ax[0, 1].loglog(h, x["circle_max_speed_m_s"], **st)
        ax[1, 0].loglog([v * 1e6 for v in x["couette"]["h_m"]], x["couette"]["errors"], **st)
        ax[1, 1].loglog(r["resolutions"], [v * 1e3 for v in x["seconds_per_step"]], **st)
    for a, (xl, yl, t) in zip(ax.flat, [
            ("h [um]", "|area drift| [1/s]", "leak (ellipse relaxing)"),
            ("h [um]", "max |u| [m/s]", "spurious velocity (circle at equilibrium)"),
            ("h [um]", "relative L2 error", "Couette start-up, tethered walls"),
            ("nodes across", "ms per step",
             "cost (" + (f"{r['threads']} thread" + ("s" if r['threads'] > 1 else "")
                         if r['threads'] else "automatic threads") + ")")]):
        a.set_xlabel(xl)
        a.set_ylabel(yl)
        a.set_title(t, fontsize=9)
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("FFT solver: collocated against staggered (MAC) grid")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return [path]


CASE = Case("fft-grid", "the FFT solver's collocated and staggered (MAC) grids: membrane leak, "
            "spurious velocity at equilibrium, tethered-wall Couette error, cost per step",
            Options, run, summary, figure, check)
