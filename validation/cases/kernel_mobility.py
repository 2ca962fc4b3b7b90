"""Do the delta kernels let a stiff body move like a rigid one? A stiff circular capsule and a
stiff elliptical one, for every registered kernel, at several positions relative to the grid and
several stiffnesses from the seed's platelet (Crowl & Fogelson 2010, Table II: S = 1e-1 dyn/cm,
E_B = 2e-11 dyn cm) up: how fast they translate with a uniform flow and rotate in simple shear,
against the rigid-body values.

    ibframe validate kernel-mobility --solver lbm --json results/kernel_mobility_lbm.json

Rigid-body values. In a uniform flow U a body moves at U. In simple shear gamma (clockwise
vorticity) a circle turns at gamma / 2, and a rigid ellipse with semi-axes a > b at Jeffery's
rate d theta / dt = -gamma (a^2 sin^2 theta + b^2 cos^2 theta) / (a^2 + b^2) (the 2D form); the
case compares the angle a body turned over the run with the angle those rates give over the same
time (a ratio: 1 is rigid-body motion), and its centre's speed with the flow's at the centre.
Why a kernel could fall short: Peskin's kernels satisfy the first-moment condition (a linear
velocity field, hence a rotation, is interpolated exactly wherever a marker sits); the seed's
cosine kernel (eq. 10) does not (REFERENCES.md, "Delta kernels and stiff bodies").
"""
from __future__ import annotations

import dataclasses
import math
import time
import warnings

import numpy as np

from ibframe.errors import IbframeWarning, SimulationError
from structures.membrane import DYN_CM, DYN_PER_CM

from ..base import Case, Reals, SolverName, Threads, options, plan_steps
from ._cell_motion import capped_dt
from ._common import NU, check_scenes, couette_box_scene

#: the seed's platelet (Table II): Hooke S [dyn/cm] and bending modulus E_B [dyn cm]; the sweep
#: multiplies both by each --stiffness factor
PLATELET_S, PLATELET_EB = 1e-1, 2e-11
#: the bodies: a circle of radius 1 um (the seed's platelet) and an ellipse of semi-axes 1.5 and
#: 0.75 um [m]
CIRCLE_R = 1e-6
ELLIPSE_AXES = (1.5e-6, 0.75e-6)
#: the box [m] (12 um square) and its grid spacing [m] (8 points across the platelet)
BOX = 12e-6
H = 0.25e-6
#: the shear rate [1/s] and the uniform flow's speed [m/s]
SHEAR_RATE = 1200.0
UNIFORM_SPEED = 5e-3
#: strain gamma t of the shear runs, and the uniform flow's run: the time it takes to carry a
#: body 3 grid spacings
STRAIN = 2.0
UNIFORM_TRAVEL = 3 * H
#: the flow starts from rest: the motion is measured after this spin-up time [s], ten times the
#: slowest transient's e-folding time W^2 / (pi^2 nu) (``ibframe.flow``), which leaves
#: exp(-10) of it
SETTLE = 10 * BOX ** 2 / (math.pi ** 2 * NU)
#: the fraction of the measured explicit-IB limit the runs take (see :func:`stable_dt`)
DT_SAFETY = 0.5


