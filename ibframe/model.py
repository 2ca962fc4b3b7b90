"""The model: a fluid solver, the IB coupling on its grid, the structures and an IB time scheme.

A :class:`Model` is what a scene describes, made runnable one step at a time: ``step()``, the
simulated time ``t``, its complete state for checkpoints (``state()`` / ``load_state()``) and a
cheap blow-up ``guard()``. It owns no loop, no files and no clock: :class:`ibframe.simulation.
Simulation` runs a model with callbacks (frames, guards, checkpoints, progress, user code).
Everything solver- or structure-specific is reached through the registry and the contracts
(:mod:`ibframe.fluid`, :mod:`ibframe.structure`), so a new solver or structure changes nothing
here.
"""
from __future__ import annotations

import dataclasses
import math
import warnings as _warnings

import numpy as np

from .coupling import IBCoupling
from .errors import IbframeWarning, SceneError, SimulationError
from .flow import analytic_ux
from .registry import get_solver, get_structure
from .scene import Scene, grid_shape as scene_grid_shape
from .stepping import get_scheme
from .structure import StructureSet


def set_threads(n: int) -> int:
    """Set numba's thread count for ``machine.threads = n`` (0: automatic, the cores other
    processes leave free now, :func:`ibframe.threads.auto_threads`; clipped to the cores);
    returns it."""
    from .threads import auto_threads, set_numba_threads
    return set_numba_threads(auto_threads(n))


