"""The Simulation owns the loop: time stepping, output schedule, progress bar, final report.

The model (solver + coupling + structures) is kept apart from the loop, so a new solver or
structure changes nothing here.
"""
from __future__ import annotations

import dataclasses
import json
import math
import warnings as _warnings
import time as _time
from pathlib import Path

import numpy as np

from .coupling import IBCoupling
from .errors import IbframeWarning, SceneError, SimulationError
from .flow import analytic_ux
from .registry import get_solver, get_structure
from .scene import Scene, grid_shape as scene_grid_shape, scene_from_dict, scene_to_json
from .stepping import get_scheme
from .structure import StructureSet


@dataclasses.dataclass
class RunResult:
    """What a run produced.

    h5_path / profile_png : output files (None if not written). steps : steps taken.
    t : final simulated time [s]. wall_seconds : elapsed wall time. mlups : lattice/grid node
    updates per second (millions). report : solver report. profile_error : relative L2 error of
    the x-averaged velocity profile against the analytic one (None if no analytic solution).
    """

    h5_path: "Path | None"
    profile_png: "Path | None"
    steps: int
    t: float
    wall_seconds: float
    mlups: float
    report: dict
    profile_error: "float | None" = None
    structures: "dict | None" = None


def _set_threads(n: int) -> int:
    import numba
    n = int(n) if n else numba.config.NUMBA_NUM_THREADS
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


