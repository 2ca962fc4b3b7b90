"""Decaying Taylor-Green vortex on a fully periodic 50 um box against the exact decay
exp(-2 nu k^2 t): spatial order, temporal order (FFT solver) and the effective viscosity.

    ibframe validate taylor-green --solver fftns --json results/tg_fft.json
"""
from __future__ import annotations

import math
import time

import numpy as np

from ibframe.scene import load_scene
from ibframe.simulation import build

from ..base import (Case, Choice, Integer, Integers, Real, SolverName, Switch, options,
                    plan_steps, run_sim)
from ._common import (CASE_MAX_MACH, DENSITY, NU, TAU_RULE, VISCOSITY, check_lbm_mach,
                      check_scenes, convergence_figure, convergence_summary, lbm_dt,
                      observed_orders)

TG_LENGTH = 50e-6   # box side [m]
TG_U0 = 0.05        # velocity amplitude [m/s]  (Re = U0 L / nu ~ 2)


@options
class Options:
    solver: SolverName() = "lbm"
    """Fluid solver (a registered one: lbm, fftns). Default lbm."""
    resolutions: Integers(ge=4, at_least=2, purpose="resolutions for an observed order") = (
        16, 32, 64)
    """Nodes along each side of the box (>= 4: the delta kernel's support; at least two, each
    once), one run each, e.g. 16,32,64 (the default)."""
    tau: Real(gt=0.5, what=TAU_RULE) = 0.8
    """LBM relaxation time kept fixed under refinement; sets dt = (tau - 1/2) h^2 / (3 nu) of
    the spatial study for every solver (dimensionless, > 1/2). Default 0.8."""
    collision: Choice("bgk", "trt") = "bgk"
    """LBM collision operator: bgk or trt. Default bgk."""
    temporal_n: Integer(ge=4) = 32
    """Nodes along each side of the grid of the temporal study (solvers other than lbm).
    Default 32."""
    temporal_steps: Integers(ge=1, example="8,16,32,64", at_least=2,
                             purpose="step counts for an observed temporal order") = (8, 16, 32, 64)
    """Step counts of the temporal study (dt = t_end / steps; at least two, each once), e.g.
    8,16,32,64 (the default)."""
    t_end_decay: Real(gt=0) = 1.0
    """End time in units of the velocity decay time 1 / (2 nu k^2) (dimensionless). Default 1."""
    advection: Switch() = True
    """FFT solver: keep the advection term (true, the default) or solve Stokes flow (false)."""
    precision: Choice("float64", "float32") = "float64"
    """LBM storage precision: float64 or float32. Default float64."""
    resolutions_only: Switch() = False
    """Skip the temporal study (true/false). Default false."""


def taylor_green_velocity(x, y, U0, k):
    """u = U0 (-cos kx sin ky, sin kx cos ky), shape (2, ny, nx) for node coordinates x, y."""
    X, Y = np.meshgrid(x, y)
    return U0 * np.stack([-np.cos(k * X) * np.sin(k * Y), np.sin(k * X) * np.cos(k * Y)])


def _tg_steps(dt, t_end) -> int:
    """Steps of a run to t_end [s] at dt [s]: t_end / dt, rounded, at least one."""
    return max(1, int(round(t_end / dt)))


