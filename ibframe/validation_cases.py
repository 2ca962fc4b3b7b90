"""Validation cases behind ``ibframe validate CASE``: analytic flows at several resolutions.

Each case builds its scene in physical units for a list of resolutions (rows across the channel),
runs it with the chosen solver, measures the relative L2 velocity error against the analytic
solution and the observed order of convergence, and writes JSON (+ a PNG of error against h).

Resolutions are refined in diffusive scaling: dt = c h^2 / nu with c fixed, which for the LBM keeps
tau = 1/2 + 3 c fixed (the parameter ``tau`` below), so the error of the whole scheme (space and
time) is measured.
"""
from __future__ import annotations

import dataclasses
import json
import math
import time
import warnings
from pathlib import Path

import numpy as np

from .errors import IbframeWarning
from .flow import analytic_ux
from .scene import load_scene
from .simulation import build

# physical set-up shared by the channel cases (the seed's plasma in a 50 um channel)
WIDTH_UM = 50.0
VISCOSITY = "1.2 cP"
DENSITY = "1 g/cm^3"
NU = 1.2e-3 / 1000.0  # m^2/s


@dataclasses.dataclass
class CaseResult:
    case: str
    solver: str
    h: list
    errors: list
    observed_order: float
    pairwise_orders: list
    fit_order: float
    resolutions: list
    dt: list
    steps: list
    wall_seconds: list
    parameters: dict
    reports: list
    at_roundoff: bool = False
    """True when every error is below 1e-9: the scheme is exact for this flow and the observed
    order is round-off noise, not a convergence rate."""

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def observed_orders(h, errors):
    """Pairwise orders log(e_i/e_{i+1}) / log(h_i/h_{i+1}) and the least-squares slope."""
    h = np.asarray(h, float)
    e = np.asarray(errors, float)
    pair = [float(math.log(e[i] / e[i + 1]) / math.log(h[i] / h[i + 1])) if e[i + 1] > 0 and e[i] > 0
            else float("nan") for i in range(len(h) - 1)]
    ok = e > 0
    fit = float(np.polyfit(np.log(h[ok]), np.log(e[ok]), 1)[0]) if ok.sum() >= 2 else float("nan")
    return pair, fit