def KernelNames():
    """Names of registered delta kernels (``ibframe.delta.DELTA_KERNELS``), written ``a,b``."""
    from typing import Annotated

    from pydantic import BeforeValidator

    from ..base import _fail, _items

    def _v(v):
        names = _kernels()
        items = _items(v)
        what = "comma-separated delta kernels from: " + ", ".join(names)
        if not items or not all(isinstance(k, str) and k.strip() in names for k in items):
            _fail(what)
        chosen = [k.strip() for k in items]
        if len(set(chosen)) != len(chosen):
            _fail(what + ", each once")
        return tuple(chosen)

    return Annotated[tuple[str, ...], BeforeValidator(_v)]


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    stiffness: Reals(gt=0, example="1,10,100,1000") = (1.0, 10.0, 100.0, 1000.0)
    """Factors on the seed's platelet (S = 1e-1 dyn/cm and E_B = 2e-11 dyn cm both scaled),
    each once, one set of runs each. Default 1,10,100,1000."""
    offsets: Reals(ge=0, example="0,0.25,0.5") = (0.0, 0.25, 0.5)
    """Positions of the body's centre relative to the grid, in units of h (added to x and y),
    each once. Default 0,0.25,0.5."""
    kernels: KernelNames() = dataclasses.field(default_factory=lambda: tuple(_kernels()))
    """Delta kernels measured, e.g. cosine4,peskin4 (registered ones, each once). Default:
    every registered kernel."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""


def body_table(shape: str, factor: float, center) -> dict:
    """The [[cells]] table of the stiff body (``shape``: 'circle' or 'ellipse') with the seed's
    platelet moduli times ``factor``."""
    cell = {"center": [f"{center[0]!r} m", f"{center[1]!r} m"],
            "stiffness": f"{PLATELET_S * factor * DYN_PER_CM!r} N/m",
            "bending_modulus": f"{PLATELET_EB * factor * DYN_CM!r} N*m"}
    if shape == "circle":
        cell.update(kind="platelet", diameter=f"{2 * CIRCLE_R!r} m")
    else:
        cell.update(kind="ellipse", axes=[f"{ELLIPSE_AXES[0]!r} m", f"{ELLIPSE_AXES[1]!r} m"])
    return cell


def mobility_scene(solver, delta, shape, factor, offset, flow, dt, threads=0) -> dict:
    """One body in the 12 um box: ``flow`` 'shear' (walls at -+ gamma W / 2) or 'uniform' (both
    walls at U), centre at the box centre plus ``offset`` h in x and y."""
    c = (BOX / 2 + offset * H, BOX / 2 + offset * H)
    if flow == "shear":
        lo, hi = -SHEAR_RATE * BOX / 2, SHEAR_RATE * BOX / 2
        t_end = SETTLE + STRAIN / SHEAR_RATE
    else:
        lo = hi = UNIFORM_SPEED
        t_end = SETTLE + UNIFORM_TRAVEL / UNIFORM_SPEED
    steps = max(1, math.ceil(t_end / dt - 1e-9))
    raw = couette_box_scene(f"mobility_{shape}", solver, BOX, BOX, H, lo, hi, dt, steps * dt,
                            [body_table(shape, factor, c)], threads)
    raw["ib"] = {"delta": delta}
    return raw


def stable_dt(solver: str, factor: float, shape: str, kernel: str) -> float:
    """The runs' dt [s]: :data:`DT_SAFETY` of the explicit-IB limit the built scene estimates,
    never above the dt at which the LBM would have the seed's tau (on both solvers, so that
    they run the same steps; :func:`validation.cases._cell_motion.capped_dt`)."""
    raw = mobility_scene(solver, kernel, shape, factor, 0.0, "shear", 1e-9)
    return capped_dt(raw, solver, H, DT_SAFETY)[0]


def _kernels() -> list[str]:
    from ibframe.delta import DELTA_KERNELS
    return list(DELTA_KERNELS)


def _plan(o: Options):
    """(shape, factor, offset, flow) of every run: shear for both shapes at every stiffness and
    offset; the uniform flow for the circle at the stiffest factor and every offset."""
    runs = [(shape, f, off, "shear") for shape in ("circle", "ellipse") for f in o.stiffness
            for off in o.offsets]
    runs += [("circle", max(o.stiffness), off, "uniform") for off in o.offsets]
    return runs


def check(o: Options) -> None:
    """Refuse, before any work, a scene the solver cannot build (every body, kernel and flow)."""
    dts = {(k, shape, f): stable_dt(o.solver, f, shape, k) for k in o.kernels
           for shape in ("circle", "ellipse") for f in o.stiffness}
    check_scenes(((mobility_scene(o.solver, k, shape, f, off, flow, dts[k, shape, f]),
                   f"--stiffness {f:g} --offsets {off:g} ({shape}, {flow}, ib.delta {k})")
                  for k in o.kernels for shape, f, off, flow in _plan(o)),
                 f"--solver {o.solver}")


def jeffery_angle(theta0: float, t: float, a: float, b: float, g: float) -> float:
    """The angle [rad] a rigid ellipse (semi-axes a > b) starting at theta0 reaches after time t
    in 2D simple shear of rate g (clockwise): tan theta = (b / a) tan(phi), phi falling at
    a b g / (a^2 + b^2); unwrapped (continuous in t)."""
    w = a * b * g / (a * a + b * b)
    phi0 = math.atan2(a * math.sin(theta0), b * math.cos(theta0))
    phi = phi0 - w * t
    # theta follows phi through the same branch: write phi = k pi + r, r in (-pi/2, pi/2]
    k = math.floor(phi / math.pi + 0.5)
    r = phi - k * math.pi
    return k * math.pi + math.atan2(b * math.sin(r), a * math.cos(r))


def _centroid(Y: np.ndarray) -> np.ndarray:
    """Area centroid (2,) [m] of a closed contiguous outline Y (N, 2)."""
    x, y = Y[:, 0], Y[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    A = 0.5 * np.sum(cr)
    return np.array([np.sum((x + xn) * cr), np.sum((y + yn) * cr)]) / (6 * A)


def measure(sim, shape: str, flow: str) -> dict:
    """Run ``sim`` through the spin-up (:data:`SETTLE`), then to its end, and measure the
    body's motion over the second part against the rigid-body values:
    ``ratio`` (turned angle / rigid-body angle in shear; centre speed / U in the uniform flow),
    the centre's drift speed against the flow at the centre, and the largest edge strain."""
    from ..base import run_sim as _run
    label = f"{sim.scene.ib.delta} {shape} {flow}"
    _run(sim, label, until=SETTLE)
    t_start = float(sim.solver.t)
    X0 = sim.cells.unwrapped(sim.structures.X, 0).copy()
    d0 = sim.cells.diagnostics(sim.structures.X)
    c0 = d0["centroid"][0].copy()
    th0 = float(d0["inclination"][0])
    incl = [th0]

    def sample(s):
        incl.append(float(s.cells.diagnostics(s.structures.X)["inclination"][0]))

    from ibframe.simulation import TimeInterval
    sim.add_callback(sample, TimeInterval(0.05 / SHEAR_RATE), "inclination")
    _run(sim, label)
    t = float(sim.solver.t) - t_start
    X1 = sim.cells.unwrapped(sim.structures.X, 0)
    d1 = sim.cells.diagnostics(sim.structures.X)
    c1 = d1["centroid"][0]
    dx = c1[0] - c0[0]
    dx -= sim.cells.Lx * round(dx / sim.cells.Lx)
    W = sim.scene.domain.width
    out = {"t_s": t, "max_strain": float(d1["max_stretch"][0] - 1)}
    if flow == "uniform":
        out["ratio"] = dx / (UNIFORM_SPEED * t)
        out["rigid_value"] = UNIFORM_SPEED
        out["measured"] = dx / t
        return out
    # rotation: the mean turn of the markers about the centroid (a rigid body: all the same)
    a0 = np.arctan2(*(X0 - _centroid(X0)).T[::-1])
    a1 = np.arctan2(*(X1 - _centroid(X1)).T[::-1])
    turn = float(np.mean(np.angle(np.exp(1j * (a1 - a0)))))
    if shape == "circle":
        rigid = -SHEAR_RATE * t / 2
    else:
        # the major axis' turn (sampled every 0.05 strain, unwrapped with period pi)
        incl.append(float(d1["inclination"][0]))
        rigid = jeffery_angle(th0, t, *ELLIPSE_AXES, SHEAR_RATE) - th0
        theta = np.unwrap(2 * np.asarray(incl)) / 2
        turn = float(theta[-1] - theta[0])
    out.update(ratio=turn / rigid, rigid_value=rigid, measured=turn,
               centre_speed_ratio=(dx / t) / (SHEAR_RATE * (c0[1] - W / 2))
               if abs(c0[1] - W / 2) > 1e-3 * H else None)
    return out


