"""The fluid-solver contract: what the IB coupling and the Simulation need, nothing more.

A new back-end (GPU LBM, FFT Navier-Stokes, ...) is one new subclass of :class:`FluidSolver`,
registered by name (see :mod:`ibframe.registry`).
"""
from __future__ import annotations

import abc
import dataclasses

import numpy as np

from .grid import IBGrid


@dataclasses.dataclass(frozen=True)
class WallSpec:
    """Walls of the box as the solver sees them (physical units).

    Attributes
    ----------
    periodic_y : no walls at all (fully periodic box).
    bottom_velocity, top_velocity : (ux, uy) of the walls at y = 0 and y = width [m/s].
    """

    periodic_y: bool
    bottom_velocity: tuple[float, float] = (0.0, 0.0)
    top_velocity: tuple[float, float] = (0.0, 0.0)


class FluidSolver(abc.ABC):
    """Abstract fluid solver.

    A solver advances its own state under an Eulerian force density given on its :attr:`ib_grid`
    and reports the physical velocity on that grid (ghost rows filled) for interpolation.

    Attributes every solver sets
    ----------------------------
    name : str             registry name.
    description : str      one line of what it is (``ibframe list``).
    ib_grid : IBGrid       grid on which forces are spread and velocities interpolated.
    dt : float             time step [s].
    t : float              simulated time of the state [s].
    step_count : int       steps taken.
    """

    name: str = "abstract"
    description: str = ""
    #: the dataclass of the solver's scene table ``[name]`` (made with
    #: :func:`ibframe.scene.scene_dataclass`, a docstring and unit under each field), or None;
    #: the scene loader validates the table with it and :meth:`from_scene` reads it as
    #: ``scene.solver_options``
    options: "type | None" = None
    #: the dataclass of the solver's own keys of the ``[machine]`` table, or None
    #: (``scene.machine_options``)
    machine_options: "type | None" = None
    #: how an error names one of this solver's options when it is given in another solver's
    #: table ("lbm.tether_stiffness: an FFT-solver option, not a key of [lbm] ...")
    option_noun: str = "an option of another solver"
    #: whether the solver can run a walled channel (its own walls, or tethered IB walls through
    #: :meth:`wall_markers`); one that cannot refuses such a scene in :meth:`from_scene`
    supports_walls: bool = True
    #: threads the solver wants numba's pool to use (None: the scene's machine.threads); a solver
    #: whose own library runs a thread pool (FFTW) asks for 1 so the two pools do not fight
    numba_threads: "int | None" = None
    #: precision of the arrays on :attr:`ib_grid` (the force it takes, the velocity it gives):
    #: the coupling allocates its force buffer in it
    dtype: np.dtype = np.dtype(np.float64)
    #: whether the velocity and force arrays are on a staggered (MAC) grid: component 0 on the
    #: x-faces half a cell left of :attr:`ib_grid`'s nodes, component 1 on the y-faces half a
    #: cell below (the coupling then spreads and interpolates each on its own faces)
    staggered: bool = False
    #: options of the solver's table whose default changed after they existed: a saved scene
    #: (a checkpoint's) without the key ran at this value, not at today's default
    former_defaults: "dict[str, object]" = {}
    #: options of the solver's table that only stop a run (blow-up guards): a run that passes
    #: them is the same whatever their values, so a restart may change them
    guard_keys: "tuple[str, ...]" = ()
    ib_grid: IBGrid
    dt: float
    t: float = 0.0
    step_count: int = 0

    @classmethod
    @abc.abstractmethod
    def from_scene(cls, scene) -> "FluidSolver":
        """Build the solver for a scene, checking every parameter (raises SceneError)."""

    @abc.abstractmethod
    def initialize(self, velocity: "np.ndarray | None" = None,
                   force: "np.ndarray | None" = None) -> None:
        """Set the state at t = 0.

        velocity : (2, ny, nx) [m/s] on the physical rows of :attr:`ib_grid` (default: rest).
        force : (2, ny_ib, nx) [N/m^3] Eulerian IB force density acting at t = 0 (solvers whose
            velocity definition depends on the force, like Guo-forced LBM, need it so that the
            velocity at t = 0 is exactly ``velocity``).
        """

    @abc.abstractmethod
    def step(self, force: "np.ndarray | None" = None, want_velocity: bool = True) -> None:
        """Advance one ``dt``.

        force : (2, ny_ib, nx) [N/m^3] IB force density on :attr:`ib_grid`, or None. Values on
            ghost rows are discarded. The scene's uniform driving force is added by the solver.
        want_velocity : whether :meth:`velocity` will be called after this step (lets a solver
            skip work in fluid-only runs).
        """

    @abc.abstractmethod
    def velocity(self) -> np.ndarray:
        """Physical velocity for interpolation, (2, ny_ib, nx) [m/s], ghost rows filled.

        Its time is :attr:`velocity_time` (a solver documents which velocity it reports).
        """

    def current_velocity(self) -> np.ndarray:
        """Physical velocity at the current time :attr:`t`, (2, ny_ib, nx) [m/s], ghost rows
        filled (a fresh array, or an internal or read-only buffer valid until the next step;
        callers copy before writing). Default: the
        step velocity, when its time is the current time."""
        if self.velocity_time != self.t:
            raise NotImplementedError(f"{type(self).__name__} must implement current_velocity()")
        return self.velocity()

    @property
    def velocity_time(self) -> float:
        """Simulated time [s] of the field returned by :meth:`velocity`."""
        return self.t

    # -- the linear response (implicit IB schemes) -----------------------------------------
    @classmethod
    def linear_in_force(cls, options) -> bool:
        """Whether, with the solver options ``options`` (``scene.solver_options``), one step's
        velocity is an affine function of the IB force it is given (the FFT solver in Stokes
        mode), or one the solver linearises accurately (the LBM in float64), so that an implicit
        IB scheme can apply the step's response inside a Krylov loop (:meth:`preview_velocity`,
        :meth:`force_response`). Default False."""
        return False

    def preview_velocity(self, force: "np.ndarray | None") -> np.ndarray:
        """The velocity (2, ny_ib, nx) [m/s] that :meth:`step` under ``force`` [N/m^3] would
        give, without changing the state (a buffer valid until the next call). Only solvers that
        are :meth:`linear_in_force` implement it."""
        raise NotImplementedError(f"{type(self).__name__} has no linear one-step response")

    def force_response(self, force: np.ndarray) -> np.ndarray:
        """The linear part of one step: ``preview_velocity(f0 + force) - preview_velocity(f0)``
        (2, ny_ib, nx) [m/s] for any f0 (a solver that linearises: about the f0 of the last
        :meth:`preview_velocity`), without changing the state (a buffer valid until the next
        call). Only solvers that are :meth:`linear_in_force` implement it."""
        raise NotImplementedError(f"{type(self).__name__} has no linear one-step response")

    @abc.abstractmethod
    def fields(self) -> dict[str, np.ndarray]:
        """Eulerian fields at the current time :attr:`t`, in SI units, physical rows only.

        Keys: 'velocity' (2, ny, nx) [m/s]; 'density' (ny, nx) [kg/m^3] (constant for an
        incompressible solver).
        """

    def wall_markers(self) -> list[dict]:
        """Walls this solver needs built from tethered IB points, as keyword dicts for the
        'tethered_wall' structure (name, y [m], length [m], spacing [m], velocity [m/s],
        stiffness [N/m^3]). Solvers with walls of their own (the LBM's bounce-back) need none."""
        return []

    def state(self) -> dict:
        """Everything needed to continue bit for bit: name -> numpy array or scalar."""
        raise NotImplementedError(f"{type(self).__name__} does not support checkpoints")

    def load_state(self, state: dict) -> None:
        """Restore what :meth:`state` returned (same scene, same solver)."""
        raise NotImplementedError(f"{type(self).__name__} does not support checkpoints")

    def guard(self) -> "str | None":
        """A cheap check of the fluid state; a one-line description of what is wrong, or None."""
        return None

    def warnings(self) -> list[str]:
        """One-line warnings about the set-up (e.g. a dt above an estimated stability limit)."""
        return []

    def report(self) -> dict:
        """Solver parameters and derived numbers worth storing (e.g. tau, Mach), JSON-ready."""
        return {"solver": self.name, "dt": self.dt}

    def headline(self) -> dict:
        """The few entries of :meth:`report` printed when a run starts (name -> value)."""
        return {"solver": self.name}

    def diagnostics(self) -> dict:
        """Numbers worth printing at the end of a run: one-line description -> value (e.g. the
        LBM's largest density variation). Default: none."""
        return {}

    def membrane_dt_coefficient(self, scheme: str) -> "float | None":
        """c in the largest stable dt = c sqrt(rho h^3 / E) of an explicit IB step with elastic
        membranes of stiffness E [N/m] (the inertial limit: the fluid's mass rho h^2 in a grid
        cell against a spring E; measured per solver and IB ``scheme``, None if unknown). The
        structures turn it into a dt (:meth:`ibframe.structure.Structure.stable_dt`)."""
        return None

    def wall_traction_capacity(self) -> "tuple[float, str] | None":
        """(the largest traction T_max [Pa] a membrane may press on the fluid at this dt before
        the solver's own guard stops the run, how that figure is set and what happens above it,
        naming the scene key), or None where the solver has no such bound (an incompressible
        one). T_max must go as 1 / dt^2 (a weakly compressible fluid's rho c_s^2, c_s ~ h / dt):
        the model turns it into the dt limit dt sqrt(T_max / T) of a contact force's traction T
        at the start (e.g. ``ib.wall_repulsion_range``)."""
        return None

    def dt_limits(self) -> "list[tuple[float, str]]":
        """The solver's own estimated stability limits on dt beside the membranes' (e.g. the
        FFT solver's tethered walls): [(largest stable dt [s], what sets it, naming the scene
        key)], [] when none applies to this set-up (the planner and ``ibframe run`` check
        them)."""
        return []

    def implicit_dt_measured(self) -> "float | None":
        """The largest dt [s] at which an implicit IB scheme (``needs_linear_fluid``) was
        measured stable on this solver (``ibframe validate stiff-membrane``), a lower bound, or
        None if unknown. The planner warns above it."""
        return None

    @property
    def node_count(self) -> int:
        """Grid nodes the solver updates per step (for MLUPS): by default the physical rows of
        :attr:`ib_grid`."""
        g = self.ib_grid
        return g.nx * (g.interior.stop - g.interior.start)

    # -- diagnostics with defaults ---------------------------------------------------------
    def kinetic_energy(self) -> float:
        """Kinetic energy per unit depth [J/m] of the physical rows."""
        f = self.fields()
        h = self.ib_grid.h
        return float(0.5 * np.sum(f["density"] * np.sum(f["velocity"] ** 2, axis=0)) * h * h)

    def total_mass(self) -> float:
        """Fluid mass per unit depth [kg/m] of the physical rows."""
        return float(np.sum(self.fields()["density"]) * self.ib_grid.h ** 2)
