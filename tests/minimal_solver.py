"""A third fluid solver, written inside the test suite: what adding a solver takes.

Unsteady Stokes flow on a doubly periodic box, solved exactly in Fourier space over each step
(the force held constant over the step): for every wavenumber k != 0 of the continuous
Laplacian and the exact projection P_k = I - k k^T / |k|^2,

    u_k(t + dt) = e^{-nu |k|^2 dt} u_k(t) + (1 - e^{-nu |k|^2 dt}) / (nu |k|^2) P_k f_k / rho,

and for k = 0, u_0 += dt f_0 / rho (so a uniform force gives u = F t / rho exactly). Plain
numpy, no walls. It is the FluidSolver contract and nothing more: one class, its options
dataclass, and one ``register_solver`` call (an entry-point line in an installed package).
"""
from __future__ import annotations

import numpy as np

from ibframe.errors import SceneError
from ibframe.flow import drive_of
from ibframe.fluid import FluidSolver
from ibframe.grid import IBGrid
from ibframe.scene import Number, grid_shape, scene_dataclass


@scene_dataclass
class SpectralStokesOptions:
    """The ``[spectral_stokes]`` table."""

    velocity_scale: Number(gt=0) = 1.0
    """Multiplies the reported velocity (1: the physical one). Only here so that the table has a
    key to validate; a real solver lists its options the same way."""


class SpectralStokesSolver(FluidSolver):
    """Exact-in-time Fourier Stokes solver on a periodic box (module docstring)."""

    name = "spectral_stokes"
    options = SpectralStokesOptions
    option_noun = "an option of the spectral Stokes test solver"
    supports_walls = False

    def __init__(self, nx, ny, h, dt, rho, mu, body_force, scale=1.0):
        self.ib_grid = IBGrid(nx=nx, ny=ny, h=h, x0=0.5 * h, y0=0.5 * h, periodic_y=True)
        self.dt, self.t, self.step_count = dt, 0.0, 0
        self.rho, self.scale = rho, scale
        self.body = np.array(body_force, dtype=float)
        kx = 2 * np.pi * np.fft.fftfreq(nx, d=h)
        ky = 2 * np.pi * np.fft.fftfreq(ny, d=h)
        KX, KY = np.meshgrid(kx, ky)
        k2 = KX ** 2 + KY ** 2
        nu = mu / rho
        self._decay = np.exp(-nu * k2 * dt)
        with np.errstate(divide="ignore", invalid="ignore"):
            self._gain = np.where(k2 > 0, (1 - self._decay) / (nu * k2), dt)
            self._P = np.array([[np.where(k2 > 0, 1 - KX * KX / k2, 1.0),
                                 np.where(k2 > 0, -KX * KY / k2, 0.0)],
                                [np.where(k2 > 0, -KX * KY / k2, 0.0),
                                 np.where(k2 > 0, 1 - KY * KY / k2, 1.0)]])
        self._u = np.zeros((2, ny, nx))

    @classmethod
    def from_scene(cls, scene):
        if scene.domain.y_boundary != "periodic":
            raise SceneError("domain.y_boundary = 'walls': the spectral_stokes solver needs a "
                             "fully periodic box ('periodic')")
        nx, ny = grid_shape(scene.domain)
        d = drive_of(scene)
        return cls(nx, ny, scene.domain.h, scene.time.dt, scene.fluid.density,
                   scene.fluid.viscosity, d.body_force, scene.solver_options.velocity_scale)

    def initialize(self, velocity=None, force=None):
        self._u[...] = 0.0 if velocity is None else velocity
        self.t, self.step_count = 0.0, 0

    def step(self, force=None, want_velocity=True):
        f = np.zeros_like(self._u) if force is None else np.array(force, dtype=float)
        f += self.body[:, None, None]
        fh = np.fft.fft2(f) / self.rho
        ph = np.einsum("ijyx,jyx->iyx", self._P, fh)
        uh = np.fft.fft2(self._u) * self._decay + self._gain * ph
        self._u = np.real(np.fft.ifft2(uh))
        self.step_count += 1
        self.t = self.step_count * self.dt

    def velocity(self):
        return self.scale * self._u

    def fields(self):
        return {"velocity": self.scale * self._u.copy(),
                "density": np.full(self._u.shape[1:], self.rho)}

    def state(self):
        return {"u": self._u.copy(), "t": self.t, "step_count": self.step_count}

    def load_state(self, state):
        self._u[...] = state["u"]
        self.t, self.step_count = float(state["t"]), int(state["step_count"])