def _channel_scene(case: str, n: int, solver: str, tau: float, collision: str, t_end_diff: float,
                   nx: int, precision: str) -> dict:
    W = WIDTH_UM * 1e-6
    h = W / n
    dt = (tau - 0.5) * h * h / (3.0 * NU)
    t_end = t_end_diff * W * W / NU
    steps = max(1, int(round(t_end / dt)))
    flow = {"poiseuille": {"drive": "wall_shear_rate", "wall_shear_rate": "1100 1/s"},
            "couette": {"drive": "couette", "bottom_wall_velocity": "0 m/s",
                        "top_wall_velocity": "5 mm/s"}}[case]
    return {
        "name": f"{case}_n{n}",
        "solver": solver,
        "domain": {"length": f"{nx * h!r} m", "width": f"{W!r} m", "h": f"{h!r} m"},
        "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
        "flow": flow,
        "time": {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"},
        "lbm": {"collision": collision, "precision": precision, "max_mach": 0.3},
        "output": {"profile_plot": False},
    }


def run_channel_case(case: str, solver: str = "lbm", resolutions=(16, 32, 64), tau: float = 1.0,
                     collision: str = "bgk", t_end_diff: float | None = None, nx: int = 4,
                     precision: str = "float64", overrides=()) -> CaseResult:
    """Run a channel case at several resolutions and measure the error and its order.

    case : 'poiseuille' (wall shear rate 1100 1/s, from rest) or 'couette' (top wall 5 mm/s).
    tau : LBM relaxation time kept fixed under refinement (sets dt = (tau - 1/2) h^2 / (3 nu)).
    t_end_diff : end time in units of the diffusion time W^2/nu (default: 3 for Poiseuille, a
        steady state; 0.1 for Couette, inside the start-up transient).
    nx : nodes along the periodic x direction (the flows are x-invariant).
    """
    if t_end_diff is None:
        t_end_diff = {"poiseuille": 3.0, "couette": 0.1}[case]
    hs, errs, dts, steps, walls, reports = [], [], [], [], [], []
    extra = {}
    if solver == "fftns":
        # one tether stiffness for all grids (it must not need re-tuning): a quarter of the
        # largest stable one at the coarsest grid, dt_max = C sqrt(rho h / kappa)
        from .registry import get_solver
        coeff = getattr(get_solver("fftns"), "tether_dt_coefficient", 3.26)
        n0 = min(resolutions)
        raw0 = _channel_scene(case, n0, solver, tau, collision, t_end_diff, nx, precision)
        h0 = WIDTH_UM * 1e-6 / n0
        dt0 = float(raw0["time"]["dt"].split()[0])
        kappa = 0.25 * 1000.0 * h0 * (coeff / dt0) ** 2
        extra = {"fftns": {"tether_stiffness": f"{kappa!r} N/m^3"}}
    for n in resolutions:
        raw = _channel_scene(case, n, solver, tau, collision, t_end_diff, nx, precision)
        for k, v in extra.items():
            raw.setdefault(k, {}).update(v)
        scene = load_scene(raw, overrides=overrides)
        sim = build(scene)
        t0 = time.perf_counter()
        res = sim.run(progress=False, output=False)
        walls.append(time.perf_counter() - t0)
        fld = sim.solver.fields()["velocity"]
        g = sim.solver.ib_grid
        y = g.y[g.interior]
        exact = analytic_ux(scene, y, sim.solver.t)
        diff2 = np.sum((fld[0] - exact[:, None]) ** 2) + np.sum(fld[1] ** 2)
        err = math.sqrt(diff2 / (np.sum(exact ** 2) * fld.shape[2]))
        hs.append(scene.domain.width / n)
        errs.append(err)
        dts.append(scene.time.dt)
        steps.append(res.steps)
        reports.append(res.report)
    pair, fit = observed_orders(hs, errs)
    return CaseResult(case=case, solver=solver, h=hs, errors=errs,
                      observed_order=pair[-1] if pair else float("nan"), pairwise_orders=pair,
                      fit_order=fit, resolutions=list(resolutions), dt=dts, steps=steps,
                      wall_seconds=walls,
                      parameters={"tau": tau, "collision": collision, "t_end_over_W2_nu": t_end_diff,
                                  "tether_stiffness_N_m3": (float(extra["fftns"]["tether_stiffness"].split()[0])
                                                            if extra else None),
                                  "width_m": WIDTH_UM * 1e-6, "nu_m2_s": NU, "nx": nx,
                                  "precision": precision},
                      reports=reports, at_roundoff=bool(max(errs) < 1e-9))


# ---------------------------------------------------------------------------------------------
# Taylor-Green vortex on a fully periodic box
# ---------------------------------------------------------------------------------------------

TG_LENGTH = 50e-6   # box side [m]
TG_U0 = 0.05        # velocity amplitude [m/s]  (Re = U0 L / nu ~ 2)


def taylor_green_velocity(x, y, U0, k):
    """u = U0 (-cos kx sin ky, sin kx cos ky), shape (2, ny, nx) for node coordinates x, y."""
    X, Y = np.meshgrid(x, y)
    return U0 * np.stack([-np.cos(k * X) * np.sin(k * Y), np.sin(k * X) * np.cos(k * Y)])


def _tg_run(solver, n, dt, t_end, collision="bgk", extra=None):
    """One Taylor-Green run: returns (final velocity, exact continuous, exact semi-discrete, E0,
    E(t), t, steps, wall seconds, report)."""
    h = TG_LENGTH / n
    steps = max(1, int(round(t_end / dt)))
    raw = {"name": f"taylor_green_n{n}", "solver": solver,
           "domain": {"length": f"{TG_LENGTH!r} m", "width": f"{TG_LENGTH!r} m", "h": f"{h!r} m",
                      "y_boundary": "periodic"},
           "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
           "time": {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"},
           "lbm": {"collision": collision, "max_mach": 0.3}, "output": {"profile_plot": False}}
    for k, v in (extra or {}).items():
        raw.setdefault(k, {}).update(v)
    scene = load_scene(raw)
    sim = build(scene)
    g = sim.solver.ib_grid
    k = 2 * np.pi / TG_LENGTH
    u0 = taylor_green_velocity(g.x, g.y, TG_U0, k)
    sim.solver.initialize(velocity=u0)
    e0 = sim.solver.kinetic_energy()
    t0 = time.perf_counter()
    res = sim.run(progress=False, output=False)
    wall = time.perf_counter() - t0
    t = sim.solver.t
    u = sim.solver.fields()["velocity"]
    exact = u0 * math.exp(-2 * NU * k * k * t)
    lam_h = (8.0 / h ** 2) * math.sin(k * h / 2) ** 2  # -symbol of the 5-point Laplacian
    semi = u0 * math.exp(-NU * lam_h * t)
    return u, exact, semi, e0, sim.solver.kinetic_energy(), t, res.steps, wall, res.report


def _rel(a, b):
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def run_taylor_green(solver: str = "lbm", resolutions=(16, 32, 64), tau: float = 0.8,
                     collision: str = "bgk", temporal_n: int = 32, temporal_steps=(8, 16, 32, 64),
                     t_end_decay: float = 1.0, advection: bool = True, precision: str = "float64",
                     resolutions_only: bool = False) -> dict:
    """Decaying Taylor-Green vortex against the exact decay exp(-2 nu k^2 t).

    Spatial study: diffusive scaling dt = (tau - 1/2) h^2 / (3 nu) at ``resolutions``; error
    against the exact continuous solution. Temporal study (FFT solver): grid ``temporal_n``, a
    fixed end time, dt = t_end / steps; error against the exact solution of the spatially
    discrete equations (the mode decays with the 5-point Laplacian's eigenvalue, and the
    projected advection of this flow vanishes discretely), so only the time error is measured.
    The effective viscosity is recovered from the kinetic-energy decay E(t) = E0 exp(-4 nu k^2 t)
    at the finest grid.
    """
    k = 2 * np.pi / TG_LENGTH
    t_end = t_end_decay / (2 * NU * k * k)
    extra = {"fftns": {"advection": advection}, "lbm": {"precision": precision}}
    hs, errs, nu_eff, steps_l, walls = [], [], [], [], []
    for n in resolutions:
        h = TG_LENGTH / n
        dt = (tau - 0.5) * h * h / (3 * NU)
        u, exact, semi, e0, e1, t, steps, wall, rep = _tg_run(solver, n, dt, t_end, collision, extra)
        hs.append(h)
        errs.append(_rel(u, exact))
        nu_eff.append(-math.log(e1 / e0) / (4 * k * k * t))
        steps_l.append(steps)
        walls.append(wall)
    pair, fit = observed_orders(hs, errs)
    out = {"case": "taylor-green", "solver": solver, "h": hs, "errors": errs,
           "observed_order": pair[-1] if pair else float("nan"), "pairwise_orders": pair,
           "fit_order": fit, "resolutions": list(resolutions), "steps": steps_l,
           "wall_seconds": walls, "nu_input_m2_s": NU, "nu_effective_m2_s": nu_eff,
           "nu_relative_error": [abs(v / NU - 1) for v in nu_eff],
           "parameters": {"tau": tau, "collision": collision, "U0_m_s": TG_U0,
                          "L_m": TG_LENGTH, "t_end_s": t_end, "advection": advection}}
    if solver != "lbm" and not resolutions_only:
        dts, terrs = [], []
        for m in temporal_steps:
            dt = t_end / m
            u, exact, semi, *_ = _tg_run(solver, temporal_n, dt, t_end, collision, extra)
            dts.append(dt)
            terrs.append(_rel(u, semi))
        tpair, tfit = observed_orders(dts, terrs)
        out.update({"temporal_dt": dts, "temporal_errors": terrs,
                    "temporal_order": tpair[-1], "temporal_pairwise_orders": tpair,
                    "temporal_grid": temporal_n})
    return out


# ---------------------------------------------------------------------------------------------
# Stability of tethered walls: largest stable dt and slip against the tether stiffness
# ---------------------------------------------------------------------------------------------

def _tether_scene(n, dt, steps, stiffness, solver="fftns"):
    raw = _channel_scene("poiseuille", n, solver, 1.0, "bgk", 0.1, 4, "float64")
    raw["time"] = {"dt": f"{dt!r} s", "duration": f"{steps * dt!r} s"}
    raw["fftns"] = {"tether_stiffness": f"{stiffness!r} N/m^3", "advection": False}
    return load_scene(raw)


def _wall_displacement(sim) -> float:
    reps = sim.structures.reports(sim.solver.t)
    return max(r["max_displacement_m"] for r in reps.values())


def tether_run_is_stable(n, dt, stiffness, steps=1500, solver="fftns") -> bool:
    """Run ``steps`` steps of start-up Poiseuille flow; unstable if a wall marker ends up
    non-finite or displaced by more than h/2 from its target."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)  # probing past the limit on purpose
        sim = build(_tether_scene(n, dt, steps, stiffness, solver))
    h = sim.solver.ib_grid.h
    with np.errstate(all="ignore"):
        for i in range(steps):
            sim.scheme.step(sim.solver, sim.coupling, sim.structures)
            if i % 50 == 49:
                d = _wall_displacement(sim)
                if not (np.isfinite(d) and d < 0.5 * h):
                    return False
    return True


def largest_stable_dt(n, stiffness, lo=1e-10, hi=1e-4, iterations=14, solver="fftns") -> float:
    """Bisection in log dt for the largest stable time step (relative bracket (hi/lo)^(2^-it))."""
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        if tether_run_is_stable(n, mid, stiffness, solver=solver):
            lo = mid
        else:
            hi = mid
    return lo


def run_tether_stability(solver: str = "fftns", resolutions=(32,), stiffnesses=(1e8, 1e9, 1e10, 1e11),
                         **_ignored) -> dict:
    """Tethered walls (plane Poiseuille at 1100 1/s, 50 um channel, Stokes): for each grid and
    tether stiffness kappa, the largest stable dt (bisection) and its ratio to sqrt(rho h / kappa);
    then, at a dt stable for every kappa, the steady profile error, the wall markers' displacement
    and slip velocity against kappa."""
    rho = 1000.0
    rows = []
    for n in resolutions:
        h = WIDTH_UM * 1e-6 / n
        for k in stiffnesses:
            dtmax = largest_stable_dt(n, k, solver=solver)
            rows.append({"n": n, "h_m": h, "stiffness_N_m3": k, "dt_max_s": dtmax,
                         "coefficient": dtmax / math.sqrt(rho * h / k)})
    coeffs = [r["coefficient"] for r in rows]
    # slip and error against stiffness, finest grid, dt = half the smallest limit
    n = resolutions[-1]
    dt = 0.5 * min(r["dt_max_s"] for r in rows if r["n"] == n)
    W = WIDTH_UM * 1e-6
    steps = int(round(2.0 * W * W / NU / dt))
    slip = []
    for k in stiffnesses:
        sim = build(_tether_scene(n, dt, steps, k, solver))
        sim.run(progress=False, output=False)
        reps = sim.structures.reports(sim.solver.t)
        slip.append({"stiffness_N_m3": k, "profile_error": sim.profile_error(),
                     "max_displacement_m": max(r["max_displacement_m"] for r in reps.values()),
                     "max_slip_velocity_m_s": max(r["max_slip_velocity_m_s"] for r in reps.values()),
                     "expected_displacement_m": 1.2e-3 * 1100.0 / k})
    return {"case": "tether-stability", "solver": solver, "stability": rows,
            "dt_coefficient_min": min(coeffs), "dt_coefficient_max": max(coeffs),
            "law": "dt_max = C sqrt(rho h / kappa)", "slip": slip, "slip_dt_s": dt,
            "parameters": {"wall_shear_rate_1_s": 1100.0, "width_m": W, "delta": "cosine4",
                           "marker_spacing_h": 0.5, "advection": False, "steps_per_trial": 1500}}


def write_tether(result: dict, json_path, png_path=None):
    from .plots import plot_tether_stability
    json_path = Path(json_path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=1, default=float))
    png_path = Path(png_path) if png_path else json_path.with_suffix(".png")
    plot_tether_stability(result, png_path)
    return json_path, png_path


CASES = {
    "poiseuille": lambda **kw: run_channel_case("poiseuille", **kw).to_dict(),
    "couette": lambda **kw: run_channel_case("couette", **kw).to_dict(),
    "taylor-green": lambda **kw: run_taylor_green(**{k: v for k, v in kw.items()
                                                     if k not in ("t_end_diff",)}),
    "tether-stability": lambda **kw: run_tether_stability(**kw),
    "ellipse-relaxation": lambda **kw: run_ellipse_relaxation(
        **{k: v for k, v in kw.items() if k in ("solver", "resolutions", "t_end",
                                                       "marker_spacing")}),
    "platelet-shear": lambda **kw: run_platelet_shear(**{k: v for k, v in kw.items()
                                                         if k == "solver"}),
    "stiff-membrane": lambda **kw: run_stiff_membrane(**{k: v for k, v in kw.items()
                                                         if k == "solver"}),
}


def write_case(result: dict, json_path, png_path=None) -> tuple[Path, Path]:
    """Write the JSON (keys: case, solver, h [m], errors, observed_order, ...) and the PNG."""
    from .plots import plot_convergence
    json_path = Path(json_path)
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(result, indent=1, default=float))
    png_path = Path(png_path) if png_path else json_path.with_suffix(".png")
    p = result["parameters"]
    label = f"{result['solver']} {p.get('collision', '')} tau={p.get('tau', float('nan')):.3g}"
    if result["solver"] != "lbm":
        label = result["solver"]
    plot_convergence([{"label": label, "h": result["h"], "errors": result["errors"]}], png_path,
                     title=f"{result['case']}: observed order {result['observed_order']:.2f}")
    if "temporal_dt" in result:
        from .plots import plot_temporal_convergence
        plot_temporal_convergence(result["temporal_dt"], result["temporal_errors"],
                                  png_path.with_name(png_path.stem + "_temporal.png"),
                                  title=f"{result['case']} ({result['solver']}), grid "
                                        f"{result['temporal_grid']}^2: temporal order "
                                        f"{result['temporal_order']:.2f}")
    return json_path, png_path




# ---------------------------------------------------------------------------------------------
# Stiff membranes: largest stable dt of the explicit IB step with the seed's red cell
# ---------------------------------------------------------------------------------------------

SEED_H = 1e-6 / 7.0


def _shear_cell_scene(name, solver, shear_rate, dt, duration, cell, n=70, **sections):
    """One cell at the centre of an n x n Couette box at the seed's h = 1/7 um; the walls move
    at +-shear_rate L/2. The FFT solver's tethers get a tenth of their stable stiffness at dt."""
    L = n * SEED_H
    raw = {"name": name, "solver": solver,
           "domain": {"length": f"{L!r} m", "width": f"{L!r} m", "h": f"{SEED_H!r} m"},
           "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
           "flow": {"drive": "couette", "top_wall_velocity": f"{shear_rate * L / 2!r} m/s",
                    "bottom_wall_velocity": f"{-shear_rate * L / 2!r} m/s"},
           "time": {"dt": f"{dt!r} s", "duration": f"{duration!r} s"},
           "lbm": {"collision": "trt", "max_mach": 0.3},
           "fftns": {"tether_stiffness": f"{0.1 * 1000 * SEED_H * (3.26 / dt) ** 2!r} N/m^3"},
           "output": {"profile_plot": False},
           "cells": [{"center": [f"{L / 2!r} m", f"{L / 2!r} m"], **cell}]}
    raw.update(sections)
    return raw


def _stiff_scene(solver, scheme, dt, steps, area_modulus="5e2 dyn/cm"):
    return _shear_cell_scene("stiff_rbc", solver, 1100.0, dt, steps * dt,
                             {"kind": "rbc", "area_modulus": area_modulus},
                             ib={"scheme": scheme, "guard_interval": 10})


def stiff_run_is_stable(solver, scheme, dt, steps=2000, area_modulus="5e2 dyn/cm") -> bool:
    """A single seed RBC in shear (1100 1/s) at h = 1/7 um: stable if ``steps`` steps pass the
    blow-up guards and the cell's area changes by less than 10 %."""
    from .errors import SimulationError
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        sim = build(load_scene(_stiff_scene(solver, scheme, dt, steps, area_modulus)))
    a0 = sim.cells.diagnostics(sim.structures.X)["area"][0]
    try:
        with np.errstate(all="ignore"):
            sim.run(progress=False, output=False)
    except SimulationError:
        return False
    a1 = sim.cells.diagnostics(sim.structures.X)["area"][0]
    return bool(np.isfinite(a1) and abs(a1 / a0 - 1) < 0.1)


def run_stiff_membrane(solver: str = "lbm", schemes=("seed", "midpoint"), lo=1e-12, hi=2e-8,
                       iterations=10, steps=2000, **_ignored) -> dict:
    """Largest stable dt (bisection in log dt between lo and hi) for the seed's RBC (Table I,
    K = 5e2 dyn/cm) at h = 1/7 um, per scheme; compared with mu h / E, E = 2 (G + 2K)."""
    G, K = 6e-6, 0.5
    E = 2 * (G + 2 * K)
    scale = 1.2e-3 * SEED_H / E
    rows = []
    for scheme in schemes:
        a, b = lo, hi
        if stiff_run_is_stable(solver, scheme, b, steps):
            rows.append({"scheme": scheme, "dt_max_s": b, "bracket": [b, None],
                         "c": b / scale, "seed_dt_stable": True})
            continue
        for _ in range(iterations):
            mid = math.sqrt(a * b)
            if stiff_run_is_stable(solver, scheme, mid, steps):
                a = mid
            else:
                b = mid
        rows.append({"scheme": scheme, "dt_max_s": a, "bracket": [a, b], "c": a / scale,
                     "seed_dt_stable": False, "seed_dt_over_limit": 2e-8 / a})
    return {"case": "stiff-membrane", "solver": solver, "h_m": SEED_H, "seed_dt_s": 2e-8,
            "E_N_m": E, "mu_h_over_E_s": scale, "steps_per_trial": steps, "results": rows,
            "law": "dt_max = c mu h / E", "parameters": {"shear_rate_1_s": 1100.0}}


# ---------------------------------------------------------------------------------------------
# Membrane validations: an ellipse relaxing to a circle; a platelet in shear
# ---------------------------------------------------------------------------------------------

#: rest diameter of the relaxing membrane over the diameter of the ellipse's equal-area circle:
#: below 1 the membrane stays stretched (uniform tension S (1/0.81 - 1) = 0.23 S on the final
#: circle), so a perturbation of the circle feels a restoring force linear in its size. With the
#: equal-area circle as the rest shape the tension vanishes on the circle, the restoring force is
#: quadratic and the ellipse stalls (measured: axis ratio 1.021 after 40 ms).
RELAX_PRESTRETCH = 0.9


def _relax_scene(solver, scheme, h, dt, t_end, L=10e-6, axes=(2.6e-6, 1.4e-6), spacing=0.5):
    D = RELAX_PRESTRETCH * 2 * math.sqrt(axes[0] * axes[1])
    n = int(round(L / h))
    return {"name": "ellipse_relaxation", "solver": solver,
            "domain": {"length": f"{L!r} m", "width": f"{L!r} m", "h": f"{L / n!r} m",
                       "y_boundary": "periodic"},
            "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
            "time": {"dt": f"{dt!r} s", "duration": f"{t_end!r} s"},
            "lbm": {"collision": "trt"}, "ib": {"scheme": scheme},
            "output": {"profile_plot": False},
            "cells": [{"kind": "platelet", "diameter": f"{D!r} m", "center": [f"{L / 2!r} m", f"{L / 2!r} m"],
                       "initial_axes": [f"{axes[0]!r} m", f"{axes[1]!r} m"],
                       "stiffness": "1e-1 dyn/cm", "bending_modulus": "2e-11 dyn*cm",
                       "marker_spacing": spacing}]}


def run_ellipse_relaxation(solver: str = "lbm", schemes=("seed", "midpoint"),
                           resolutions=(20, 40, 80), t_end: float = 3e-3,
                           marker_spacing: float = 0.5, **_ignored) -> dict:
    """An elliptical membrane (semi-axes 2.6 x 1.4 um) whose rest shape is a circle 0.9 times the
    diameter of equal area (3.44 um, so the membrane stays stretched: ``RELAX_PRESTRETCH``; the
    seed's platelet moduli S = 1e-1 dyn/cm, EB = 2e-11 dyn cm) relaxes to a circle in fluid at
    rest on a 10 um periodic box. Reported per grid: the enclosed-area drift per unit
    time, the final radius against the circle of the initial area, the final axis ratio; the
    observed order of the radius error per scheme, and the axis ratio at ten times (t, ratio)
    per run. dt is refined with h (the explicit IB limit is proportional to h):
    dt = 4e-8 s x 20 / n. ``marker_spacing`` in units of h (the seed's 0.5 by default).

    With markers closer than h the membrane has modes the grid cannot see: an alternation of
    long and short edges (wavelength two markers) is filtered out by the delta kernel, so the
    fluid does not relax it and its tension noise holds a small residual deformation (measured
    at 40 rows and 3 ms: axis ratio 1.0066 at spacing h/2, 1.024 at h/4, 1.00002 at h).
    ``final_axis_ratio`` reports it."""
    out = {"case": "ellipse-relaxation", "solver": solver, "t_end_s": t_end, "schemes": {}}
    for scheme in schemes:
        hs, errs, drift, ratio, walls, history = [], [], [], [], [], []
        for n in resolutions:
            h = 10e-6 / n
            dt = 4e-8 * 20 / n
            sim = build(load_scene(_relax_scene(solver, scheme, h, dt, t_end,
                                                spacing=marker_spacing)))
            d0 = sim.cells.diagnostics(sim.structures.X)
            t0 = time.perf_counter()
            hist = [(0.0, float(d0["axis_ratio"][0]))]
            for _ in range(10):
                sim.run(duration=t_end / 10, progress=False, output=False)
                hist.append((sim.solver.t, float(sim.cells.diagnostics(sim.structures.X)
                                                 ["axis_ratio"][0])))
            walls.append(time.perf_counter() - t0)
            history.append(hist)
            d1 = sim.cells.diagnostics(sim.structures.X)
            A0, A1 = d0["area"][0], d1["area"][0]
            r_eq = math.sqrt(A0 / math.pi)
            r_fin = math.sqrt(A1 / math.pi)
            hs.append(h)
            errs.append(abs(r_fin / r_eq - 1))
            drift.append((A1 / A0 - 1) / sim.solver.t)
            ratio.append(float(d1["axis_ratio"][0]))
        pair, fit = observed_orders(hs, errs) if len(hs) > 1 else ([float("nan")], float("nan"))
        out["schemes"][scheme] = {"h": hs, "errors": errs, "radius_error": errs,
                                  "area_drift_per_s": drift, "final_axis_ratio": ratio,
                                  "axis_ratio_history": history,
                                  "observed_order": pair[-1], "pairwise_orders": pair,
                                  "wall_seconds": walls}
    first = out["schemes"][schemes[0]]
    out.update({"h": first["h"], "errors": first["errors"],
                "observed_order": first["observed_order"],
                "pairwise_orders": first["pairwise_orders"],
                "parameters": {"initial_axes_m": [2.6e-6, 1.4e-6],
                               "rest_diameter_m": RELAX_PRESTRETCH * 2 * math.sqrt(2.6e-6 * 1.4e-6),
                               "box_m": 10e-6,
                               "S_N_m": 1e-4, "EB_N_m": 2e-18,
                               "marker_spacing_h": marker_spacing}})
    return out


def run_platelet_shear(solver: str = "lbm", shear_rates=(100.0, 600.0, 1200.0),
                       t_end: float = 2e-4, dt: float = 2e-8, **_ignored) -> dict:
    """A platelet (2 um circle, the seed's Table II: S = 1e-1 dyn/cm, EB = 2e-11 dyn cm) at the
    centre of a 10 um Couette channel at the seed's h = 1/7 um and dt = 2e-8 s, for each shear
    rate: the largest deviation from a circle over the run (max |r_k - r_mean| / r_mean over
    the markers, and axis ratio - 1), against the seed's < 1 % (section 3.2). t_end = 2e-4 s is
    about 17 membrane relaxation times mu R / S."""
    rows = []
    for g in shear_rates:
        raw = _shear_cell_scene("platelet_shear", solver, g, dt, t_end, {"kind": "platelet"})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            sim = build(load_scene(raw))
        dev, ar = 0.0, 0.0
        t0 = time.perf_counter()
        for _ in range(20):
            sim.run(duration=t_end / 20, progress=False, output=False)
            X = sim.cells.unwrapped(sim.structures.X, 0)
            d = sim.cells.diagnostics(sim.structures.X)
            r = np.hypot(X[:, 0] - X[:, 0].mean(), X[:, 1] - X[:, 1].mean())
            dev = max(dev, float(np.max(np.abs(r / r.mean() - 1))))
            ar = max(ar, float(d["axis_ratio"][0] - 1))
        rows.append({"shear_rate_1_s": g, "max_radial_deviation": dev,
                     "max_axis_ratio_minus_1": ar,
                     "final_radial_deviation": float(np.max(np.abs(r / r.mean() - 1))),
                     "final_axis_ratio_minus_1": float(d["axis_ratio"][0] - 1),
                     "capillary_number": 1.2e-3 * g * 1e-6 / 1e-4, "below_1_percent": bool(dev < 0.01),
                     "wall_seconds": time.perf_counter() - t0, "steps": sim.solver.step_count})
    return {"case": "platelet-shear", "solver": solver, "h_m": SEED_H, "dt_s": dt,
            "t_end_s": t_end, "results": rows,
            "criterion": "deviation from a circle < 1 % (Crowl & Fogelson 2010, section 3.2)"}