def _tg_scene(solver, n, dt, t_end, collision="bgk", extra=None) -> dict:
    """The scene dict of one Taylor-Green run: n x n periodic box, :func:`_tg_steps` steps of
    dt [s]."""
    h = TG_LENGTH / n
    steps = _tg_steps(dt, t_end)
    raw = {"name": f"taylor_green_n{n}", "solver": solver,
           "domain": {"length": f"{TG_LENGTH!r} m", "width": f"{TG_LENGTH!r} m", "h": f"{h!r} m",
                      "y_boundary": "periodic"},
           "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
           "time": {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"},
           "lbm": {"collision": collision, "max_mach": CASE_MAX_MACH},
           "output": {"profile_plot": False}}
    for k, v in (extra or {}).items():
        raw.setdefault(k, {}).update(v)
    return raw


def _tg_run(solver, n, dt, t_end, collision="bgk", extra=None, label=None):
    """One Taylor-Green run: returns (final velocity, exact continuous, exact semi-discrete, E0,
    E(t), t, steps, wall seconds, report)."""
    h = TG_LENGTH / n
    scene = load_scene(_tg_scene(solver, n, dt, t_end, collision, extra))
    sim = build(scene)
    g = sim.solver.ib_grid
    k = 2 * np.pi / TG_LENGTH
    u0 = taylor_green_velocity(g.x, g.y, TG_U0, k)
    sim.solver.initialize(velocity=u0)
    e0 = sim.solver.kinetic_energy()
    t0 = time.perf_counter()
    res = run_sim(sim, label or f"{solver} n={n}")
    wall = time.perf_counter() - t0
    t = sim.solver.t
    u = sim.solver.fields()["velocity"]
    exact = u0 * math.exp(-2 * NU * k * k * t)
    lam_h = (8.0 / h ** 2) * math.sin(k * h / 2) ** 2  # -symbol of the 5-point Laplacian
    semi = u0 * math.exp(-NU * lam_h * t)
    if sim.solver.staggered:
        # on a MAC grid the centre values given are averaged to the faces and the output
        # averaged back (FFTNSSolver.initialize, .fields): each average multiplies this mode by
        # cos(k h / 2), so the scheme's exact semi-discrete answer carries cos^2(k h / 2)
        semi = semi * math.cos(k * h / 2) ** 2
    return u, exact, semi, e0, sim.solver.kinetic_energy(), t, res.steps, wall, res.report


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def _t_end(o: Options) -> float:
    """End time [s]: ``t_end_decay`` velocity decay times 1 / (2 nu k^2)."""
    k = 2 * np.pi / TG_LENGTH
    return o.t_end_decay / (2 * NU * k * k)


def _extra(o: Options) -> dict:
    return {"fftns": {"advection": o.advection}, "lbm": {"precision": o.precision}}


def check(o: Options) -> None:
    """Refuse, before any work, options the solver cannot run: the LBM's lattice Mach number
    of the initial vortex (largest speed U0) at the coarsest grid, then the scene of every run
    (e.g. a grid whose size the FFT solver cannot plan), the temporal study's included."""
    if o.solver == "lbm":
        n0 = min(o.resolutions)
        check_lbm_mach(TG_U0, o.tau, n0, TG_LENGTH / n0, "the vortex's largest speed")
    t_end, extra = _t_end(o), _extra(o)
    raws = [(_tg_scene(o.solver, n, lbm_dt(o.tau, TG_LENGTH / n), t_end, o.collision, extra),
             f"--resolutions {n}") for n in o.resolutions]
    if o.solver != "lbm" and not o.resolutions_only:   # one grid: its first run stands for all
        m = o.temporal_steps[0]
        raws.append((_tg_scene(o.solver, o.temporal_n, t_end / m, t_end, o.collision, extra),
                     f"--temporal-n {o.temporal_n}"))
    check_scenes(raws, f"--solver {o.solver}")


def run(o: Options) -> dict:
    """Decaying Taylor-Green vortex against the exact decay exp(-2 nu k^2 t).

    Spatial study: diffusive scaling dt = (tau - 1/2) h^2 / (3 nu) at ``resolutions``; error
    against the exact continuous solution. Temporal study (FFT solver): grid ``temporal_n``, a
    fixed end time, dt = t_end / steps; error against the exact solution of the spatially
    discrete equations (the mode decays with the 5-point Laplacian's eigenvalue, and the
    projected advection of this flow vanishes discretely), so only the time error is measured.
    The effective viscosity is recovered from the kinetic-energy decay E(t) = E0 exp(-4 nu k^2 t)
    at every grid.
    """
    solver, tau, collision = o.solver, o.tau, o.collision
    k = 2 * np.pi / TG_LENGTH
    t_end = _t_end(o)
    extra = _extra(o)
    temporal = solver != "lbm" and not o.resolutions_only
    plan_steps(sum(_tg_steps(lbm_dt(tau, TG_LENGTH / n), t_end) for n in o.resolutions)
               + (sum(_tg_steps(t_end / m, t_end) for m in o.temporal_steps) if temporal else 0))
    hs, errs, nu_eff, steps_l, walls = [], [], [], [], []
    for n in o.resolutions:
        h = TG_LENGTH / n
        dt = lbm_dt(tau, h)
        u, exact, semi, e0, e1, t, steps, wall, rep = _tg_run(solver, n, dt, t_end, collision, extra)
        hs.append(h)
        errs.append(_rel(u, exact))
        nu_eff.append(-math.log(e1 / e0) / (4 * k * k * t))
        steps_l.append(steps)
        walls.append(wall)
    pair, fit = observed_orders(hs, errs)
    out = {"case": "taylor-green", "solver": solver, "h": hs, "errors": errs,
           "observed_order": pair[-1] if pair else float("nan"), "pairwise_orders": pair,
           "fit_order": fit, "resolutions": list(o.resolutions), "steps": steps_l,
           "wall_seconds": walls, "nu_input_m2_s": NU, "nu_effective_m2_s": nu_eff,
           "nu_relative_error": [abs(v / NU - 1) for v in nu_eff],
           "parameters": {"tau": tau, "collision": collision, "U0_m_s": TG_U0,
                          "L_m": TG_LENGTH, "t_end_s": t_end, "advection": o.advection}}
    # the LBM's dt is tied to tau (diffusive scaling), so only the other solvers get the
    # temporal study
    if temporal:
        dts, terrs = [], []
        for m in o.temporal_steps:
            dt = t_end / m
            u, exact, semi, *_ = _tg_run(solver, o.temporal_n, dt, t_end, collision, extra,
                                         f"{solver} n={o.temporal_n} dt=t_end/{m}")
            dts.append(dt)
            terrs.append(_rel(u, semi))
        tpair, tfit = observed_orders(dts, terrs)
        out.update({"temporal_dt": dts, "temporal_errors": terrs,
                    "temporal_order": tpair[-1] if tpair else float("nan"),
                    "temporal_pairwise_orders": tpair, "temporal_grid": o.temporal_n})
    return out


summary = convergence_summary
figure = convergence_figure

CASE = Case("taylor-green", "decaying Taylor-Green vortex on a periodic box: spatial (and, FFT, "
            "temporal) order, effective viscosity", Options, run, summary, figure, check)
