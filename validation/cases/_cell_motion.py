"""One cell in simple shear: its scene, its time series, and what they say (regime, inclination,
axis ratio, tank-treading and tumbling periods). Shared by the cases ``rbc-shear``,
``rbc-regimes`` and ``rbc-stiffness``.

Conventions. The walls at y = 0 and y = W move at -U and +U, so the flow is u = gamma (y - W/2):
its vorticity is clockwise, and so are a tumbling cell's rotation and a tank-treading membrane's
motion. Angles are in radians inside, degrees in the results; the inclination is the major axis'
angle against +x (the flow direction), in (-90, 90] degrees.

How a run is read (:func:`analyse`):

* the inclination theta(t) of the equivalent ellipse's major axis (second area moments of the
  outline, ``MembraneSet.diagnostics``), unwrapped with period pi (an axis, not a vector);
* the phase psi(t) of one tracked marker (marker 0) about the centroid, measured from the major
  axis and unwrapped: the membrane's own rotation around the cell;
* **tumbling** when the major axis has turned clockwise by more than 90 degrees after the
  start-up transient (the run's first quarter; a cell that flips once while the shear starts
  and then tank-treads is not tumbling; a tank-treading cell, swinging or not, stays inside the
  shear's extensional quadrant);
  **tank-treading** when, without that, the tracked marker has gone once round the cell
  (psi has fallen by 2 pi); otherwise the run is too short to say (**undetermined**);
* the tank-treading period is the time psi takes to fall by 2 pi, averaged over the whole
  revolutions that follow the start-up transient (the run's first quarter, :data:`TRANSIENT`;
  when no whole revolution fits after it, the first one from the start); the tumbling period
  is the time the axis takes to turn through 180 degrees (the cell looks the same again),
  averaged likewise over whole half-turns;
* the inclination and the axis ratios are time averages over those same whole periods (the
  biconcave rest shape makes the inclination swing within a period, so a window that is not a
  whole number of periods would bias them).
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from ibframe.errors import IbframeWarning

from ._common import NU, couette_box_scene

#: the red cell's diameter [m] (Crowl & Fogelson 2010, section 3.1: 8 um)
RBC_DIAMETER = 8e-6
#: the tracked marker's phase and the inclination are sampled this many times per unit strain
SAMPLES_PER_STRAIN = 20
#: Crowl & Fogelson 2010's LBM relaxation time (BGK, h = 1/7 um, dt = 2e-8 s, nu = 1.2e-6
#: m^2/s: tau = 1/2 + 3 nu dt / h^2 = 4.03); the cases' dt never takes the LBM above it
SEED_TAU = 0.5 + 3 * NU * 2e-8 / (1e-6 / 7) ** 2
#: the first quarter of a run is its start-up transient (the flow spins up in W^2 / (pi^2 nu),
#: about 0.13 ms in the 40 um channel, but the shape takes about 10 ms at 1200 1/s, measured):
#: the averages are over the whole periods after it
TRANSIENT = 0.25
#: fraction of the estimated explicit-IB limit c sqrt(rho h^3 / E) the cases' automatic dt takes
DT_SAFETY = 0.7
#: the FFT solver's automatic dt keeps the walls' Courant number U dt / h at most this
FFT_MAX_COURANT = 0.1


def shear_scene(name: str, solver: str, shear_rate: float, points: int, confinement: float,
                t_end: float, dt: float, cell: dict, delta: "str | None" = None,
                threads: int = 0, length_ratio: "float | None" = None) -> dict:
    """Scene dict: one cell (``cell``: the [[cells]] table without its centre) at the centre of a
    Couette channel of width W = ``confinement`` x 8 um (the red cell's diameter) and periodic
    length ``length_ratio`` x 8 um (default: W), grid spacing h = 8 um / ``points`` (``points``:
    lattice points along the undeformed major axis), walls at -+ shear_rate W / 2
    (:func:`validation.cases._common.couette_box_scene`; the FFT solver's walls get its default
    fluid layer of W / 2 beyond each)."""
    h = RBC_DIAMETER / points
    W = confinement * RBC_DIAMETER
    L = (length_ratio or confinement) * RBC_DIAMETER
    n_x = max(4, round(L / h))
    L = n_x * h
    n_y = max(4, round(W / h))
    W = n_y * h
    U = shear_rate * W / 2
    raw = couette_box_scene(name, solver, L, W, h, -U, U, dt, t_end,
                            [{"center": [f"{L / 2!r} m", f"{W / 2!r} m"], **cell}], threads)
    if delta is not None:
        raw["ib"] = {"delta": delta}
    return raw


def capped_dt(raw: dict, solver: str, h: float, safety: float = None,
              wall_speed: "float | None" = None) -> tuple[float, str]:
    """(dt [s], what set it) for the scene ``raw`` (any dt in it): ``safety`` (default
    :data:`DT_SAFETY`) of the explicit-IB limit c sqrt(rho h^3 / E) the built scene estimates
    (``Model.membrane_dt_limit``, with the kernel's factor), capped by the dt at which the LBM
    has the seed's relaxation time (:data:`SEED_TAU`: dt <= (tau - 1/2) h^2 / (3 nu)), or, on the
    FFT solver with ``wall_speed`` [m/s] given, by the walls' Courant number
    (:data:`FFT_MAX_COURANT`)."""
    from ibframe.scene import load_scene
    from ibframe.simulation import build

    safety = DT_SAFETY if safety is None else safety
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        lim = build(load_scene(raw)).membrane_dt_limit()
    choices = []
    if lim is not None:
        choices.append((safety * lim[0],
                        f"{safety:g} x the explicit-IB limit c sqrt(rho h^3 / E)"))
    if solver != "lbm" and wall_speed is not None:
        choices.append((FFT_MAX_COURANT * h / wall_speed,
                        f"wall Courant number {FFT_MAX_COURANT:g}"))
    else:
        choices.append(((SEED_TAU - 0.5) * h * h / (3 * NU),
                        f"the LBM at the seed's tau = {SEED_TAU:.3g}"))
    return min(choices)


def auto_dt(solver: str, shear_rate: float, points: int, confinement: float, cell: dict,
            delta: "str | None" = None) -> tuple[float, str]:
    """(dt [s], what set it) of the single-cell shear scene: :func:`capped_dt`, the FFT solver's
    cap set by the walls' speed."""
    h = RBC_DIAMETER / points
    raw = shear_scene("probe", solver, shear_rate, points, confinement, 1e-3, 1e-9, cell, delta)
    return capped_dt(raw, solver, h, wall_speed=shear_rate * confinement * RBC_DIAMETER / 2)


class Recorder:
    """A callback that samples the cell (index 0) of a simulation: time [s], inclination [rad],
    axis ratio from the second moments, axis ratio from the extents (length along the major axis
    over breadth across it), tracked marker's angle about the centroid [rad], area [m^2],
    perimeter [m], centroid (2,) [m], tracked marker's offset from the centroid (2,) [m]."""

    KEYS = ("t", "inclination", "axis_ratio_moments", "axis_ratio", "marker_angle", "area",
            "perimeter", "cx", "cy", "mx", "my")

    def __init__(self):
        self.data = {k: [] for k in self.KEYS}

    def __call__(self, sim) -> None:
        X = sim.structures.X
        d = sim.cells.diagnostics(X)
        Y = sim.cells.unwrapped(X, 0)
        c = np.array([d["centroid"][0][0], d["centroid"][0][1]])
        # the unwrapped outline may sit one period away from the wrapped centroid
        c_un = np.array([np.mean(Y[:, 0]), np.mean(Y[:, 1])])
        shift = sim.cells.Lx * np.round((c_un[0] - c[0]) / sim.cells.Lx)
        R = Y - np.array([c[0] + shift, c[1]])
        th = float(d["inclination"][0])
        ax = np.array([math.cos(th), math.sin(th)])
        nr = np.array([-ax[1], ax[0]])
        along, across = R @ ax, R @ nr
        v = self.data
        v["t"].append(float(sim.solver.t))
        v["inclination"].append(th)
        v["axis_ratio_moments"].append(float(d["axis_ratio"][0]))
        v["axis_ratio"].append(float((along.max() - along.min())
                                     / max(across.max() - across.min(), 1e-300)))
        v["marker_angle"].append(float(math.atan2(R[0, 1], R[0, 0])))
        v["area"].append(float(d["area"][0]))
        v["perimeter"].append(float(d["perimeter"][0]))
        v["cx"].append(float(c[0]))
        v["cy"].append(float(c[1]))
        v["mx"].append(float(R[0, 0]))
        v["my"].append(float(R[0, 1]))

    def arrays(self) -> dict:
        return {k: np.asarray(v, dtype=float) for k, v in self.data.items()}


def _crossings(t: np.ndarray, s: np.ndarray, step: float) -> list[float]:
    """Times at which the falling series s (s[0] at t[0]) first reaches s[0] - k step,
    k = 1, 2, ... (linear interpolation between samples)."""
    out = []
    k = 1
    for i in range(1, len(s)):
        while s[i] <= s[0] - k * step:
            target = s[0] - k * step
            a, b = s[i - 1], s[i]
            f = 0.0 if a == b else (a - target) / (a - b)
            out.append(float(t[i - 1] + f * (t[i] - t[i - 1])))
            k += 1
    return out


def _window_mean(t, y, t0, t1) -> float:
    """Time average of y over [t0, t1] (trapezoid rule on the samples inside, ends
    interpolated)."""
    m = (t > t0) & (t < t1)
    tt = np.concatenate([[t0], t[m], [t1]])
    yy = np.concatenate([[np.interp(t0, t, y)], y[m], [np.interp(t1, t, y)]])
    return float(np.trapezoid(yy, tt) / (t1 - t0))


def _axis_deg(angle: float) -> float:
    """An axis angle [rad] (unwrapped: any multiple of pi) in degrees in (-90, 90]."""
    d = math.degrees(angle) % 180.0
    return d - 180.0 if d > 90.0 else d


def analyse(series: dict) -> dict:
    """What the time series (``Recorder.arrays()``) of one run say (module docstring): regime,
    inclination_deg (null unless tank-treading), swing_deg (its range over the averaged
    periods), axis_ratio (extents) and axis_ratio_moments, tank_treading_period_s,
    tumbling_period_s, periods_averaged, the averaging window [s], area_drift and
    perimeter_drift (largest |A/A0 - 1| and |P/P0 - 1| over the run), turned_deg (the axis's
    clockwise turn over the whole run; the regime counts only the turn after the transient:
    more than 90 deg is tumbling), per_period (each averaged period's own length [s], axis ratio and
    inclination [deg], in time order: their scatter is the noise of a one-period mean)."""
    t = series["t"]
    theta = np.unwrap(2 * series["inclination"]) / 2
    psi = np.unwrap(series["marker_angle"]) - theta
    turned = float(theta[0] - theta.min())
    A, P = series["area"], series["perimeter"]
    out = {"area_drift": float(np.max(np.abs(A / A[0] - 1))),
           "perimeter_drift": float(np.max(np.abs(P / P[0] - 1))),
           "turned_deg": math.degrees(turned), "tank_treading_period_s": None,
           "tumbling_period_s": None, "inclination_deg": None, "swing_deg": None,
           "periods_averaged": 0, "window_s": None, "per_period": None,
           "axis_ratio": float(series["axis_ratio"][-1]),
           "axis_ratio_moments": float(series["axis_ratio_moments"][-1]),
           "final_inclination_deg": math.degrees(float(series["inclination"][-1]))}
    # the regime is read after the start-up transient (TRANSIENT of the run): a cell that
    # flips once while the shear starts (seen at 26 points, K = 20) and then tank-treads is not
    # tumbling; a run too short to have samples after it is read whole
    i0 = int(np.searchsorted(t, TRANSIENT * t[-1]))
    if i0 >= len(t) - 1:
        i0 = 0
    tumbling = float(theta[i0] - theta[i0:].min()) > math.pi / 2
    series_, step = (theta, math.pi) if tumbling else (psi, 2 * math.pi)
    marks = _crossings(t, series_, step)
    out["regime"] = "tumbling" if tumbling else ("tank-treading" if marks else "undetermined")
    if not marks:
        return out
    # whole periods counted from the end of the start-up transient; when none fits after it,
    # the first period from the start
    after = _crossings(t[i0:], series_[i0:], step)
    if after:
        first, last, n = float(t[i0]), after[-1], len(after)
    else:
        first, last, n = float(t[0]), marks[0], 1
    period = (last - first) / n
    out["periods_averaged"] = n
    out["window_s"] = [first, last]
    m = (t >= first) & (t <= last)
    out["axis_ratio"] = _window_mean(t, series["axis_ratio"], first, last)
    out["axis_ratio_moments"] = _window_mean(t, series["axis_ratio_moments"], first, last)
    # each whole period's own means: their scatter says how far one period's average can be
    # trusted (the 2 % comparisons of rbc-stiffness need it below 2 %)
    bounds = [first] + (after if after else [last])
    out["per_period"] = {
        "period_s": [b - a for a, b in zip(bounds[:-1], bounds[1:])],
        "axis_ratio": [_window_mean(t, series["axis_ratio"], a, b)
                       for a, b in zip(bounds[:-1], bounds[1:])],
        "inclination_deg": ([_axis_deg(_window_mean(t, theta, a, b))
                             for a, b in zip(bounds[:-1], bounds[1:])]
                            if out["regime"] == "tank-treading" else None)}
    if out["regime"] == "tank-treading":
        out["tank_treading_period_s"] = period
        out["inclination_deg"] = _axis_deg(_window_mean(t, theta, first, last))
        out["swing_deg"] = math.degrees(float(theta[m].max() - theta[m].min())) if m.any() \
            else 0.0
    else:
        out["tumbling_period_s"] = period
    return out


def run_cell(raw: dict, label: str, sample_every: float):
    """Build the scene dict ``raw``, run it to its duration sampling the cell every
    ``sample_every`` seconds (:class:`Recorder`), and return (simulation, series arrays, wall
    seconds of the run, the scene's warnings). A blow-up (SimulationError) propagates."""
    import time

    from ibframe.scene import load_scene
    from ibframe.simulation import TimeInterval, build

    from ..base import run_sim

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", IbframeWarning)
        sim = build(load_scene(raw))
    rec = Recorder()
    rec(sim)
    sim.add_callback(rec, TimeInterval(sample_every), "cell_motion")
    t0 = time.perf_counter()
    run_sim(sim, label)
    wall = time.perf_counter() - t0
    if rec.data["t"][-1] < sim.solver.t:
        rec(sim)
    return sim, rec.arrays(), wall, [str(w.message) for w in caught]


def measured_shear_rate(sim) -> float:
    """The fluid's mean shear rate [1/s] between y = W/4 and 3W/4 at the end of a run: the slope
    of the x-averaged velocity u_x(y) fitted there (on the FFT solver the tethered walls slip, so
    this is what the cell feels, not the walls' nominal rate)."""
    u = sim.solver.fields()["velocity"][0]
    g = sim.solver.ib_grid
    y = g.y[g.interior]
    W = sim.scene.domain.width
    m = (y > W / 4) & (y < 3 * W / 4)
    return float(np.polyfit(y[m], u.mean(axis=1)[m], 1)[0])


def field_sample(sim, shear_rate: float, n: int = 24) -> dict:
    """The velocity field at the end of a run on about n x n nodes (every k-th), with the
    imposed shear gamma (y - W/2) subtracted (the disturbance the cell makes): x, y [m] (1D),
    du, dv [m/s] (2D, rows y)."""
    u = sim.solver.fields()["velocity"]
    g = sim.solver.ib_grid
    y = g.y[g.interior]
    x = g.x
    k = max(1, min(len(x), len(y)) // n)
    W = sim.scene.domain.width
    ys, xs = y[::k], x[::k]
    du = u[0][::k, ::k] - shear_rate * (ys[:, None] - W / 2)
    dv = u[1][::k, ::k]
    return {"x": xs.tolist(), "y": ys.tolist(), "du": du.tolist(), "dv": dv.tolist()}
