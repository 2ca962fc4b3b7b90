"""D2Q9 lattice Boltzmann fluid solver with Guo forcing and halfway bounce-back walls.

Crowl & Fogelson 2010, eq. 1-6 (D2Q9, BGK) and eq. 11 (Guo et al. 2002 forcing; the physical
velocity is v = u + F dt / (2 rho)); section 2.4 (halfway bounce-back walls, two ghost rows beyond
each wall for IB spreading and interpolation, filled by odd reflection). TRT collision
(Ginzburg) is available; its magic parameter 3/16 makes bounce-back exact for Poiseuille flow.

Lattice units stay inside this module: the only place physical values are converted is
:class:`LatticeUnits`.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ibframe.delta import get_delta
from ibframe.errors import SceneError
from ibframe.fluid import FluidSolver, WallSpec
from ibframe.flow import drive_of
from ibframe.grid import IBGrid
from ibframe.scene import grid_shape

from . import _kernels
from .options import LBMOptions

#: largest stable dt of explicit IB with membranes = c sqrt(rho h^3 / E) (the inertial limit:
#: the fluid mass rho h^2 of a grid cell against the membrane's stiffness E), c per IB scheme.
#: Explicit: the smallest c measured (2000-step bisection trials, 2026-12-18) over the seed's
#: red cell with K = 4, 20, 500 dyn/cm at h = 0.2 and 0.4 um (c = 1.85-2.66) and stiff platelets
#: (S and EB x1..x1000, h = 0.25 um: 1.86-2.71); the h = 1/7 um figure of ``ibframe validate
#: stiff-membrane`` is 2.6. Midpoint: the explicit value times the ratio the two schemes showed
#: in stiff-membrane (44.2 / 37.5), not measured over the sweep.
MEMBRANE_DT_COEFFICIENT = {"explicit": 1.85, "midpoint": 2.18}

#: the largest dt [s] at which the implicit IB step (float64) was measured stable: ``ibframe
#: validate stiff-membrane --solver lbm --schemes implicit`` (the seed's red cell, h = 1/7 um,
#: 2000 steps, 2026-12-20): 2.52e-7 s, where the next trial (2.58e-7 s, tau 45) stopped on
#: GMRES's residual floor at the default tolerance, not on a blow-up; a lower bound
IMPLICIT_DT_MEASURED = 2.52e-7


@dataclasses.dataclass(frozen=True)
class LatticeUnits:
    """Physical <-> lattice conversion (the one place it happens).

    h [m], dt [s], rho0 [kg/m^3], nu [m^2/s]. Lattice spacing, step and reference density are 1.
    tau = 1/2 + 3 nu dt / h^2 (Crowl & Fogelson 2010, after eq. 6: mu = rho dt c_s^2 (tau - 1/2)).
    """

    h: float
    dt: float
    rho0: float
    nu: float

    @property
    def tau(self) -> float:
        return 0.5 + 3.0 * self.nu * self.dt / self.h ** 2

    @property
    def velocity(self) -> float:
        """m/s per lattice velocity unit (h / dt)."""
        return self.h / self.dt

    @property
    def force_density(self) -> float:
        """N/m^3 per lattice force-density unit (rho0 h / dt^2)."""
        return self.rho0 * self.h / self.dt ** 2

    def mach(self, u: float) -> float:
        """Lattice Mach number of a physical speed u [m/s]: u_lat / c_s, c_s = 1/sqrt(3)."""
        return abs(u) / self.velocity * math.sqrt(3.0)


@dataclasses.dataclass(frozen=True)
class LBMConfig:
    """Everything the LBM needs, physical (frozen; the state lives in the solver).

    nx, ny : lattice nodes along x and y (physical rows). units : LatticeUnits.
    walls : WallSpec. body_force : uniform (fx, fy) [N/m^3]. collision : 'bgk' | 'trt'.
    trt_magic : Lambda. dtype : population storage dtype. u_max : expected largest speed [m/s].
    max_mach : refuse a run whose expected Mach number exceeds this. ghost : rows beyond each
    wall on which the IB spreads and interpolates (the delta kernel's ``wall_rows``; Crowl &
    Fogelson 2010, section 2.4, use two for the 4-point cosine kernel).
    """

    nx: int
    ny: int
    units: LatticeUnits
    walls: WallSpec
    body_force: tuple[float, float] = (0.0, 0.0)
    collision: str = "bgk"
    trt_magic: float = 3.0 / 16.0
    dtype: str = "float64"
    u_max: float = 0.0
    max_mach: float = 0.1
    max_density_deviation: float = 0.05
    ghost: int = 2

    def check(self) -> None:
        """Raise SceneError for parameters the LBM cannot run (before any allocation)."""
        u = self.units
        tau = u.tau
        if not tau > 0.5:
            raise SceneError(
                f"time.dt = {u.dt:.6g} s gives the lattice relaxation time tau = {tau!r} "
                f"(tau = 1/2 + 3 nu dt / h^2 with nu = {u.nu:.6g} m^2/s, h = {u.h:.6g} m): "
                "must be > 1/2; increase time.dt or fluid.viscosity, or decrease domain.h")
        ma = u.mach(self.u_max)
        if ma > self.max_mach:
            raise SceneError(
                f"time.dt = {u.dt:.6g} s gives a lattice Mach number {ma:.3g} for the expected "
                f"speed {self.u_max:.6g} m/s: must be <= lbm.max_mach = {self.max_mach:g} "
                f"(Ma = u dt sqrt(3) / h); reduce time.dt below "
                f"{u.dt * self.max_mach / ma:.3g} s")

    @property
    def omega_plus(self) -> float:
        return 1.0 / self.units.tau

    @property
    def omega_minus(self) -> float:
        if self.collision == "bgk":
            return self.omega_plus
        tau_m = 0.5 + self.trt_magic / (self.units.tau - 0.5)
        return 1.0 / tau_m


class LBMSolver(FluidSolver):
    """D2Q9 LBM (see module docstring) implementing the FluidSolver contract.

    IB grid: the lattice (nodes at x = (i + 1/2) h, y = (j + 1/2) h) plus ``config.ghost`` rows
    beyond each wall (as many as the delta kernel's stencil needs there); fully periodic boxes
    have no ghost rows.

    Velocity reported by :meth:`velocity` after a step from t^n to t^{n+1}: the Guo velocity
    v^n = (sum_i e_i f_i + F^n dt / 2) / rho computed from the populations at t^n and the force of
    that step -- the velocity that enters the equilibrium (Crowl & Fogelson 2010, eq. 11) and that the fused kernel
    computes for free. Its time is t^n (:attr:`velocity_time`). :meth:`fields` instead gives
    density and velocity at the current time t^{n+1} (Guo-corrected with the last force).

    Populations use the in-place AA storage pattern (two alternating kernels, one array), see
    :mod:`solvers.lbm._kernels`.
    """

    name = "lbm"
    description = ("lattice Boltzmann, D2Q9 BGK/TRT with Guo forcing and halfway bounce-back "
                   "walls with ghost rows (Crowl & Fogelson 2010, section 2.1)")
    options = LBMOptions
    option_noun = "an LBM option"
    guard_keys = ("max_density_deviation", "max_mach")

    def __init__(self, config: LBMConfig):
        config.check()
        self.config = config
        self.dtype = np.dtype(config.dtype)
        u = config.units
        self.dt = u.dt
        self.t = 0.0
        self.step_count = 0
        nx, ny = config.nx, config.ny
        periodic = config.walls.periodic_y
        self.goff = 0 if periodic else config.ghost
        self.ib_grid = IBGrid(nx=nx, ny=ny + 2 * self.goff, h=u.h, x0=0.5 * u.h,
                              y0=(0.5 - self.goff) * u.h, periodic_y=periodic,
                              outside_rows=self.goff)
        self._f = np.zeros((9, ny, _kernels.padded_nx(nx)), dtype=self.dtype)
        self._parity = 0
        # the IB force density [N/m^3] of the last step: the caller's array (the coupling's
        # buffer, left untouched until the next step) or, after initialize / load_state, a copy
        self._force_own = np.zeros((2, ny + 2 * self.goff, nx), dtype=self.dtype)
        self._force = self._force_own
        self._fs = 1.0 / u.force_density     # N/m^3 -> lattice units, applied in the kernels
        self._vs = u.velocity                 # lattice -> m/s, applied in the kernels
        self._rho_lat = np.ones((ny, nx), dtype=self.dtype)
        self._vel_phys = np.zeros((2, ny + 2 * self.goff, nx), dtype=self.dtype)
        self._dummy2 = np.zeros((2, 1, 1), dtype=self.dtype)
        self._dummy1 = np.zeros((1, 1), dtype=self.dtype)
        self._has_force = 0
        self._vel_valid = False
        self._version = 0      # bumped by every change of state (the current_velocity cache)
        self._cv = None
        self._vel_time = 0.0
        self._g_lat = tuple(c / u.force_density for c in config.body_force)
        self._ub = config.walls.bottom_velocity[0] / u.velocity
        self._ut = config.walls.top_velocity[0] / u.velocity
        if abs(config.walls.bottom_velocity[1]) > 0 or abs(config.walls.top_velocity[1]) > 0:
            raise SceneError("flow: walls can only move tangentially (along x)")
        self.initialize()

    @classmethod
    def from_scene(cls, scene) -> "LBMSolver":
        nx, ny = grid_shape(scene.domain)
        h = scene.domain.width / ny
        d = drive_of(scene)
        units = LatticeUnits(h=h, dt=scene.time.dt, rho0=scene.fluid.density,
                             nu=scene.fluid.viscosity / scene.fluid.density)
        from ibframe.resources import check_memory
        o = scene.solver_options
        ghost = get_delta(scene.ib.delta).wall_rows
        item = 4 if o.precision == "float32" else 8
        nodes = (ny + 2 * ghost) * _kernels.padded_nx(nx)
        # populations (9), the solver's force copy, velocity (2 + 2) and density (1), the
        # coupling's force buffer (2), all in the solver's precision: 16 items; the estimate
        # also adds 32 B per node (an upper bound, as quoted in the bad-scene catalogue)
        check_memory(nodes * (14 * item + 32), f"a {nx} x {ny} lattice")
        cfg = LBMConfig(nx=nx, ny=ny, units=units, walls=d.walls, body_force=d.body_force,
                        collision=o.collision, trt_magic=o.trt_magic, dtype=o.precision,
                        u_max=d.u_max, max_mach=o.max_mach,
                        max_density_deviation=o.max_density_deviation, ghost=ghost)
        return cls(cfg)

    # -- state -----------------------------------------------------------------------------
    def _load_force(self, force, copy: bool = False) -> int:
        """Point the kernels at ``force`` (2, ny + 2 goff, nx) [N/m^3] (no copy unless asked or
        the dtype differs: it is scaled to lattice units inside the kernels)."""
        if force is None:
            return 0
        if force.shape != self._force_own.shape:
            raise ValueError(f"force must have shape {self._force_own.shape} (the IB grid), "
                             f"got {force.shape}")
        if copy or force.dtype != self.dtype or not force.flags.c_contiguous:
            self._force_own[...] = force
            force = self._force_own
        self._force = force
        return 1

    def initialize(self, velocity=None, force=None) -> None:
        """Equilibrium populations at rest density with Guo velocity ``velocity`` at t = 0.

        The stored first moment is rho (v - F dt / (2 rho)) so that the Guo velocity at t = 0,
        with the force acting then (body force + ``force``), is exactly ``velocity``.
        """
        cfg = self.config
        ny, nx = cfg.ny, cfg.nx
        g = self.goff
        self._has_force = self._load_force(force, copy=True)
        F = np.zeros((2, ny, nx))
        F[0] += self._g_lat[0]
        F[1] += self._g_lat[1]
        if self._has_force:
            F += self._force[:, g:g + ny, :] * self._fs
        u = np.zeros((2, ny, nx))
        if velocity is not None:
            u[...] = np.asarray(velocity) / cfg.units.velocity
        u -= 0.5 * F
        self._f[:, :, :nx] = equilibrium(np.ones((ny, nx)), u).astype(self.dtype)
        self._parity = 0
        self.t = 0.0
        self.step_count = 0
        self._vel_valid = False
        self._version += 1

    def step(self, force=None, want_velocity: bool = True) -> None:
        """One LBM step (fused stream-collide; AA pattern even/odd by step parity)."""
        has = self._load_force(force)
        self._has_force = has
        fl = self._force if has else self._dummy2
        wm = 1 if want_velocity else 0
        rho = self._rho_lat if wm else self._dummy1
        vel = self._vel_phys if wm else self._dummy2
        kern = _kernels.aa_even if self._parity == 0 else _kernels.aa_odd
        walls = 0 if self.config.walls.periodic_y else 1
        kern(self._f, fl, has, self._g_lat[0], self._g_lat[1], self.config.omega_plus,
             self.config.omega_minus, walls, self._ub, self._ut, rho, vel, wm, self.config.nx,
             self.goff, self._fs, self._vs)
        self._parity ^= 1
        self._vel_time = self.t
        self.step_count += 1
        self.t = self.step_count * self.dt
        self._vel_valid = bool(wm)
        self._version += 1
        if wm:
            w = self.config.walls
            fill_ghosts_odd(self._vel_phys, self.goff, w.bottom_velocity, w.top_velocity)

    # -- the one-step force response (the implicit IB scheme) ------------------------------
    #: the central-difference perturbation of :meth:`force_response`: the largest lattice force
    #: density it adds (lattice units; the step's velocity is affine in the force up to the
    #: equilibrium's u^2 terms, so the difference is exact to O(RESPONSE_STEP^2) and its
    #: round-off, float64, about 1e-16 / RESPONSE_STEP relative)
    RESPONSE_STEP = 1e-6

    @classmethod
    def linear_in_force(cls, options) -> bool:
        """In float64 (``lbm.precision``), one step's velocity is, to the u^2 terms of the
        equilibrium (Crowl & Fogelson 2010, eq. 3), an affine function of the Guo force (eq. 5):
        :meth:`force_response` gives its linearisation by central differences, which the
        implicit IB scheme uses. In float32 the difference would be round-off: refused."""
        return options.precision == "float64"

    def _preview_step(self, force) -> np.ndarray:
        """The velocity (2, ny + 2 goff, nx) [m/s], ghost rows filled, of one step from the
        current populations under ``force`` [N/m^3] (a full array), taken on a copy: the state
        is left as it is. A buffer, valid until the next call."""
        if not hasattr(self, "_pf"):
            self._pf = np.empty_like(self._f)
            self._prho = np.empty_like(self._rho_lat)
            self._pvel = np.empty_like(self._vel_phys)
            self._pforce = np.zeros_like(self._force_own)
            self._pbase = np.zeros_like(self._force_own)
        self._pf[...] = self._f
        self._pforce[...] = force
        kern = _kernels.aa_even if self._parity == 0 else _kernels.aa_odd
        walls = 0 if self.config.walls.periodic_y else 1
        kern(self._pf, self._pforce, 1, self._g_lat[0], self._g_lat[1], self.config.omega_plus,
             self.config.omega_minus, walls, self._ub, self._ut, self._prho, self._pvel, 1,
             self.config.nx, self.goff, self._fs, self._vs)
        w = self.config.walls
        fill_ghosts_odd(self._pvel, self.goff, w.bottom_velocity, w.top_velocity)
        return self._pvel

    def preview_velocity(self, force):
        """The velocity that :meth:`step` under ``force`` (2, ny + 2 goff, nx) [N/m^3] or None
        would give, from a step taken on a copy of the populations (the state left as it is);
        ``force`` is also the base about which :meth:`force_response` linearises. A buffer,
        valid until the next call."""
        if force is None:
            self._preview_step(np.zeros_like(self._force_own))
            self._pbase[...] = 0.0
        else:
            self._preview_step(force)
            self._pbase[...] = force
        return self._pvel

    def force_response(self, force):
        """The linearised velocity response (2, ny + 2 goff, nx) [m/s] of one step to ``force``
        [N/m^3] about the last :meth:`preview_velocity`'s force f0: (u(f0 + e g) - u(f0 - e g))
        / (2 e), e g at most ``RESPONSE_STEP`` in lattice units; two steps on copies. A fresh
        array."""
        m = float(np.max(np.abs(force)))
        if m == 0.0:
            return np.zeros_like(self._vel_phys)
        if not hasattr(self, "_pbase"):
            self.preview_velocity(None)
        e = self.RESPONSE_STEP / (m * self._fs)
        up = self._preview_step(self._pbase + e * force).copy()
        return (up - self._preview_step(self._pbase - e * force)) / (2.0 * e)

    _STATE = ("_f", "_rho_lat", "_vel_phys")
    _SCALARS = ("_parity", "_has_force", "_vel_valid", "_vel_time", "t", "step_count")

    def state(self) -> dict:
        out = {k: getattr(self, k).copy() for k in self._STATE}
        out["_force"] = self._force.copy()
        out.update({k: getattr(self, k) for k in self._SCALARS})
        return out

    def load_state(self, state: dict) -> None:
        for k in self._STATE + ("_force",):
            a = self._force_own if k == "_force" else getattr(self, k)
            if a.shape != state[k].shape or a.dtype != state[k].dtype:
                raise ValueError(f"checkpoint: {k} has shape {state[k].shape} {state[k].dtype}, "
                                 f"expected {a.shape} {a.dtype} (a different scene?)")
            a[...] = state[k]
        self._force = self._force_own
        for k in self._SCALARS:
            setattr(self, k, type(getattr(self, k))(state[k]))
        self._version += 1

    def velocity(self) -> np.ndarray:
        if not self._vel_valid:
            raise RuntimeError("LBMSolver.velocity(): the last step was taken with "
                               "want_velocity=False")
        return self._vel_phys

    @property
    def velocity_time(self) -> float:
        return self._vel_time

    def current_velocity(self) -> np.ndarray:
        """Guo velocity at the current time t (moments pass, corrected with the last force), on
        the IB grid with ghost rows filled [m/s]. Read-only, and kept until the state changes:
        the midpoint scheme asks for it at the end of one step and at the start of the next,
        which then costs no second moments pass."""
        if self._cv is not None and self._cv[0] == self._version:
            return self._cv[1]
        _, vel = self._moments_ib(self._vs)
        w = self.config.walls
        fill_ghosts_odd(vel, self.goff, w.bottom_velocity, w.top_velocity)
        vel.flags.writeable = False
        self._cv = (self._version, vel)
        return vel

    def _moments_ib(self, vs: float):
        """(rho (ny, nx) lattice units, vs * Guo velocity on the IB grid (2, ny + 2 goff, nx),
        ghost rows zero) at the current time: one moments pass."""
        cfg = self.config
        rho = np.empty((cfg.ny, cfg.nx), dtype=self.dtype)
        vel = np.empty((2, cfg.ny + 2 * self.goff, cfg.nx), dtype=self.dtype)
        vel[:, :self.goff] = 0.0                  # the kernel writes the physical rows; a 4 MB
        vel[:, cfg.ny + self.goff:] = 0.0         # np.zeros would cost 0.14 ms of zero-filling
        fl = self._force if self._has_force else self._dummy2
        walls = 0 if cfg.walls.periodic_y else 1
        _kernels.moments(self._f, self._parity, walls, self._ub, self._ut, fl, self._has_force,
                         self._g_lat[0], self._g_lat[1], rho, vel, cfg.nx, self.goff, self._fs,
                         vs)
        return rho, vel

    def _moments(self):
        """(rho, Guo velocity) at the current time in lattice units, physical rows only."""
        rho, vel = self._moments_ib(1.0)
        return rho, vel[:, self.goff:self.goff + self.config.ny, :]

    def fields(self) -> dict:
        rho, vel = self._moments()
        u = self.config.units
        return {"velocity": vel.astype(np.float64) * u.velocity,
                "density": rho.astype(np.float64) * u.rho0}

    def populations(self) -> np.ndarray:
        """Pre-collision populations at the current time in standard layout, (9, ny, nx), lattice units."""
        walls = 0 if self.config.walls.periodic_y else 1
        return _kernels.to_standard(self._f, self._parity, walls, self._ub, self._ut, self.config.nx)

    def total_mass(self) -> float:
        """Fluid mass per unit depth [kg/m]: sum of populations times rho0 h^2."""
        u = self.config.units
        return float(_kernels.total_mass(self._f, self.config.nx)) * u.rho0 * u.h ** 2

    def guard(self) -> "str | None":
        """Non-finite populations, density deviation above lbm.max_density_deviation, or a
        lattice Mach number above min(2 max_mach, 0.5) (one moments pass)."""
        rho, vel = self._moments_ib(1.0)
        bad, dev, u2 = _kernels.guard_stats(rho, vel, self.goff)
        if bad:
            return "non-finite density or velocity in the lattice"
        if dev > self.config.max_density_deviation:
            return (f"density deviation max |rho - rho0| / rho0 = {dev:.3g} > "
                    f"lbm.max_density_deviation = {self.config.max_density_deviation:g}")
        ma = math.sqrt(u2) * math.sqrt(3.0)
        bound = min(2 * self.config.max_mach, 0.5)
        if ma > bound:
            return f"lattice Mach number {ma:.3g} > {bound:g} (2 x lbm.max_mach)"
        return None

    def density_variation(self) -> float:
        """max |rho - rho0| / rho0 over the lattice at the current time."""
        rho, _ = self._moments()
        return float(np.max(np.abs(rho.astype(np.float64) - 1.0)))

    def diagnostics(self) -> dict:
        return {"max density variation |rho - rho0| / rho0": self.density_variation()}

    def membrane_dt_coefficient(self, scheme: str) -> "float | None":
        return MEMBRANE_DT_COEFFICIENT.get(scheme)

    def implicit_dt_measured(self) -> "float | None":
        return IMPLICIT_DT_MEASURED

    #: measured: the density deviation a traction T on the membranes raises in the lattice is
    #: 0.52-0.53 x T / (rho c_s^2) on the quick 20 % scene (walls' repulsion 1 um, dt 2e-8 to
    #: 1.1e-7 s; 2026-12-25, README "The seed's red cell at 20 %"), 0.38-0.45 for one platelet
    #: (tests/test_cells_scene.py)
    TRACTION_DENSITY_RATIO = 0.5

    def wall_traction_capacity(self) -> "tuple[float, str]":
        """The lattice is weakly compressible: a pressure p moves its density by p / (rho c_s^2),
        c_s = h / (sqrt(3) dt) (Crowl & Fogelson 2010, after eq. 6), so a traction T raises a
        density deviation of about :attr:`TRACTION_DENSITY_RATIO` T / (rho c_s^2); the guard
        stops the run above lbm.max_density_deviation."""
        cfg, u = self.config, self.config.units
        pc = u.rho0 * (u.h / u.dt) ** 2 / 3.0
        cap = cfg.max_density_deviation * pc / self.TRACTION_DENSITY_RATIO
        return cap, (f"the LBM's lattice carries within lbm.max_density_deviation = "
                     f"{cfg.max_density_deviation:g} at this dt ({cfg.max_density_deviation:g} x "
                     f"rho c_s^2 / {self.TRACTION_DENSITY_RATIO:g}, rho c_s^2 = {pc:.3g} Pa; "
                     "an estimate): expect its density guard to stop the run")

    def dt_limits(self) -> "list[tuple[float, str]]":
        cfg, u = self.config, self.config.units
        ma = u.mach(cfg.u_max)
        if not ma > 0:
            return []
        return [(u.dt * cfg.max_mach / ma, "the LBM's Mach number (Ma = u dt sqrt(3) / h <= "
                 f"lbm.max_mach = {cfg.max_mach:g} at the expected {cfg.u_max:.3g} m/s)")]

    def headline(self) -> dict:
        r = self.report()
        return {k: r[k] for k in ("solver", "collision", "tau", "mach_expected", "nx", "ny",
                                  "precision")}

    def report(self) -> dict:
        cfg, u = self.config, self.config.units
        return {
            "solver": self.name,
            "collision": cfg.collision,
            "tau": u.tau,
            "tau_minus": 1.0 / cfg.omega_minus,
            "trt_magic": cfg.trt_magic if cfg.collision == "trt" else None,
            "nx": cfg.nx,
            "ny": cfg.ny,
            "h_m": u.h,
            "dt_s": u.dt,
            "precision": cfg.dtype,
            "mach_expected": u.mach(cfg.u_max),
            "u_max_expected_m_s": cfg.u_max,
            "u_max_lattice_expected": cfg.u_max / u.velocity,
        }


def fill_ghosts_odd(u: np.ndarray, ghost: int, wall_bottom, wall_top) -> None:
    """Fill ghost rows by odd reflection across the walls (Crowl & Fogelson 2010, section 2.4).

    The wall lies half a spacing below the first interior row (halfway bounce-back). Ghost row
    ``g - 1 - k`` is the image of interior row ``g + k``: ``u_ghost = 2 U_wall - u_image``, so an
    interpolated velocity tends to the wall's velocity at the wall (exactly, for a symmetric kernel
    whose weights sum to one).

    Parameters
    ----------
    u : (ncomp, ny, nx) array, modified in place; rows ``[0, ghost)`` and ``[ny-ghost, ny)`` are ghosts.
    ghost : number of ghost rows per side.
    wall_bottom, wall_top : sequences of ncomp wall velocity components [m/s].
    """
    if ghost == 0:
        return
    ny = u.shape[1]
    if ny >= 3 * ghost:
        # at least `ghost` interior rows: every image row is interior, so each side is one call
        w = np.empty((u.shape[0], 1, 1), dtype=u.dtype)     # 2 U_wall in u's precision, as
        w[:, 0, 0] = [2.0 * float(v) for v in wall_bottom]  # the row-by-row form rounds it
        np.subtract(w, u[:, ghost:2 * ghost][:, ::-1], out=u[:, :ghost])
        w[:, 0, 0] = [2.0 * float(v) for v in wall_top]
        np.subtract(w, u[:, ny - 2 * ghost:ny - ghost][:, ::-1], out=u[:, ny - ghost:])
        return
    # a channel thinner than the ghost rows: images of ghost rows, filled row by row, sides
    # alternating (the outer rows then reflect the freshly filled inner ones)
    for c in range(u.shape[0]):
        ub, ut = float(wall_bottom[c]), float(wall_top[c])
        for k in range(ghost):
            u[c, ghost - 1 - k, :] = 2.0 * ub - u[c, ghost + k, :]
            u[c, ny - ghost + k, :] = 2.0 * ut - u[c, ny - ghost - 1 - k, :]


def equilibrium(rho: np.ndarray, u: np.ndarray) -> np.ndarray:
    """D2Q9 equilibrium, Crowl & Fogelson 2010 eq. 2, lattice units.

    rho : (ny, nx); u : (2, ny, nx). Returns (9, ny, nx).
    """
    E = _kernels.E
    W = _kernels.W
    eu = E[:, 0, None, None] * u[0] + E[:, 1, None, None] * u[1]
    uu = u[0] ** 2 + u[1] ** 2
    return W[:, None, None] * rho * (1.0 + 3.0 * eu + 4.5 * eu ** 2 - 1.5 * uu)

