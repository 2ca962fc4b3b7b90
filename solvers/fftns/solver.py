"""Incompressible Navier-Stokes on a doubly periodic collocated grid, solved with FFTs.

The classical IB fluid solver (Peskin 2002, Acta Numerica, section 9; the scheme IB2d uses),
second order in space and time:

* centred differences D0 for gradient and divergence, the 5-point Laplacian L; in Fourier space
  D0 -> i s(k) with s = sin(k h) / h and L -> -(4/h^2)(sin^2(kx h/2) + sin^2(ky h/2));
* exact discrete projection P u = u - s (s . u) / |s|^2 (so D0 . u = 0 to round-off; modes with
  s = 0 -- the mean and the Nyquist rows -- carry no pressure and are left alone);
* Crank-Nicolson viscosity (implicit: viscosity puts no limit on dt);
* advection explicit in skew-symmetric form, second order in time by Peskin's two-stage scheme:
      u^{n+1/2} = A [u^n + dt/2 P(f/rho - S(u^n))]                 (backward Euler half step)
      u^{n+1}   = B u^n + dt A P(f/rho - S(u^{n+1/2}))             (Crank-Nicolson full step)
  with A = 1 / (1 - dt nu L / 2), B = (1 + dt nu L / 2) A. Without advection (``advection =
  false``, Stokes flow for Re << 1 such as Crowl & Fogelson's whole-blood scene) only the second line is
  used, with S = 0: one forward and one inverse FFT per step.

With ``fftns.grid = "mac"`` the velocity is staggered (Harlow & Welch 1965, Phys. Fluids 8, 2182;
Peskin 2002, section 9): u_x on the x-faces, u_y on the y-faces, the divergence the compact
face-to-centre difference D -> d(k) = (exp(i k h) - 1) / h, the gradient its adjoint, so the
projection P u = u - conj(d) (d . u) / |d|^2 is exact and |d|^2 = -L vanishes only for the mean:
no mode escapes the projection (the collocated D0 leaves the Nyquist rows -- the checkerboard
modes -- free of pressure); advection in the MAC skew-symmetric form
(:func:`_kernels.advection_mac`); the same time scheme. Each force component is spread, and each
velocity component interpolated, on its own faces (:class:`ibframe.coupling.IBCoupling`,
``staggered``).

Walls, when the scene has them, are rows of tethered IB markers (built by the framework from
:meth:`FFTNSSolver.wall_markers`); the periodic box extends ``wall_gap`` beyond each wall.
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
from .fft import FAST_PRIMES, FFT2, largest_prime_factor
from .options import FFTNSMachine, FFTNSOptions

#: largest stable dt of explicit IB with tethered walls = C sqrt(rho h / kappa); C measured by
#: ``ibframe validate tether-stability --solver fftns --resolutions 16,32`` (3.264-3.274 over
#: kappa = 1e8..1e11 N/m^3 and h = 1.56, 3.13 um; cosine4 kernel, markers at h/2, Stokes).
TETHER_DT_COEFF = 3.26

#: largest stable dt of explicit IB with membranes = c sqrt(rho h^3 / E) (see the LBM solver),
#: per IB scheme. Explicit: the smallest c measured over the red cells (K = 4..500 dyn/cm,
#: h = 0.2, 0.4 um: 7.69-8.86) and stiff platelets (x100, x1000: 7.57, 7.75), rounded down; the
#: seed's platelet itself is stable only to c = 3.6, at 1e-6 s, where something other than its
#: membrane sets the limit. Midpoint: times the stiff-membrane ratio 109.7 / 111.9.
MEMBRANE_DT_COEFFICIENT = {"explicit": 7.5, "midpoint": 7.35}

#: the largest dt [s] at which the implicit IB step (Stokes mode) was measured stable: every
#: trial of ``ibframe validate stiff-membrane --solver fftns --schemes implicit --area-moduli
#: 500,100,20,4`` (the seed's red cell, h = 1/7 um, 2000 steps, 2026-12-20) was stable up to
#: the search's cap, 5.12e-6 s; no law in E is known, so it is a dt, and a lower bound
IMPLICIT_DT_MEASURED = 5.12e-6


@dataclasses.dataclass(frozen=True)
class FFTNSConfig:
    """Physical set-up of the FFT solver (frozen; the state lives in the solver).

    nx, ny : nodes of the channel (physical rows); gap_rows : extra rows beyond each wall (0 for a
    periodic box); h [m]; dt [s]; rho [kg/m^3]; mu [Pa s]; walls : WallSpec; body_force [N/m^3]
    (acts inside the channel only); advection : Navier-Stokes or Stokes; tether_stiffness
    [N/m^3]; marker_spacing : wall marker spacing in units of h; fft_backend, threads, planning :
    machine settings; grid : 'collocated' or 'mac'.
    """

    nx: int
    ny: int
    gap_rows: int
    h: float
    dt: float
    rho: float
    mu: float
    walls: WallSpec
    body_force: tuple[float, float] = (0.0, 0.0)
    advection: bool = True
    tether_stiffness: float = 1e10
    marker_spacing: float = 0.5
    fft_backend: str = "auto"
    threads: int = 1
    planning: str = "FFTW_MEASURE"
    grid: str = "collocated"

    @property
    def ny_box(self) -> int:
        return self.ny + 2 * self.gap_rows


class FFTNSSolver(FluidSolver):
    """FFT/projection Navier-Stokes solver implementing the FluidSolver contract.

    IB grid: the whole periodic box, nodes at x = (i + 1/2) h and y = (j + 1/2 - gap_rows) h, so
    the channel rows sit at the same positions as the LBM's nodes. :meth:`velocity` after a step
    is u^{n+1} at t^{n+1} (Peskin's explicit IB step moves markers with it).
    """

    name = "fftns"
    description = ("classical FFT/projection Navier-Stokes on a periodic box, walls of tethered "
                   "IB points (Peskin 2002)")
    options = FFTNSOptions
    machine_options = FFTNSMachine
    option_noun = "an FFT-solver option"
    #: a checkpoint's scene without fftns.grid ran on the collocated grid (the default until
    #: 2026-12-24)
    former_defaults = {"grid": "collocated"}

    def __init__(self, config: FFTNSConfig):
        self.config = c = config
        self.dtype = np.dtype(np.float64)
        # FFTW's pthreads and numba's OpenMP pool spin against each other on a small machine
        # (measured at 256^2 on 2 cores: 39 ms per step with both at 2 threads, 2.7 ms with FFTW
        # at 2 and numba at 1): with a threaded FFT, numba kernels run on one thread
        self.numba_threads = 1 if c.threads > 1 else None
        self.staggered = c.grid == "mac"
        self._advection = _kernels.advection_mac if self.staggered else _kernels.advection
        self.dt = c.dt
        self.t = 0.0
        self.step_count = 0
        periodic = c.walls.periodic_y
        self.ib_grid = IBGrid(nx=c.nx, ny=c.ny_box, h=c.h, x0=0.5 * c.h,
                              y0=(0.5 - c.gap_rows) * c.h, periodic_y=True,
                              outside_rows=c.gap_rows)
        self._rows = slice(c.gap_rows, c.gap_rows + c.ny)
        self.fft = FFT2(2, c.ny_box, c.nx, backend=c.fft_backend, threads=c.threads,
                        effort=c.planning)
        h, nu = c.h, c.mu / c.rho
        kx = 2 * np.pi * np.fft.rfftfreq(c.nx, d=h)
        ky = 2 * np.pi * np.fft.fftfreq(c.ny_box, d=h)
        KX, KY = np.meshgrid(kx, ky)
        if self.staggered:     # the face-to-centre difference (exp(i k h) - 1) / h
            self._sx = np.ascontiguousarray(np.expm1(1j * KX * h) / h)
            self._sy = np.ascontiguousarray(np.expm1(1j * KY * h) / h)
        else:                  # D0 = i sin(k h) / h, without its i
            self._sx = np.ascontiguousarray(np.sin(KX * h) / h)
            self._sy = np.ascontiguousarray(np.sin(KY * h) / h)
        s2 = np.abs(self._sx) ** 2 + np.abs(self._sy) ** 2
        self._inv_s2 = np.where(s2 > 1e-12 * s2.max(), 1.0 / np.where(s2 > 0, s2, 1.0), 0.0)
        lap = -(4.0 / h ** 2) * (np.sin(KX * h / 2) ** 2 + np.sin(KY * h / 2) ** 2)
        self._A = 1.0 / (1.0 - 0.5 * c.dt * nu * lap)
        self._B = (1.0 + 0.5 * c.dt * nu * lap) * self._A
        self._lap = lap
        # uniform drive, acting inside the channel only (the fluid beyond the walls is not driven)
        body = np.zeros((2, c.ny_box, c.nx))
        body[0, self._rows] = c.body_force[0]
        body[1, self._rows] = c.body_force[1]
        self._body_hat = self.fft.forward(body / c.rho).copy()
        self._u = np.zeros((2, c.ny_box, c.nx))
        shape_hat = (2, c.ny_box, c.nx // 2 + 1)
        self._uh = np.zeros(shape_hat, dtype=complex)
        self._uh_half = np.zeros(shape_hat, dtype=complex)
        self._fh = np.zeros(shape_hat, dtype=complex)
        self._ah = np.zeros(shape_hat, dtype=complex)
        self._dummy = np.zeros((2, 1, 1))

    # -- construction from a scene ---------------------------------------------------------
    @classmethod
    def from_scene(cls, scene) -> "FFTNSSolver":
        import numba
        nx, ny = grid_shape(scene.domain)
        h = scene.domain.width / ny
        d = drive_of(scene)
        o = scene.solver_options
        m = scene.machine_options
        gap_rows = 0
        if not d.walls.periodic_y:
            delta = get_delta(scene.ib.delta)
            need = 0.5 * delta.support * h
            if o.wall_gap is None:
                # default: the full delta support; when the walls move relative to each other the
                # fluid beyond them is sheared too, and a gap of fixed rows would shear it at a
                # rate ~ 1/h, leaving an O(1) kink error at the walls: then the gap is W/2, so
                # the outside shear rate equals the inside one and the wall error is O(h).
                # Grown until the box size is FFT-friendly.
                gap_rows = int(math.ceil(2.0 * need / h - 1e-9))
                if d.walls.bottom_velocity[0] != d.walls.top_velocity[0]:
                    gap_rows = max(gap_rows, int(math.ceil(ny / 2)))
                while largest_prime_factor(ny + 2 * gap_rows) > FAST_PRIMES[-1]:
                    gap_rows += 1
            else:
                gap = o.wall_gap
                if gap < need * (1 - 1e-9):
                    raise SceneError(
                        f"fftns.wall_gap = {gap:.6g} m is too small for the delta kernel "
                        f"'{delta.name}' (support +-{0.5 * delta.support:g} h): must be >= "
                        f"{need:.6g} m so the two walls' stencils do not overlap across the box")
                gap_rows = gap / h
                if abs(gap_rows - round(gap_rows)) > 1e-3:
                    raise SceneError(f"fftns.wall_gap = {gap:.6g} m is {gap_rows:.6g} grid "
                                     f"spacings of domain.h = {h:.6g} m: must be a whole number")
                gap_rows = int(round(gap_rows))
        width_key = "fftns.wall_gap" if o.wall_gap is not None else "domain.width"
        for key, n in (("domain.length", nx), (width_key, ny + 2 * gap_rows)):
            p = largest_prime_factor(n)
            if p > FAST_PRIMES[-1]:
                what = ("grid points" if key == "domain.length"
                        else "grid points across the box (width + 2 wall_gap)")
                raise SceneError(
                    f"{key}: {n} {what} has the prime factor {p}; the FFT solver plans only sizes "
                    f"whose prime factors are <= {FAST_PRIMES[-1]} (e.g. {_good_size(n)})")
        n_mark = nx / o.marker_spacing
        if abs(n_mark - round(n_mark)) > 1e-6 and not d.walls.periodic_y:
            raise SceneError(f"fftns.marker_spacing = {o.marker_spacing:g}: the wall length "
                             f"({nx} h) must be a whole number of marker spacings")
        from ibframe.resources import check_memory
        # real fields (u, advection, force buffers, FFT buffers: ~8 x 2 components) and complex
        # spectra (~6 x 2 components of half size) per node
        check_memory(nx * (ny + 2 * gap_rows) * (16 * 8 + 12 * 8), f"a {nx} x {ny + 2 * gap_rows} grid")
        from ibframe.threads import auto_threads
        threads = auto_threads(scene.machine.threads)   # 0: the cores other processes leave free
        if nx * (ny + 2 * gap_rows) < 128 * 128:
            threads = 1  # threaded FFTW only pays off on larger grids (thread start-up per call)
        cfg = FFTNSConfig(nx=nx, ny=ny, gap_rows=gap_rows, h=h, dt=scene.time.dt,
                          rho=scene.fluid.density, mu=scene.fluid.viscosity, walls=d.walls,
                          body_force=d.body_force, advection=o.advection,
                          tether_stiffness=o.tether_stiffness, marker_spacing=o.marker_spacing,
                          fft_backend=m.fft_backend, threads=int(threads),
                          planning={"estimate": "FFTW_ESTIMATE", "measure": "FFTW_MEASURE",
                                    "patient": "FFTW_PATIENT"}[m.fft_planning], grid=o.grid)
        solver = cls(cfg)
        from ibframe.stepping import needs_linear_fluid
        # a scheme that treats the structure forces implicitly has no tether dt limit to warn of
        solver.implicit_forces = needs_linear_fluid(scene.ib.scheme)
        return solver

    #: whether the scene's IB scheme treats the structure forces (and so the tethers)
    #: implicitly (set by :meth:`from_scene`; no explicit tether limit then)
    implicit_forces = False

    def wall_markers(self) -> list[dict]:
        c = self.config
        if c.walls.periodic_y:
            return []
        common = dict(length=c.nx * c.h, spacing=c.marker_spacing * c.h,
                      stiffness=c.tether_stiffness)
        return [dict(name="bottom_wall", y=0.0, velocity=c.walls.bottom_velocity[0], **common),
                dict(name="top_wall", y=c.ny * c.h, velocity=c.walls.top_velocity[0], **common)]

    def tether_dt_limit(self) -> float:
        """Estimated largest stable dt [s] with the tethered walls (inf without walls)."""
        c = self.config
        if c.walls.periodic_y:
            return math.inf
        return TETHER_DT_COEFF * math.sqrt(c.rho * c.h / c.tether_stiffness)

    def dt_limits(self) -> "list[tuple[float, str]]":
        lim = self.tether_dt_limit()
        if math.isinf(lim) or self.implicit_forces:
            return []
        return [(lim, f"the tethered walls ({TETHER_DT_COEFF} sqrt(rho h / "
                      "fftns.tether_stiffness))")]

    def warnings(self) -> list[str]:
        lim = self.tether_dt_limit()
        if self.dt > lim and not self.implicit_forces:
            return [f"time.dt = {self.dt:.3g} s exceeds the estimated explicit-IB limit of the "
                    f"tethered walls, {lim:.3g} s = {TETHER_DT_COEFF} sqrt(rho h / "
                    f"fftns.tether_stiffness), by {self.dt / lim:.2g}x: expect the run to blow up; "
                    f"reduce time.dt or fftns.tether_stiffness (below "
                    f"{self.config.rho * self.config.h * (TETHER_DT_COEFF / self.dt) ** 2:.3g} N/m^3)"]
        return []

    # -- state -----------------------------------------------------------------------------
    def initialize(self, velocity=None, force=None) -> None:
        """Velocity (2, ny, nx) [m/s] at the channel's cell centres (rest elsewhere; on the MAC
        grid averaged to the faces), projected to be discretely divergence-free; ``force`` is
        not needed (the velocity does not depend on it)."""
        c = self.config
        u = np.zeros((2, c.ny_box, c.nx))
        if velocity is not None:
            u[:, self._rows] = velocity
        if self.staggered:     # the faces between two centres
            u[0] = 0.5 * (u[0] + np.roll(u[0], 1, axis=1))
            u[1] = 0.5 * (u[1] + np.roll(u[1], 1, axis=0))
        uh = self.fft.forward(u).copy()
        self._uh = self._project(uh)
        self._u[...] = self.fft.inverse(self._uh)
        self.t = 0.0
        self.step_count = 0

    def _project(self, vh):
        """Exact discrete projection onto divergence-free fields (D0, or the MAC grid's compact
        divergence; in place on ``vh``)."""
        div = (self._sx * vh[0] + self._sy * vh[1]) * self._inv_s2
        vh[0] -= np.conj(self._sx) * div
        vh[1] -= np.conj(self._sy) * div
        return vh

    def _explicit_hat(self, u, force):
        """FFT of S(u) - f / rho (an FFT buffer: use before the next forward FFT)."""
        f = self._dummy if force is None else force
        self._advection(u, self.config.h, self.fft.input_buffer(), f, force is not None,
                        1.0 / self.config.rho)
        return self.fft.forward_buffer()

    def step(self, force=None, want_velocity: bool = True) -> None:
        """One step (module docstring). force : (2, ny_box, nx) [N/m^3] or None.

        With advection, the force and the advection term are transformed together (one forward
        FFT per stage); the Fourier-space algebra (forcing, projection, viscous factors) is one
        fused numba pass per stage (:func:`_kernels.spectral_update`)."""
        c = self.config
        dt = c.dt
        k = (self._sx, self._sy, self._inv_s2, self._A, self._B, dt)
        if c.advection:
            self._ah[...] = self._explicit_hat(self._u, force)
            _kernels.spectral_update(self._uh, self._fh, 0, 0.0, self._body_hat, self._ah, 1, *k, 1,
                                     self._uh_half)
            u_half = self.fft.inverse(self._uh_half)
            ah = self._explicit_hat(u_half, force)
            _kernels.spectral_update(self._uh, self._fh, 0, 0.0, self._body_hat, ah, 1, *k, 0,
                                     self._uh)
        else:
            has_f = force is not None
            if has_f:
                self._fh[...] = self.fft.forward(force)
            _kernels.spectral_update(self._uh, self._fh, has_f, 1.0 / c.rho, self._body_hat,
                                     self._ah, 0, *k, 0, self._uh)
        self._u[...] = self.fft.inverse(self._uh)
        self.step_count += 1
        self.t = self.step_count * dt

    # -- the linear response (implicit IB schemes) -----------------------------------------
    @classmethod
    def linear_in_force(cls, options) -> bool:
        """Stokes mode (``fftns.advection = false``): the step u^{n+1} = B u^n + dt A P(f / rho +
        b) is affine in the force f."""
        return not options.advection

    def _stokes_hat(self, uh, force, bh, out_hat):
        c = self.config
        has_f = force is not None
        fh = self.fft.forward(force) if has_f else self._fh
        _kernels.spectral_update(uh, fh, has_f, 1.0 / c.rho, bh, self._ah, 0, self._sx, self._sy,
                                 self._inv_s2, self._A, self._B, c.dt, 0, out_hat)
        return self.fft.inverse(out_hat)

    def preview_velocity(self, force):
        """u^{n+1} = B u^n + dt A P(f / rho + b) of the Stokes step under ``force`` (2, ny_box,
        nx) [N/m^3] or None, the state left as it is: one forward and one inverse FFT. A buffer,
        valid until the next FFT."""
        self._require_stokes()
        return self._stokes_hat(self._uh, force, self._body_hat, self._preview_hat)

    def force_response(self, force):
        """dt A P(f / rho) (inverse FFT): the velocity one Stokes step makes from ``force``
        (2, ny_box, nx) [N/m^3] alone, the state left as it is; one forward and one inverse FFT.
        A buffer, valid until the next FFT."""
        self._require_stokes()
        return self._stokes_hat(self._zero_hat, force, self._zero_hat, self._preview_hat)

    def _require_stokes(self):
        if self.config.advection:
            raise NotImplementedError("the FFT solver's step is linear in the force only in "
                                      "Stokes mode (fftns.advection = false)")
        if not hasattr(self, "_zero_hat"):
            self._zero_hat = np.zeros_like(self._uh)
            self._preview_hat = np.zeros_like(self._uh)

    def state(self) -> dict:
        return {"_u": self._u.copy(), "_uh": self._uh.copy(), "t": self.t,
                "step_count": self.step_count, "grid": self.config.grid}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state`. A state of the other grid is refused (a checkpoint without a
        grid is collocated: it was written before the MAC grid existed)."""
        grid = str(state.get("grid", "collocated"))
        if grid != self.config.grid:
            raise ValueError(f"checkpoint: the FFT solver's state is on the '{grid}' grid and "
                             f"this run's fftns.grid is '{self.config.grid}' (the default became "
                             f"'mac' on 2026-12-24): restart with --set fftns.grid={grid}")
        for k in ("_u", "_uh"):
            a = getattr(self, k)
            if a.shape != state[k].shape:
                raise ValueError(f"checkpoint: {k} has shape {state[k].shape}, expected {a.shape}")
            a[...] = state[k]
        self.t = float(state["t"])
        self.step_count = int(state["step_count"])

    def velocity(self) -> np.ndarray:
        return self._u

    def fields(self) -> dict:
        """Velocity (2, ny, nx) [m/s] at the channel's cell centres (on the MAC grid the mean of
        the two faces around each centre) and density (ny, nx) [kg/m^3]."""
        u = self._u
        if self.staggered:
            u = np.stack([0.5 * (u[0] + np.roll(u[0], -1, axis=1)),
                          0.5 * (u[1] + np.roll(u[1], -1, axis=0))])
        u = u[:, self._rows].copy()
        return {"velocity": u, "density": np.full(u.shape[1:], self.config.rho)}

    def divergence(self) -> np.ndarray:
        """The discrete divergence of u on the whole box [1/s] (zero to round-off after every
        step): D0 . u at the nodes, or on the MAC grid the compact difference at the centres."""
        u, h = self._u, self.config.h
        if self.staggered:
            return ((np.roll(u[0], -1, 1) - u[0]) + (np.roll(u[1], -1, 0) - u[1])) / h
        return ((np.roll(u[0], -1, 1) - np.roll(u[0], 1, 1))
                + (np.roll(u[1], -1, 0) - np.roll(u[1], 1, 0))) / (2 * h)

    def report(self) -> dict:
        c = self.config
        return {"solver": self.name, "nx": c.nx, "ny": c.ny, "ny_box": c.ny_box,
                "gap_rows": c.gap_rows, "h_m": c.h, "dt_s": c.dt, "advection": c.advection,
                "tether_stiffness_N_m3": None if c.walls.periodic_y else c.tether_stiffness,
                "tether_dt_limit_s": None if c.walls.periodic_y else self.tether_dt_limit(),
                "fft_backend": self.fft.backend, "threads": c.threads, "grid": c.grid}

    def headline(self) -> dict:
        r = self.report()
        return {k: r[k] for k in ("solver", "grid", "nx", "ny_box", "advection",
                                  "tether_stiffness_N_m3",
                                  "tether_dt_limit_s", "fft_backend") if r[k] is not None}

    def membrane_dt_coefficient(self, scheme: str) -> "float | None":
        return MEMBRANE_DT_COEFFICIENT.get(scheme)

    def implicit_dt_measured(self) -> "float | None":
        return IMPLICIT_DT_MEASURED

    @property
    def node_count(self) -> int:
        """The whole periodic box (the fluid beyond the walls is solved for too)."""
        return self.config.nx * self.config.ny_box


def _good_size(n: int) -> int:
    m = n
    while largest_prime_factor(m) > FAST_PRIMES[-1]:
        m += 1
    return m
