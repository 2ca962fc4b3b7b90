"""The scene's flow drive in physical terms, and the analytic channel solutions it implies.

Plane Poiseuille flow between walls at y = 0 and y = W under a uniform body force G = -dp/dx
[N/m^3] in a fluid of viscosity mu:  u(y) = G y (W - y) / (2 mu), wall shear rate G W / (2 mu),
centre-line velocity G W^2 / (8 mu). Couette flow: u(y) = U_b + (U_t - U_b) y / W.
Started from rest, the transient of both is a sine series decaying as exp(-n^2 pi^2 nu t / W^2)
(separation of variables for u_t = nu u_yy + G/rho with u = wall velocity at the walls).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .fluid import WallSpec


@dataclasses.dataclass(frozen=True)
class Drive:
    """The uniform driving force and the walls, in SI units.

    body_force : (fx, fy) [N/m^3] uniform force density added everywhere.
    walls : the wall specification handed to the solver.
    u_max : an estimate of the largest fluid speed the drive produces [m/s] (steady state), used
        for the Mach-number check before a run.
    """

    body_force: tuple[float, float]
    walls: WallSpec
    u_max: float


def drive_of(scene) -> Drive:
    """Translate ``scene.flow`` into a :class:`Drive`."""
    flow, dom, mu = scene.flow, scene.domain, scene.fluid.viscosity
    periodic = dom.y_boundary == "periodic"
    W = dom.width
    fx = fy = 0.0
    ub = ut = 0.0
    if flow.drive == "pressure":
        fx = flow.pressure_drop
    elif flow.drive == "wall_shear_rate":
        fx = 2.0 * mu * flow.wall_shear_rate / W  # gamma_w = G W / (2 mu)
    elif flow.drive == "couette":
        ub = flow.bottom_wall_velocity or 0.0
        ut = flow.top_wall_velocity or 0.0
    elif flow.drive == "body_force":
        fx, fy = flow.body_force
    walls = WallSpec(periodic_y=periodic, bottom_velocity=(ub, 0.0), top_velocity=(ut, 0.0))
    if periodic:
        # no steady state: a uniform force accelerates the whole box; bound by the run's end
        rho = scene.fluid.density
        u_max = np.hypot(fx, fy) * scene.time.duration / rho
    else:
        u_max = abs(fx) * W * W / (8.0 * mu) + max(abs(ub), abs(ut))
    return Drive(body_force=(float(fx), float(fy)), walls=walls, u_max=float(u_max))


def channel_profile(y, t, W, mu, rho, G=0.0, u_bottom=0.0, u_top=0.0, nterms=400):
    """x-velocity u(y, t) [m/s] of channel flow started from rest at t = 0.

    Parameters
    ----------
    y : array of positions [m], 0 <= y <= W.
    t : time since the start [s]; ``np.inf`` gives the steady profile.
    W : channel width [m]. mu : viscosity [Pa s]. rho : density [kg/m^3].
    G : uniform body force density in x (= -dp/dx) [N/m^3].
    u_bottom, u_top : wall velocities [m/s] (switched on at t = 0).
    nterms : sine modes kept in the transient.
    """
    y = np.asarray(y, dtype=float)
    steady = G * y * (W - y) / (2.0 * mu) + u_bottom + (u_top - u_bottom) * y / W
    if np.isinf(t):
        return steady
    nu = mu / rho
    n = np.arange(1, nterms + 1)[:, None]
    # sine coefficients of the steady profile: it is what the transient must cancel at t = 0
    b_pois = np.where(n % 2 == 1, 4.0 * G * W * W / (mu * (n * np.pi) ** 3), 0.0)
    b_wall = (u_bottom * 2.0 * (1 - (-1.0) ** n) / (n * np.pi)
              + (u_top - u_bottom) * 2.0 * (-1.0) ** (n + 1) / (n * np.pi))
    decay = np.exp(-(n * np.pi / W) ** 2 * nu * t)
    return steady - np.sum((b_pois + b_wall) * decay * np.sin(n * np.pi * y[None, :] / W), axis=0)


def analytic_ux(scene, y, t):
    """Analytic x-velocity profile for the scene at time t from rest, or None if unknown.

    Known: walled channels driven by pressure, wall shear rate or moving walls, or left alone.
    """
    if scene.domain.y_boundary != "walls" or scene.flow.drive == "body_force":
        return None
    d = drive_of(scene)
    if scene.flow.initial == "developed":
        t = np.inf                       # started from the steady profile: it stays
    return channel_profile(y, t, scene.domain.width, scene.fluid.viscosity, scene.fluid.density,
                           G=d.body_force[0], u_bottom=d.walls.bottom_velocity[0],
                           u_top=d.walls.top_velocity[0])