def run(o: Options) -> dict:
    from ibframe.scene import load_scene, steps_of
    from ibframe.simulation import build
    kernels = list(o.kernels)
    plan = _plan(o)
    dts = {(k, shape, f): stable_dt(o.solver, f, shape, k) for k in kernels
           for shape in ("circle", "ellipse") for f in o.stiffness}
    raws = [(k, p, mobility_scene(o.solver, k, *p, dts[k, p[0], p[1]], o.threads))
            for k in kernels for p in plan]
    plan_steps(sum(steps_of(load_scene(r))[0] for _, _, r in raws))
    rows = []
    for k, (shape, f, off, flow), raw in raws:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(load_scene(raw))
        t0 = time.perf_counter()
        try:
            with np.errstate(all="ignore"):
                m = measure(sim, shape, flow)
        except SimulationError as exc:     # a blow-up is a result: the body is too stiff here
            m = {"ratio": None, "unstable": str(exc).splitlines()[0]}
        rows.append({"kernel": k, "shape": shape, "stiffness_factor": f, "offset_h": off,
                     "flow": flow, "dt_s": dts[k, shape, f], "steps": int(sim.solver.step_count),
                     "wall_seconds": time.perf_counter() - t0, **m})
    return {"case": "kernel-mobility", "solver": o.solver, "h_m": H, "shear_rate_1_s": SHEAR_RATE,
            "uniform_speed_m_s": UNIFORM_SPEED, "strain": STRAIN, "circle_radius_m": CIRCLE_R,
            "ellipse_axes_m": list(ELLIPSE_AXES), "kernels": kernels, "results": rows,
            "summary": table(rows)}