class Simulation:
    """A scene made runnable: ``Simulation(scene).run()``.

    Attributes
    ----------
    scene : the frozen Scene. solver : its FluidSolver. coupling : the IBCoupling on the solver's
    grid. structures : the StructureSet (empty without cells). scheme : the IB time scheme.
    """

    def __init__(self, scene: Scene, structures: "StructureSet | None" = None):
        self.scene = scene
        self.threads = _set_threads(scene.machine.threads)
        solver_cls = get_solver(scene.solver)
        self.solver = solver_cls.from_scene(scene)
        self.warnings = list(self.solver.warnings())
        if self.solver.numba_threads is not None:
            _set_threads(self.solver.numba_threads)
        self.coupling = IBCoupling(self.solver.ib_grid, scene.ib.delta,
                                   dtype=getattr(self.solver, "dtype", np.float64))
        self.structures = structures if structures is not None else StructureSet()
        #: the run's random-number generator (Scene.seed); saved in and restored from checkpoints
        self.rng = np.random.default_rng(scene.seed)
        g = self.solver.ib_grid
        nx_, ny_ = scene_grid_shape(scene.domain)
        if scene.packing.hematocrit > 0 or scene.packing.platelets > 0:
            packed = get_structure("cell_packing")(scene, g.h, nx_ * g.h,
                                                   scene.domain.y_boundary == "walls", ny_ * g.h,
                                                   self.rng)
            # the packed cells join [[cells]] and the [packing] table is emptied, so the scene
            # saved in outputs and checkpoints reruns the same cells without packing again
            scene = self.scene = dataclasses.replace(scene, cells=scene.cells + tuple(packed),
                                                     packing=type(scene.packing)())
        self.cells = None
        if scene.cells:
            self.cells = get_structure("cells")(scene, g.h, nx_ * g.h,
                                                scene.domain.y_boundary == "walls", ny_ * g.h)
            self.structures.add([self.cells])
            self._cell_rows = self.structures.slice(len(self.structures) - 1)  # cells' markers
            self._area0 = self.cells.areas(self.cells.initial_positions())
            self.warnings += self._membrane_dt_warnings()
            coarse = [i for i, c in enumerate(scene.cells) if c.marker_spacing > 0.5]
            if coarse:
                self.warnings.append(f"cells{coarse}: marker_spacing above h/2: cells may leak "
                                     "or interpenetrate (Crowl & Fogelson 2010, section 2.2)")
        # solvers on a periodic box ask for walls made of tethered IB points (built here, through
        # the registry, so the core never imports the structures package)
        wall_specs = self.solver.wall_markers()
        if wall_specs:
            wall_cls = get_structure("tethered_wall")
            self.structures.add([wall_cls.from_spec(**spec) for spec in wall_specs])
        self.scheme = get_scheme(scene.ib.scheme)
        for w in self.warnings:
            _warnings.warn(w, IbframeWarning, stacklevel=3)
        f0 = None
        if self.structures.n_markers:
            X = self.structures.X
            st = self.coupling.stencil(X)      # checked: names a marker outside the channel
            f0 = self.coupling.spread(X, self.structures.forces(X, 0.0), stencil=st).copy()
        self.solver.initialize(force=f0)

    # -- output helpers --------------------------------------------------------------------
    def _output_paths(self, directory=None):
        out = self.scene.output
        d = Path(directory if directory is not None else out.directory)
        stem = out.name or self.scene.name
        return d / f"{stem}.h5", d / f"{stem}_profile.png"

    def _frame_steps(self, n_steps: int) -> int:
        out = self.scene.output
        interval = out.interval if out.interval is not None else self.scene.time.duration / 10
        k = max(1, int(round(interval / self.solver.dt)))
        return k

    def profile(self):
        """(y [m], x-averaged u_x [m/s], analytic u_x or None) at the current time."""
        fld = self.solver.fields()
        g = self.solver.ib_grid
        y = g.y[g.interior]
        ux = fld["velocity"][0].mean(axis=1)
        exact = analytic_ux(self.scene, y, self.solver.t)
        return y, ux, exact

    def profile_error(self) -> "float | None":
        """Relative L2 error of the x-averaged velocity profile against the analytic one."""
        y, ux, exact = self.profile()
        if exact is None:
            return None
        norm = np.linalg.norm(exact)
        if norm == 0:
            return float(np.linalg.norm(ux - exact))
        return float(np.linalg.norm(ux - exact) / norm)

    def membrane_dt_limit(self) -> "tuple[float, int] | None":
        """(estimated largest stable dt [s], cell index) of the explicit IB step for the stiffest
        cell: dt_max = c mu h / E with E the linearised stretching stiffness (Skalak 2 (G + 2K),
        Hooke 2 S) and c measured per solver and scheme (``ibframe validate stiff-membrane``)."""
        coeff = getattr(self.solver, "membrane_dt_coefficient", {}).get(self.scene.ib.scheme)
        if coeff is None or self.cells is None or not len(self.cells.cells):
            return None
        E = [2 * (c.shear_modulus + 2 * c.area_modulus) if c.tension_law == "skalak"
             else 2 * c.stiffness for c in self.cells.cells]
        i = int(np.argmax(E))
        return coeff * self.scene.fluid.viscosity * self.solver.ib_grid.h / E[i], i

    def _membrane_dt_warnings(self) -> list[str]:
        lim = self.membrane_dt_limit()
        if lim is None or self.solver.dt <= lim[0]:
            return []
        dt_max, i = lim
        c = self.scene.cells[i]
        return [f"time.dt = {self.solver.dt:.3g} s exceeds the estimated explicit-IB limit of "
                f"cells[{i}] ({c.kind}), {dt_max:.3g} s, by {self.solver.dt / dt_max:.2g}x: expect "
                "the run to blow up; reduce time.dt (or the membrane moduli)"]

    def _hint(self) -> str:
        """The first set-up warning (e.g. the explicit-IB dt limit), as a hint for an error."""
        return f" ({self.warnings[0]})" if self.warnings else ""

    def _guard(self) -> None:
        """Cheap blow-up checks: the solver's own (density, Mach, finite), finite markers,
        membrane stretch below ib.max_stretch, cell areas within ib.max_area_change."""
        head = f"step {self.solver.step_count}, t = {self.solver.t:.6g} s"
        hint = self._hint()
        self._guard_structures(head, hint)  # first: naming the cell says most
        msg = self.solver.guard()
        if msg is not None:
            raise SimulationError(f"{head}: {self.solver.name}: {msg}{hint}")

    def _guard_structures(self, head: str, hint: str) -> None:
        if self.structures.n_markers == 0:
            return
        X = self.structures.X
        bad = ~np.all(np.isfinite(X), axis=1)
        if np.any(bad):
            k = int(np.flatnonzero(bad)[0])
            name = self._owner(k)
            raise SimulationError(f"{head}: {name}: non-finite marker position (the explicit IB "
                                  f"step became unstable){hint}")
        if self.cells is not None:
            sl = self._cell_rows
            area, lam = self.cells.areas_and_stretch(X[sl])
            i_edge = int(np.argmax(lam))
            if lam[i_edge] > self.scene.ib.max_stretch:
                i = int(np.searchsorted(self.cells.offsets, i_edge, side="right") - 1)
                c = self.scene.cells[i]
                raise SimulationError(f"{head}: cells[{i}] ({c.kind}): membrane stretched to "
                                      f"lambda = {lam[i_edge]:.3g} > ib.max_stretch = "
                                      f"{self.scene.ib.max_stretch:g}{hint}")
            change = np.abs(area / self._area0 - 1)
            i = int(np.argmax(change))
            if change[i] > self.scene.ib.max_area_change:
                c = self.scene.cells[i]
                raise SimulationError(f"{head}: cells[{i}] ({c.kind}): enclosed area changed by "
                                      f"{100 * change[i]:.3g} % > ib.max_area_change = "
                                      f"{100 * self.scene.ib.max_area_change:g} %{hint}")

    def _owner(self, k: int) -> str:
        for i, s in enumerate(self.structures.structures):
            sl = self.structures.slice(i)
            if sl.start <= k < sl.stop:
                if s is self.cells:
                    j = int(np.searchsorted(self.cells.offsets, k - sl.start, side="right") - 1)
                    return f"cells[{j}] ({self.scene.cells[j].kind})"
                return getattr(s, "name", f"structure {i}")
        return f"marker {k}"

    def _write(self, writer, fld) -> None:
        writer.write_frame(self.solver.t, self.solver.step_count, fld)
        if self.cells is not None:
            sl = self._cell_rows
            X = self.structures.X[sl]
            writer.write_cells(self.cells.diagnostics(X), X)

    # -- the loop --------------------------------------------------------------------------
    def _checkpoint_path(self, directory) -> Path:
        d = self._output_paths(directory)[0].parent
        stem = self.scene.output.name or self.scene.name
        return d / f"{stem}_step{self.solver.step_count:010d}.ckpt.h5"

    def checkpoint(self, directory=None, frames: int = 0) -> Path:
        """Write a checkpoint of the current state (atomically) and prune old ones."""
        from .checkpoint import prune, save_checkpoint
        p = save_checkpoint(self._checkpoint_path(directory), scene_to_json(self.scene),
                            self.solver, self.structures, frames, rng=self.rng)
        prune(p.parent, self.scene.output.name or self.scene.name, self.scene.checkpoint.keep)
        return p

    def restore(self, path) -> int:
        """Load a checkpoint into this simulation; returns the number of output frames it had."""
        from .checkpoint import load_checkpoint
        ck = load_checkpoint(path)
        mine, theirs = json.loads(scene_to_json(self.scene)), json.loads(ck["scene"])
        try:            # a checkpoint written before a scene key was added: fill its default
            theirs = json.loads(scene_to_json(scene_from_dict(theirs)))
        except SceneError:
            pass
        for d in (mine, theirs):
            for k in ("output", "machine", "checkpoint"):
                d.pop(k, None)
        if mine != theirs:
            diff = sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))
            raise SceneError(f"--restart {str(path)!r}: the checkpoint is of a different scene "
                             f"(differs in: {', '.join(diff)})")
        self.solver.load_state(ck["solver_state"])
        if ck["X"].shape != self.structures.X.shape:
            raise SceneError(f"--restart {str(path)!r}: the checkpoint has {len(ck['X'])} markers, "
                             f"the scene {len(self.structures.X)}")
        self.structures.X = ck["X"].copy()
        self.structures.U = None if ck["U"] is None else ck["U"].copy()
        if ck["rng_state"] is not None:
            self.rng.bit_generator.state = ck["rng_state"]
        return ck["frames"]

    def run(self, duration: "float | None" = None, progress: bool = True, output: bool = True,
            directory=None, restart=None) -> RunResult:
        """Advance the scene to ``duration`` seconds from t = 0 (default: scene.time.duration).

        Writes the HDF5 file (frames every output.interval) and the profile PNG when ``output``,
        checkpoints on the scene's schedule and on SIGINT/SIGTERM (then raises
        :class:`Interrupted` saying how to resume). ``restart`` : a checkpoint to continue from;
        the output file is appended to, so the result equals an uninterrupted run.
        """
        import signal
        import threading

        sc = self.scene
        dt = self.solver.dt
        duration = sc.time.duration if duration is None else duration
        frames0 = 0
        if restart is not None:
            frames0 = self.restore(restart)
        start = self.solver.step_count
        n_total = max(1, int(math.ceil(duration / dt - 1e-9)))
        if restart is None and start:
            n_total += start  # a second run() call on the same simulation continues
        n_steps = max(0, n_total - start)
        every = self._frame_steps(n_total)
        ck = sc.checkpoint
        ck_every = max(1, int(round(ck.interval / dt))) if ck.interval else None
        writer = None
        h5_path, png_path = self._output_paths(directory)
        g = self.solver.ib_grid
        if output:
            from .io import OutputWriter
            if restart is not None and h5_path.exists():
                writer = OutputWriter.reopen(h5_path, frames0)
            else:
                writer = OutputWriter(h5_path, scene_to_json(sc), self.solver.name,
                                      self.solver.report(), g.x, g.y[g.interior],
                                      fields=sc.output.fields, dt=dt)
                if self.cells is not None:
                    writer.enable_cells([c.kind for c in sc.cells], self.cells.offsets)
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, unit="step", desc=sc.name, dynamic_ncols=True,
                       mininterval=0.5)
        stop = []
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, lambda s, f: stop.append(s))
        t0 = _time.perf_counter()
        last_wall_ck = t0
        try:
            if writer is not None and self.solver.step_count == 0:
                self._write(writer, self.solver.fields())
            done = 0
            gi = sc.ib.guard_interval
            while done < n_steps:
                sc_ = self.solver.step_count
                chunk = min(every - (sc_ % every), gi - (sc_ % gi), n_steps - done)
                if ck_every:
                    chunk = min(chunk, ck_every - (sc_ % ck_every))
                try:
                    for _ in range(chunk):
                        self.scheme.step(self.solver, self.coupling, self.structures)
                except SimulationError as exc:
                    hint = self._hint()
                    who = f"{self._owner(exc.marker)}, " if exc.marker is not None else ""
                    raise SimulationError(f"step {self.solver.step_count}, t = {self.solver.t:.6g} s: "
                                          f"{who}{exc}{hint}", marker=exc.marker) from None
                done += chunk
                if bar is not None:
                    bar.update(chunk)
                self._guard()
                if self.solver.step_count % every == 0 or done == n_steps:
                    fld = self.solver.fields()
                    if not np.all(np.isfinite(fld["velocity"])):
                        raise SimulationError(
                            f"step {self.solver.step_count}, t = {self.solver.t:.6g} s: "
                            "non-finite fluid velocity (the run became unstable)")
                    if writer is not None:
                        self._write(writer, fld)
                nf = writer.n_frames if writer is not None else 0
                now = _time.perf_counter()
                if output and ((ck_every and self.solver.step_count % ck_every == 0)
                               or (ck.wall_interval and now - last_wall_ck >= ck.wall_interval)):
                    self.checkpoint(directory, nf)
                    last_wall_ck = now
                if stop and done < n_steps:
                    p = self.checkpoint(directory, nf)
                    raise Interrupted(
                        f"interrupted at step {self.solver.step_count}, t = {self.solver.t:.6g} s; "
                        f"checkpoint written to {p}; resume with: ibframe run SCENE --restart {p}",
                        checkpoint=p)
        finally:
            for sig, hd in handlers.items():
                signal.signal(sig, hd)
            if bar is not None:
                bar.close()
            wall = _time.perf_counter() - t0
            struct_reports = self.structures.reports(self.solver.t) if len(self.structures) else {}
            if writer is not None:
                writer.set_attr("wall_seconds", wall)
                writer.set_attr("structure_reports", json.dumps(struct_reports, default=float))
                writer.close()
        nodes = g.nx * g.ny if g.periodic_y else g.nx * (g.ny - 2 * g.pad)  # updated nodes
        err = self.profile_error()
        png = None
        if output and sc.output.profile_plot:
            from .plots import plot_profile
            y, ux, exact = self.profile()
            png = plot_profile(y, ux, exact, png_path, title=f"{sc.name}: t = {self.solver.t:.4g} s "
                               f"({self.solver.name})", error=err)
        return RunResult(h5_path=h5_path if output else None, profile_png=png, steps=n_steps,
                         t=self.solver.t, wall_seconds=wall,
                         mlups=nodes * n_steps / max(wall, 1e-12) / 1e6,
                         report=self.solver.report(), profile_error=err,
                         structures=struct_reports)


class Interrupted(SimulationError):
    """The run was stopped by SIGINT/SIGTERM after writing a checkpoint (``checkpoint``)."""

    def __init__(self, message: str, checkpoint=None):
        super().__init__(message)
        self.checkpoint = checkpoint


def build(scene: Scene, structures: "StructureSet | None" = None) -> Simulation:
    """Turn a validated scene into a :class:`Simulation` (checks solver parameters first)."""
    if not isinstance(scene, Scene):
        raise SceneError("build() expects a Scene from ibframe.load_scene")
    return Simulation(scene, structures)