class Model:
    """A scene made steppable.

    Attributes
    ----------
    scene : the frozen Scene (with randomly packed cells listed as ``cells``, so that it reruns
        the same cells). solver : its FluidSolver. coupling : the IBCoupling on the solver's grid.
    structures : the StructureSet (cells, then the walls a solver asks for). cells : the
        structure built from ``scene.cells`` (None without cells). scheme : the IB time scheme.
    rng : the run's random-number generator (``Scene.seed``; saved in checkpoints).
    warnings : one-line warnings about the set-up (also issued as IbframeWarning).
    threads : numba threads in use.
    """

    def __init__(self, scene: Scene, structures: "StructureSet | None" = None):
        if not isinstance(scene, Scene):
            raise TypeError(f"Model(scene): scene must be a Scene (ibframe.load_scene(...)), "
                            f"got {type(scene).__name__}")
        self.scene = scene
        from .threads import cores
        if scene.machine.threads > cores():
            raise SceneError(f"machine.threads = {scene.machine.threads}: this machine has "
                             f"{cores()} core(s); use 0 (automatic) or 1..{cores()}")
        self.threads = set_threads(scene.machine.threads)
        solver_cls = get_solver(scene.solver)
        if scene.domain.y_boundary == "walls" and not solver_cls.supports_walls:
            raise SceneError(f"domain.y_boundary = 'walls': the solver '{scene.solver}' has no "
                             "walls; use y_boundary = 'periodic' or another solver")
        self.solver = solver_cls.from_scene(scene)
        from .scene import check_step_count
        check_step_count(scene)
        self.warnings = list(self.solver.warnings())
        if self.solver.numba_threads is not None:
            set_threads(self.solver.numba_threads)
        self.coupling = IBCoupling(self.solver.ib_grid, scene.ib.delta, dtype=self.solver.dtype,
                                   staggered=self.solver.staggered)
        self.structures = structures if structures is not None else StructureSet()
        self.rng = np.random.default_rng(scene.seed)
        g = self.solver.ib_grid
        nx_, ny_ = scene_grid_shape(scene.domain)
        walls = scene.domain.y_boundary == "walls"
        if scene.packing.hematocrit > 0 or scene.packing.platelets > 0:
            packed = get_structure("cell_packing")(scene, g.h, nx_ * g.h, walls, ny_ * g.h,
                                                   self.rng)
            # the packed cells join [[cells]] and the [packing] table is emptied, so the scene
            # saved in outputs and checkpoints reruns the same cells without packing again
            scene = self.scene = dataclasses.replace(scene, cells=scene.cells + tuple(packed),
                                                     packing=type(scene.packing)())
        self.cells = None
        self._push_limit = None      # the walls' push at t = 0 (_wall_push_limit), once
        if scene.cells:
            self.cells = get_structure("cells")(scene, g.h, nx_ * g.h, walls, ny_ * g.h)
            self.structures.add([self.cells])
            self._push_limit = self._wall_push_limit()
            # the push first: it is the hint a density-guard stop at the first guard needs
            self.warnings += (self._wall_push_warnings() + self._membrane_dt_warnings()
                              + self.cells.warnings())
        # solvers on a periodic box ask for walls made of tethered IB points (built here, through
        # the registry, so the core never imports the structures package)
        wall_specs = self.solver.wall_markers()
        if wall_specs:
            wall_cls = get_structure("tethered_wall")
            self.structures.add([wall_cls.from_spec(**spec) for spec in wall_specs])
        self.scheme = get_scheme(scene.ib.scheme)
        if hasattr(self.scheme, "configure"):
            self.scheme.configure(scene)
        for w in self.warnings:
            _warnings.warn(w, IbframeWarning, stacklevel=3)
        f0 = None
        if self.structures.n_markers:
            X = self.structures.X
            st = self.coupling.stencil(X)      # checked: names a marker outside the channel
            f0 = self.coupling.spread(X, self.structures.forces(X, 0.0), stencil=st).copy()
        self.solver.initialize(velocity=self._initial_velocity(nx_, ny_), force=f0)

    def _initial_velocity(self, nx: int, ny: int) -> "np.ndarray | None":
        """(2, ny, nx) [m/s] on the channel's nodes (y = (j + 1/2) h) for flow.initial =
        'developed': the drive's steady profile (:func:`ibframe.flow.analytic_ux` at t = inf);
        None for 'rest'."""
        sc = self.scene
        if sc.flow.initial != "developed":
            return None
        y = (np.arange(ny) + 0.5) * sc.domain.h
        u = np.zeros((2, ny, nx))
        u[0] = analytic_ux(sc, y, np.inf)[:, None]
        return u

    # -- time ------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulated time of the state [s]."""
        return self.solver.t

    @property
    def dt(self) -> float:
        """Time step [s]."""
        return self.solver.dt

    @property
    def step_count(self) -> int:
        """Steps taken since t = 0."""
        return self.solver.step_count

    def step(self, n: int = 1) -> None:
        """Advance ``n`` steps of the IB scheme. A marker that leaves the channel or becomes
        non-finite raises SimulationError naming its body, the step and the time."""
        try:
            for _ in range(n):
                self.scheme.step(self.solver, self.coupling, self.structures)
        except SimulationError as exc:
            who = f"{self.structures.owner(exc.marker)}, " if exc.marker is not None else ""
            raise SimulationError(f"{self._head()}: {who}{exc}{self.hint()}",
                                  marker=exc.marker) from None

    # -- checks ----------------------------------------------------------------------------
    def _head(self) -> str:
        return f"step {self.solver.step_count}, t = {self.solver.t:.6g} s"

    def hint(self) -> str:
        """The first set-up warning (e.g. the explicit-IB dt limit), as a hint for an error."""
        return f" ({self.warnings[0]})" if self.warnings else ""

    def guard(self) -> None:
        """Cheap blow-up checks, raising SimulationError: the structures' first (naming the body
        says most: non-finite markers, membrane stretch, cell area), then the solver's own
        (density, Mach, finite)."""
        msg = self.structures.guard()
        if msg is not None:
            raise SimulationError(f"{self._head()}: {msg}{self.hint()}")
        msg = self.solver.guard()
        if msg is not None:
            raise SimulationError(f"{self._head()}: {self.solver.name}: {msg}{self.hint()}")

    def membrane_dt_limit(self) -> "tuple[float, str] | None":
        """(estimated largest stable dt [s] of the scene's IB step, the body that sets it):
        dt_max = c sqrt(rho h^3 / E), c measured per solver and scheme (for the implicit scheme
        the largest dt measured stable on the solver, a lower bound that does not depend on E:
        :meth:`ibframe.fluid.FluidSolver.implicit_dt_measured`) (times the delta kernel's
        ``membrane_dt_factor``)
        (:meth:`ibframe.fluid.FluidSolver.membrane_dt_coefficient`), E from the structures
        (:meth:`ibframe.structure.Structure.stable_dt`); None when either is unknown."""
        from .stepping import needs_linear_fluid
        if needs_linear_fluid(self.scene.ib.scheme):
            v = self.solver.implicit_dt_measured()
            return None if v is None else (v, f"the {self.solver.name} solver (any membrane)")
        c = self.solver.membrane_dt_coefficient(self.scene.ib.scheme)
        if c is None:
            return None
        from .delta import get_delta
        h = self.solver.ib_grid.h
        c *= get_delta(self.scene.ib.delta).membrane_dt_factor
        return self.structures.stable_dt(c * math.sqrt(self.scene.fluid.density * h ** 3))

    def stability_limits(self) -> list[dict]:
        """Every estimated limit on this scene's dt, smallest first: dicts with ``dt_s``, ``what``
        (the body or part that sets it), ``kind`` ('estimate': above it the run is expected to
        blow up; 'lower bound': the implicit step's largest measured-stable dt, beyond which
        nothing was measured) and ``exceeded`` (time.dt above it). From
        :meth:`membrane_dt_limit`, the solver's :meth:`~ibframe.fluid.FluidSolver.dt_limits` and
        the walls' push at the start (:meth:`_wall_push_limit`)."""
        from .stepping import needs_linear_fluid
        out = []
        lim = self.membrane_dt_limit()
        if lim is not None:
            out.append({"dt_s": float(lim[0]), "what": str(lim[1]),
                        "kind": ("lower bound" if needs_linear_fluid(self.scene.ib.scheme)
                                 else "estimate")})
        for dt, what in self.solver.dt_limits():
            out.append({"dt_s": float(dt), "what": what, "kind": "estimate"})
        push = self._push_limit
        if push is not None:
            out.append({"dt_s": float(push[0]), "what": push[1], "kind": "estimate",
                        "remedy": push[3], "outcome": "be stopped by the solver's guard"})
        for d in out:
            d["exceeded"] = bool(self.solver.dt > d["dt_s"])
        return sorted(out, key=lambda d: d["dt_s"])

    def predicted_unstable(self) -> "dict | None":
        """The smallest estimated limit (``kind`` 'estimate') that time.dt exceeds, or None: what
        ``ibframe run`` and ``ibframe ensemble`` refuse without ``--force``."""
        return next((d for d in self.stability_limits()
                     if d["exceeded"] and d["kind"] == "estimate"), None)

    def refusal(self, scene_arg: str) -> "str | None":
        """The one-line refusal of a scene :meth:`predicted_unstable` flags (None if none): the
        limit, what sets it, the outcome, a dt 0.7 of the limit and any other remedy;
        ``scene_arg`` is the scene as the user named it (for the `ibframe plan` hint)."""
        bad = self.predicted_unstable()
        if bad is None:
            return None
        dt = self.dt
        return (f"time.dt = {dt:.3g} s exceeds the estimated stability limit of {bad['what']}, "
                f"{bad['dt_s']:.3g} s, by {dt / bad['dt_s']:.2g}x: the run is predicted to "
                f"{bad.get('outcome', 'blow up')}; set time.dt to at most "
                f"{0.7 * bad['dt_s']:.3g} s (0.7 of the limit; `ibframe plan {scene_arg}` "
                "compares solvers and schemes)"
                + (f", or {bad['remedy']}" if bad.get("remedy") else "")
                + ", or add --force to run it anyway")

    def _membrane_dt_warnings(self) -> list[str]:
        lim = self.membrane_dt_limit()
        if lim is None or self.solver.dt <= lim[0]:
            return []
        dt_max, who = lim
        from .stepping import needs_linear_fluid
        if needs_linear_fluid(self.scene.ib.scheme):
            return [f"time.dt = {self.solver.dt:.3g} s exceeds the largest dt at which the "
                    f"{self.scene.ib.scheme} IB step was measured stable on {who}, "
                    f"{dt_max:.3g} s, by {self.solver.dt / dt_max:.2g}x (a lower bound: "
                    "beyond it nothing was measured); check the run, or reduce time.dt"]
        return [f"time.dt = {self.solver.dt:.3g} s exceeds the estimated explicit-IB limit of "
                f"{who}, {dt_max:.3g} s, by {self.solver.dt / dt_max:.2g}x: expect "
                "the run to blow up; reduce time.dt (or the membrane moduli)"]

    def _wall_push_limit(self) -> "tuple[float, str, str, str] | None":
        """The walls' contact force at t = 0 against the largest traction the solver carries
        (:meth:`ibframe.fluid.FluidSolver.wall_traction_capacity`): a cell starting inside the
        repulsion's range is pushed off at once, and on a weakly compressible fluid that push
        can stop the run at its first guard. Returns (the largest dt [s] at which the solver
        carries the push, what sets it, the one-line warning when time.dt is above it, the
        remedies besides a smaller dt), or None (no contact force, no cell inside its range, or
        a solver without such a bound). The capacity goes as 1 / dt^2, so the dt that carries a
        push T is dt sqrt(T_max / T). Computed once, in the constructor (``_push_limit``)."""
        cap = self.solver.wall_traction_capacity()
        if cap is None or self.cells is None:
            return None
        got = self.cells.wall_push(self.cells.initial_positions())
        if got is None:
            return None
        (T, i, d), (T_max, how) = got, cap
        ib, dt = self.scene.ib, self.solver.dt
        dt_max = dt * math.sqrt(T_max / T)
        d0_max = d + T_max / ib.wall_repulsion_stiffness
        what = (f"the walls' push at t = 0 (ib.wall_repulsion_range = "
                f"{ib.wall_repulsion_range * 1e6:.3g} um: {T:.3g} Pa on "
                f"{self.cells.body_label(i)}, {d * 1e6:.3g} um from a wall) on the "
                f"{self.solver.name} solver")
        kappa_max = ib.wall_repulsion_stiffness * T_max / T
        remedy = (f"ib.wall_repulsion_stiffness below {kappa_max:.3g} N/m^3 or "
                  f"ib.wall_repulsion_range below {d0_max * 1e6:.3g} um")
        warning = (f"ib.wall_repulsion_range = {ib.wall_repulsion_range * 1e6:.3g} um: the walls "
                   f"push {self.cells.body_label(i)}, {d * 1e6:.3g} um from a wall at t = 0, "
                   f"with {T:.3g} Pa, beyond the {T_max:.3g} Pa {how}; reduce time.dt below "
                   f"{dt_max:.3g} s, {remedy}")
        return dt_max, what, warning, remedy

    def _wall_push_warnings(self) -> list[str]:
        lim = self._push_limit
        return [lim[2]] if lim is not None and self.solver.dt > lim[0] else []

    # -- diagnostics -----------------------------------------------------------------------
    def profile(self):
        """(y [m], x-averaged u_x [m/s], analytic u_x or None) at the current time."""
        fld = self.solver.fields()
        g = self.solver.ib_grid
        y = g.y[g.interior]
        ux = fld["velocity"][0].mean(axis=1)
        return y, ux, analytic_ux(self.scene, y, self.solver.t)

    def profile_error(self) -> "float | None":
        """Relative L2 error of the x-averaged velocity profile against the analytic one."""
        y, ux, exact = self.profile()
        if exact is None:
            return None
        norm = np.linalg.norm(exact)
        if norm == 0:
            return float(np.linalg.norm(ux - exact))
        return float(np.linalg.norm(ux - exact) / norm)

    # -- state -----------------------------------------------------------------------------
    def state(self) -> dict:
        """Everything needed to continue bit for bit: {'solver': the solver's state, 'X', 'U',
        'rng_state'} (arrays copied)."""
        U = self.structures.U
        return {"solver": self.solver.state(), "X": self.structures.X.copy(),
                "U": None if U is None else U.copy(), "rng_state": self.rng.bit_generator.state}

    def load_state(self, state: dict) -> None:
        """Restore what :meth:`state` returned (same scene). Raises ValueError on a marker-count
        mismatch."""
        if state["X"].shape != self.structures.X.shape:
            raise ValueError(f"the state has {len(state['X'])} markers, the model "
                             f"{len(self.structures.X)}")
        self.solver.load_state(state["solver"])
        self.structures.X = np.array(state["X"], dtype=np.float64)
        self.structures.U = None if state["U"] is None else np.array(state["U"])
        if state.get("rng_state") is not None:
            self.rng.bit_generator.state = state["rng_state"]