def table(rows) -> list:
    """Per kernel, shape, flow and stiffness: the mean ratio over the offsets and its spread
    (largest - smallest: how much the answer depends on where the body sits on the grid)."""
    out = []
    keys = sorted({(r["kernel"], r["shape"], r["flow"], r["stiffness_factor"]) for r in rows},
                  key=lambda k: (k[0], k[1], k[2], k[3]))
    for k in keys:
        rr = [r for r in rows if (r["kernel"], r["shape"], r["flow"], r["stiffness_factor"]) == k]
        rs = [r["ratio"] for r in rr if r["ratio"] is not None]
        row = {"kernel": k[0], "shape": k[1], "flow": k[2], "stiffness_factor": k[3],
               "unstable_runs": len(rr) - len(rs), "mean_ratio": None, "spread": None,
               "worst_error": None}
        if rs:
            row.update(mean_ratio=float(np.mean(rs)), spread=float(np.max(rs) - np.min(rs)),
                       worst_error=float(np.max(np.abs(np.asarray(rs) - 1))))
        out.append(row)
    return out


def summary(result: dict) -> list[str]:
    lines = []
    for s in result["summary"]:
        what = {"shear": "rotation / rigid", "uniform": "speed / U"}[s["flow"]]
        if s["mean_ratio"] is None:
            lines.append(f"  {s['kernel']:8s} {s['shape']:7s} x{s['stiffness_factor']:<6g} "
                         f"{what}: unstable at every offset (dt {s.get('dt_s', 0):.3g} s)")
            continue
        lines.append(f"  {s['kernel']:8s} {s['shape']:7s} x{s['stiffness_factor']:<6g} {what}: "
                     f"{s['mean_ratio']:.4f} (spread over offsets {s['spread']:.2e}, worst error "
                     f"{100 * s['worst_error']:.2f} %"
                     + (f"; {s['unstable_runs']} unstable)" if s["unstable_runs"] else ")"))
    return lines


def figure(result: dict, path) -> list:
    from ..plots import plot_kernel_mobility
    return [plot_kernel_mobility(result, path)]


CASE = Case("kernel-mobility", "stiff circular and elliptical capsules with every delta kernel: "
            "rotation in shear and translation in a uniform flow against rigid-body motion",
            Options, run, summary, figure, check)
