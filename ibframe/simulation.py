"""The Simulation runs a model: the loop, with callbacks on schedules.

A :class:`Simulation` advances a :class:`ibframe.model.Model` and calls callbacks on three kinds
of schedule (the idea of Oceananigans.jl's simulations): every n steps
(:class:`IterationInterval`), every interval of simulated time (:class:`TimeInterval`: at the
steps that are multiples of round(interval / dt)), and every interval of wall-clock time
(:class:`WallTimeInterval`, checked between chunks of steps). A run's own work is made of the
same callbacks, added for the run from the scene: the blow-up guard (``ib.guard_interval``, and
before every frame and checkpoint, so that nothing is saved of a state the guard rejects),
output frames (``output.interval``), checkpoints (``checkpoint.interval`` / ``wall_interval``),
the progress bar, and the velocity-profile figure (:class:`AtEnd`: once, when the run ends). User
callbacks (``add_callback``) run after them, and may end the run early with
:meth:`Simulation.stop`.

    sim = ibframe.build(scene)
    angles = []
    sim.add_callback(lambda s: angles.append(s.cells.diagnostics(s.structures.X)["inclination"]),
                     TimeInterval(1e-5))
    sim.run()
"""
from __future__ import annotations

import dataclasses
import json
import math
import time as _time
from pathlib import Path

import numpy as np

from .errors import IbframeError, SceneError, SimulationError
from .model import Model
from .registry import available_solvers
from .scene import IB_GUARD_KEYS, Scene, scene_from_dict, scene_to_json
from .structure import StructureSet


# ---------------------------------------------------------------------------------------------
# schedules and callbacks
# ---------------------------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class IterationInterval:
    """Every ``steps`` steps (when the step count is a multiple of it)."""

    steps: int

    def __post_init__(self):
        if not (isinstance(self.steps, (int, np.integer)) and self.steps >= 1):
            raise ValueError(f"IterationInterval: steps must be a whole number >= 1, got "
                             f"{self.steps!r}")

    def period(self, dt: float) -> int:
        return int(self.steps)


@dataclasses.dataclass(frozen=True)
class TimeInterval:
    """Every ``seconds`` of simulated time: at the steps that are multiples of
    max(1, round(seconds / dt))."""

    seconds: float

    def __post_init__(self):
        if not (math.isfinite(self.seconds) and self.seconds > 0):
            raise ValueError(f"TimeInterval: seconds must be > 0, got {self.seconds!r}")

    def period(self, dt: float) -> int:
        return max(1, int(round(self.seconds / dt)))


@dataclasses.dataclass(frozen=True)
class WallTimeInterval:
    """Every ``seconds`` of wall-clock time (checked between chunks of steps, so it fires at the
    first chunk end at least ``seconds`` after the last call)."""

    seconds: float

    def __post_init__(self):
        if not (math.isfinite(self.seconds) and self.seconds > 0):
            raise ValueError(f"WallTimeInterval: seconds must be > 0, got {self.seconds!r}")


@dataclasses.dataclass(frozen=True)
class AtEnd:
    """Once, after the last step of a run that reached its end time or was ended by
    :meth:`Simulation.stop` (not after an error or an interrupt)."""


@dataclasses.dataclass
class Callback:
    """``func(simulation)`` on ``schedule``; ``name`` for :meth:`Simulation.remove_callback`."""

    func: object
    schedule: "IterationInterval | TimeInterval | WallTimeInterval"
    name: str = ""
    _last_wall: float = dataclasses.field(default=0.0, repr=False)

    def due(self, step: int, dt: float, now: float) -> bool:
        if isinstance(self.schedule, AtEnd):
            return False
        if isinstance(self.schedule, WallTimeInterval):
            return now - self._last_wall >= self.schedule.seconds
        return step % self.schedule.period(dt) == 0


@dataclasses.dataclass
class RunResult:
    """What a run produced.

    h5_path / profile_png : output files (None if not written). steps : steps taken.
    t : final simulated time [s]. wall_seconds : elapsed wall time. mlups : grid node updates
    per second (millions). report : solver report. profile_error : relative L2 error of the
    x-averaged velocity profile against the analytic one (None if no analytic solution).
    structures : end-of-run reports of the structures. stopped : the reason a callback gave to
    :meth:`Simulation.stop`, or None when the run reached its end time. wall_seconds_total :
    wall time of all the run's legs (restarts and slices) up to its end [s]. threads : numba's
    thread count at the end; thread_changes : (step, threads, cores busy elsewhere) for each
    change the automatic thread count made (``machine.threads = 0``). checkpoint : the last
    checkpoint written (a finished run writes one, so ``--restart`` can extend it), or None.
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
    stopped: "str | None" = None
    wall_seconds_total: float = 0.0
    threads: int = 1
    thread_changes: tuple = ()
    checkpoint: "Path | None" = None


class Interrupted(IbframeError):
    """The run was stopped by SIGINT/SIGTERM after writing a checkpoint (``checkpoint``; None
    for a run without output). Not a :class:`SimulationError`: code that takes a blow-up as a
    result (a stability trial) must not take an interruption for one."""

    def __init__(self, message: str, checkpoint=None):
        super().__init__(message)
        self.checkpoint = checkpoint


# ---------------------------------------------------------------------------------------------
# the simulation
# ---------------------------------------------------------------------------------------------

class Simulation:
    """Runs a :class:`~ibframe.model.Model`: ``Simulation(scene).run()``.

    Parameters
    ----------
    model : a Model, or a Scene (a Model is built from it, with ``structures`` added first).

    Attributes
    ----------
    model : the model. callbacks : name -> :class:`Callback` (user callbacks; a run adds its own
    for the guard, frames, checkpoints and progress). The model's parts are reachable directly:
    scene, solver, coupling, structures, cells, scheme, rng, warnings, threads.
    """

    def __init__(self, model: "Model | Scene", structures: "StructureSet | None" = None):
        if isinstance(model, Model) and structures is not None:
            raise ValueError("Simulation(model, structures): a Model has its structures already "
                             "(give them to Model(scene, structures))")
        self.model = model if isinstance(model, Model) else Model(model, structures)
        self.callbacks: dict[str, Callback] = {}
        self._stop_reason = None
        self._guarded_step = -1      # the step the guard last passed (guarded once per step)
        self._checkpointed_step = -1
        self._output = None          # (HDF5 path, frames) this simulation has written
        self._wall_before = 0.0      # wall seconds of the earlier legs (restarts, slices)
        self._leg_t0 = None          # perf_counter at the start of the current leg
        self._last_checkpoint = None
        self._restored = None        # step and scene of the checkpoint restore() loaded
        self._profile_png = None

    # -- the model's parts -----------------------------------------------------------------
    scene = property(lambda self: self.model.scene)
    solver = property(lambda self: self.model.solver)
    coupling = property(lambda self: self.model.coupling)
    structures = property(lambda self: self.model.structures)
    cells = property(lambda self: self.model.cells)
    scheme = property(lambda self: self.model.scheme)
    rng = property(lambda self: self.model.rng)
    warnings = property(lambda self: self.model.warnings)
    threads = property(lambda self: self.model.threads)

    def profile(self):
        """(y [m], x-averaged u_x [m/s], analytic u_x or None) at the current time."""
        return self.model.profile()

    def profile_error(self) -> "float | None":
        """Relative L2 error of the x-averaged velocity profile against the analytic one."""
        return self.model.profile_error()

    def membrane_dt_limit(self):
        """See :meth:`ibframe.model.Model.membrane_dt_limit`."""
        return self.model.membrane_dt_limit()

    # -- callbacks -------------------------------------------------------------------------
    def add_callback(self, func, schedule, name: "str | None" = None) -> str:
        """Call ``func(self)`` on ``schedule`` (an IterationInterval, TimeInterval or
        WallTimeInterval) during every later :meth:`run`, after the run's own work at that step
        (guard, frame, checkpoint), or AtEnd. Returns its name (default: func's name, made
        unique)."""
        if not callable(func):
            raise TypeError(f"add_callback: func must be callable (func(simulation)), got "
                            f"{func!r}")
        if not isinstance(schedule, (IterationInterval, TimeInterval, WallTimeInterval, AtEnd)):
            raise TypeError("schedule must be an IterationInterval, TimeInterval, "
                            f"WallTimeInterval or AtEnd, got {schedule!r}")
        base = name or getattr(func, "__name__", "callback")
        name, k = base, 1
        while name in self.callbacks:
            k += 1
            name = f"{base}_{k}"
        self.callbacks[name] = Callback(func, schedule, name)
        return name

    def remove_callback(self, name: str) -> None:
        del self.callbacks[name]

    def stop(self, reason: str = "stopped by a callback") -> None:
        """End the running :meth:`run` after the current step's callbacks (the last frame is
        written; :attr:`RunResult.stopped` gives the reason)."""
        self._stop_reason = reason

    # -- output helpers --------------------------------------------------------------------
    def _stem(self) -> str:
        return self.scene.output.name or self.scene.name

    def _output_paths(self, directory=None):
        d = Path(directory if directory is not None else self.scene.output.directory)
        return d / f"{self._stem()}.h5", d / f"{self._stem()}_profile.png"

    def previous_outputs(self, directory=None) -> list:
        """The files an earlier run of this scene's name left in the output folder, which a new
        run (not a restart) replaces: the HDF5 file and its XDMF sidecar, the profile figure,
        the checkpoints, and the figures ``ibframe plot`` made of it."""
        h5 = self._output_paths(directory)[0]
        d, stem = h5.parent, self._stem()
        if not d.is_dir():
            return []
        found = [p for p in (h5, h5.with_suffix(".xdmf"), d / f"{stem}_profile.png",
                             d / f"{stem}_cells.png") if p.is_file()]
        for pattern in (f"{stem}_step*.ckpt.h5", f"{stem}_step*.ckpt.h5.tmp",
                        f"{stem}_*_t*ms.png", f"{stem}_*.gif", f"{stem}_frame*.png"):
            found += sorted(p for p in d.glob(pattern) if p.is_file())
        return found

    def end_step(self, duration: "float | None" = None, until: "float | None" = None) -> int:
        """The step a :meth:`run` with these arguments ends at: ``duration`` [s] from now, or
        ``until`` [s] (default: scene.time.duration), each rounded up to a whole step."""
        dt = self.solver.dt
        if duration is not None:
            return self.solver.step_count + max(1, int(math.ceil(duration / dt - 1e-9)))
        end = self.scene.time.duration if until is None else until
        return max(1, int(math.ceil(end / dt - 1e-9)))

    def output_estimate(self, duration: "float | None" = None) -> tuple[int, int]:
        """(frames, bytes) a run of ``duration`` [s] from now (default: to scene.time.duration)
        will write: the HDF5 frames (fields, and markers and cell diagnostics with cells) plus
        the checkpoints kept on disk at the end (the solver's state each: up to checkpoint.keep,
        the end state's included)."""
        sc, dt = self.scene, self.solver.dt
        now = self.solver.step_count
        end = self.end_step(duration)
        interval = sc.output.interval if sc.output.interval is not None else sc.time.duration / 10
        k = max(1, int(round(interval / dt)))
        frames = (end // k - now // k) + (1 if now == 0 else 0) + (0 if end % k == 0 else 1)
        g = self.solver.ib_grid
        nodes = len(g.x) * len(g.y[g.interior])
        per = 16
        per += sum({"velocity": 2, "density": 1}[f] for f in sc.output.fields) * nodes * 8
        n_cells = len(sc.cells)
        if self.cells is not None:
            per += self.cells.n_markers * 16 + n_cells * 9 * 8
        state = sum(v.nbytes for v in self.solver.state().values() if hasattr(v, "nbytes"))
        state += self.structures.X.nbytes * 2
        ck = sc.checkpoint
        scheduled = (end - now) // max(1, int(round(ck.interval / dt))) if ck.interval else 0
        kept = min(ck.keep, 1 + int(scheduled))      # the newest `keep`, the end one included
        return int(frames), int(frames * per + kept * state)

    def _write(self, writer, fld) -> None:
        writer.write_frame(self.solver.t, self.solver.step_count, fld)
        if self.cells is not None:
            sl = self.structures.slice(self.structures.structures.index(self.cells))
            X = self.structures.X[sl]
            writer.write_cells(self.cells.diagnostics(X), X)

    def _checkpoint_path(self, directory) -> Path:
        d = self._output_paths(directory)[0].parent
        return d / f"{self._stem()}_step{self.solver.step_count:010d}.ckpt.h5"

    def checkpoint(self, directory=None, frames: int = 0) -> Path:
        """Write a checkpoint of the current state (atomically) and prune old ones."""
        from .checkpoint import prune, save_checkpoint
        wall = self._wall_before + (_time.perf_counter() - self._leg_t0
                                    if self._leg_t0 is not None else 0.0)
        p = save_checkpoint(self._checkpoint_path(directory), scene_to_json(self.scene),
                            self.model, frames, wall_seconds=wall)
        prune(p.parent, self._stem(), self.scene.checkpoint.keep)
        self._last_checkpoint = p
        return p

    def restore(self, path) -> int:
        """Load a checkpoint into this simulation; returns the number of output frames it had."""
        ck = self.check_checkpoint(path)
        try:
            self.model.load_state({"solver": ck["solver_state"], "X": ck["X"], "U": ck["U"],
                                   "rng_state": ck["rng_state"]})
        except ValueError as exc:
            raise SceneError(f"--restart {str(path)!r}: {exc}") from None
        self._wall_before = ck["wall_seconds"]
        self._restored = {"step": ck["step"], "scene": ck["scene"]}
        return ck["frames"]

    def _check_output_matches(self, h5_path: Path, restart, frames0: int) -> None:
        """Refuse to append to an output file that is not the one the checkpoint's run wrote:
        it must hold the checkpoint's first ``frames0`` frames, the last of them at or before
        the checkpoint's step, and be of the same scene."""
        import h5py

        ck = self._restored              # what restore() read of the checkpoint
        why = None
        try:
            with h5py.File(h5_path, "r", swmr=True) as f:
                steps = f["frames/step"][...]
                theirs = f.attrs.get("scene", "")
        except (OSError, KeyError) as exc:
            why = f"it cannot be read as a run ({exc})"
        if why is None:
            if len(steps) < frames0:
                why = (f"it has {len(steps)} frames, the checkpoint's run had written "
                       f"{frames0}")
            elif frames0 and steps[frames0 - 1] > ck["step"]:
                why = (f"its frame {frames0 - 1} is at step {int(steps[frames0 - 1])}, after "
                       f"the checkpoint's step {ck['step']}")
            elif theirs and _scene_core(theirs) != _scene_core(ck["scene"]):
                why = "it is of another scene"
        if why is not None:
            raise SceneError(f"--restart {str(restart)!r}: the output file {str(h5_path)!r} is "
                             f"not the one this checkpoint's run wrote ({why}); give --output "
                             "the folder of that run")

    def check_checkpoint(self, path) -> dict:
        """The checkpoint at ``path`` (:func:`ibframe.checkpoint.load_checkpoint`) if this
        simulation can continue from it: the same scene but for its output, machine and
        checkpoint tables and a duration that may have grown; else a one-line SceneError."""
        from .checkpoint import load_checkpoint
        ck = load_checkpoint(path)
        if ck["solver"] != self.scene.solver:
            raise SceneError(f"--restart {str(path)!r}: the checkpoint is of a run on the "
                             f"'{ck['solver']}' solver, this scene runs on '{self.scene.solver}'")
        mine, theirs = _scene_core(scene_to_json(self.scene)), _scene_core(ck["scene"])
        if mine != theirs:
            diff = _differences(mine, theirs)
            raise SceneError(f"--restart {str(path)!r}: the checkpoint is of a different scene "
                             f"(differs in: {', '.join(diff)})")
        if ck["t"] > self.scene.time.duration * (1 + 1e-9):
            raise SceneError(f"--restart {str(path)!r}: the checkpoint is at t = {ck['t']:.6g} s, "
                             f"after the end of the run (time.duration = "
                             f"{self.scene.time.duration:.6g} s); to extend it, give a longer "
                             "duration: --set time.duration='...'")
        return ck

    # -- the loop --------------------------------------------------------------------------
    def run(self, duration: "float | None" = None, until: "float | None" = None,
            progress: bool = True, output: bool = True, directory=None,
            restart=None) -> RunResult:
        """Advance the model, calling the callbacks on their schedules.

        duration : simulated time to advance from the current time [s], or until : the
            simulated time to advance to [s] (default: scene.time.duration); both rounded up to
            a whole number of steps.
        output : write the HDF5 file (frames every output.interval), checkpoints on the scene's
            schedule and the profile PNG. On SIGINT/SIGTERM a checkpoint is written and
            :class:`Interrupted` raised, saying how to resume.
        restart : a checkpoint to continue from; the output file is appended to, so the result
            equals an uninterrupted run.
        """
        import signal
        import threading

        import numba

        if duration is not None and until is not None:
            raise ValueError("run(): give duration or until, not both")
        for key, v in (("duration", duration), ("until", until)):
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float))
                                  or not math.isfinite(v)):
                raise ValueError(f"run(): {key} must be a finite number of seconds, got {v!r}")
        if duration is not None and not duration > 0:
            raise ValueError(f"run(): duration must be > 0 s, got {duration!r}")
        if until is not None and until < self.solver.t - 0.5 * self.solver.dt:
            raise ValueError(f"run(): until = {until!r} s is before the current time "
                             f"{self.solver.t:.6g} s")
        sc = self.scene
        dt = self.solver.dt
        frames0 = 0
        if restart is not None:
            frames0 = self.restore(restart)
        start = self.solver.step_count
        n_steps = max(0, self.end_step(duration, until) - start)
        h5_path, png_path = self._output_paths(directory)
        g = self.solver.ib_grid
        writer = None
        if output:
            from .io import OutputWriter
            if restart is not None and h5_path.exists():
                self._check_output_matches(h5_path, restart, frames0)
                writer = OutputWriter.reopen(h5_path, frames0)
                writer.set_attr("scene", scene_to_json(sc))      # its duration may have grown
            elif (self._output is not None and self._output[0] == h5_path
                  and h5_path.exists() and self.solver.step_count > 0):
                writer = OutputWriter.reopen(h5_path, self._output[1])   # a run in slices
            else:
                from .io import being_written
                pid = being_written(h5_path)
                if pid is not None:
                    raise SimulationError(
                        f"output file {str(h5_path)!r} is being written by another run "
                        f"(process {pid}); give this run another output.name or --output")
                for old in self.previous_outputs(directory):   # no mismatched pair is left
                    try:
                        old.unlink()
                    except OSError:
                        pass
                writer = OutputWriter(h5_path, scene_to_json(sc), self.solver.name,
                                      self.solver.report(), g.x, g.y[g.interior],
                                      fields=sc.output.fields, dt=dt)
                if self.cells is not None:
                    writer.enable_cells([c.kind for c in sc.cells], self.cells.body_offsets())
        bar = None
        if progress:
            from tqdm import tqdm
            bar = tqdm(total=n_steps, unit="step", desc=sc.name, dynamic_ncols=True,
                       mininterval=0.5)
        start_step = self.solver.step_count
        signals = []
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, lambda s, f: signals.append(s))
        own = self._run_callbacks(writer, directory, output, bar, start_step)
        governor = None
        if sc.machine.threads == 0 and self.solver.numba_threads is None:
            from .threads import ThreadGovernor
            governor = ThreadGovernor()
            own.append(Callback(governor, WallTimeInterval(1.0), "threads"))
        user = list(self.callbacks.values())
        t0 = self._leg_t0 = _time.perf_counter()
        for cb in own + user:
            cb._last_wall = t0
        self._stop_reason = None
        try:
            if writer is not None and self.solver.step_count == 0:
                self._write(writer, self.solver.fields())
            done = 0
            while done < n_steps and self._stop_reason is None:
                sc_ = self.solver.step_count
                chunk = n_steps - done
                for cb in own + user:
                    if isinstance(cb.schedule, (IterationInterval, TimeInterval)):
                        k = cb.schedule.period(dt)
                        chunk = min(chunk, k - sc_ % k)
                self.model.step(chunk)
                done += chunk
                last = done == n_steps
                now = _time.perf_counter()
                fired = set()
                guard, frames = own[0], own[1]
                for cb in own + user:
                    # the guard and a frame also at the end; the run's callbacks first
                    if cb.due(self.solver.step_count, dt, now) or (
                            last and (cb is guard or cb is frames)):
                        cb.func(self)
                        cb._last_wall = _time.perf_counter()
                        fired.add(id(cb))
                if self._stop_reason is not None and id(frames) not in fired:
                    frames.func(self)          # the last frame of a run a callback ended
                if signals and done < n_steps:
                    if not output:
                        raise Interrupted(f"interrupted at step {self.solver.step_count}, "
                                          f"t = {self.solver.t:.6g} s (nothing saved)")
                    self._guard()
                    p = self.checkpoint(directory, writer.n_frames if writer is not None else 0)
                    raise Interrupted(
                        f"interrupted at step {self.solver.step_count}, t = {self.solver.t:.6g} s; "
                        f"checkpoint written to {p}; resume with: ibframe run SCENE --restart {p}",
                        checkpoint=p)
            if output and self._checkpointed_step != self.solver.step_count:
                self._guard()     # the end state, so that --restart can extend a finished run
                self.checkpoint(directory, writer.n_frames if writer is not None else 0)
                self._checkpointed_step = self.solver.step_count
        except SimulationError as e:
            if not signals:
                raise
            # Ctrl-C / SIGTERM arrived in the chunk that then failed (a blow-up, a Krylov solve
            # out of iterations): the interrupt wins, or a caller that takes failures as results
            # (a stability trial) would swallow it
            raise Interrupted(f"interrupted at step {self.solver.step_count}, t = "
                              f"{self.solver.t:.6g} s (the step then failed: {e}; nothing "
                              f"saved)") from e
        finally:
            for sig, hd in handlers.items():
                signal.signal(sig, hd)
            if bar is not None:
                bar.update(self.solver.step_count - start_step - bar.n)
                bar.close()
            wall = _time.perf_counter() - t0
            self._leg_t0 = None
            struct_reports = self.structures.reports(self.solver.t) if len(self.structures) else {}
            if writer is not None:
                writer.set_attr("wall_seconds", self._wall_before + wall)   # all legs
                writer.set_attr("structure_reports", json.dumps(struct_reports, default=float))
                self._output = (h5_path, writer.n_frames)
                writer.close()
        steps = self.solver.step_count - start
        self._wall_before += wall
        self._profile_png = None
        for cb in own + user:                  # the run ended: the AtEnd callbacks, once
            if isinstance(cb.schedule, AtEnd):
                cb.func(self)
        err = self.profile_error()
        return RunResult(h5_path=h5_path if output else None, profile_png=self._profile_png,
                         steps=steps,
                         t=self.solver.t, wall_seconds=wall,
                         mlups=self.solver.node_count * steps / max(wall, 1e-12) / 1e6,
                         report=self.solver.report(), profile_error=err,
                         structures=struct_reports, stopped=self._stop_reason,
                         wall_seconds_total=self._wall_before,
                         threads=int(numba.get_num_threads()),
                         thread_changes=tuple(governor.changes) if governor else (),
                         checkpoint=self._last_checkpoint if output else None)

    def _checked_fields(self) -> dict:
        fld = self.solver.fields()
        if not np.all(np.isfinite(fld["velocity"])):
            raise SimulationError(f"step {self.solver.step_count}, t = {self.solver.t:.6g} s: "
                                  "non-finite fluid velocity (the run became unstable)")
        return fld

    def _guard(self) -> None:
        """The model's guard, once per step (frames and checkpoints call it first)."""
        if self._guarded_step != self.solver.step_count:
            self.model.guard()
            self._guarded_step = self.solver.step_count

    def _run_callbacks(self, writer, directory, output: bool, bar, start_step: int):
        """The run's own callbacks, in the order they act at a step: guard, frame (these two
        first: they also act at the end of a run), checkpoints, progress bar; and the profile
        figure at the end."""
        sc = self.scene
        cbs = [Callback(lambda s: s._guard(), IterationInterval(sc.ib.guard_interval), "guard")]
        interval = sc.output.interval if sc.output.interval is not None else sc.time.duration / 10

        def frame(s):
            s._guard()
            fld = s._checked_fields()
            if writer is not None:
                s._write(writer, fld)

        cbs.append(Callback(frame, TimeInterval(interval), "frames"))
        ck = sc.checkpoint
        if output:
            def checkpoint(s):
                if s._checkpointed_step == s.solver.step_count:
                    return                  # both schedules at one step: one checkpoint
                s._guard()
                s.checkpoint(directory, writer.n_frames if writer is not None else 0)
                s._checkpointed_step = s.solver.step_count
                for cb in cbs:              # any checkpoint restarts the wall-time clock
                    if cb.name == "wall_checkpoints":
                        cb._last_wall = _time.perf_counter()
            if ck.interval:
                cbs.append(Callback(checkpoint, TimeInterval(ck.interval), "checkpoints"))
            if ck.wall_interval:
                cbs.append(Callback(checkpoint, WallTimeInterval(ck.wall_interval),
                                    "wall_checkpoints"))
        if bar is not None:
            cbs.append(Callback(lambda s: bar.update(s.solver.step_count - start_step - bar.n),
                                WallTimeInterval(0.1), "progress"))
        if output and sc.output.profile_plot:
            def profile(s):
                from .plots import plot_profile
                y, ux, exact = s.profile()
                s._profile_png = plot_profile(
                    y, ux, exact, s._output_paths(directory)[1],
                    title=f"{sc.name}: t = {s.solver.t:.4g} s ({s.solver.name})",
                    error=s.profile_error(),
                    **({"reference_label": "cell-free analytic",
                        "difference_label": "relative L2 difference from the cell-free "
                                            "analytic profile"} if sc.cells else {}))
            cbs.append(Callback(profile, AtEnd(), "profile"))
        return cbs


def _differences(mine: dict, theirs: dict) -> list[str]:
    """The keys two scene dicts differ in: 'section.key' within tables, else the section."""
    out = []
    for k in sorted(set(mine) | set(theirs)):
        a, b = mine.get(k), theirs.get(k)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            out += [f"{k}.{j}" for j in sorted(set(a) | set(b)) if a.get(j) != b.get(j)]
        else:
            out.append(k)
    return out


def _scene_core(scene_json: str) -> dict:
    """What of a saved scene (JSON) a restart must keep: all but its output, machine and
    checkpoint tables, its duration (a longer one extends the run), its blow-up guards (the
    [ib] table's ``IB_GUARD_KEYS`` and the solver's ``guard_keys``: they stop a run, never change
    it) and the tables of solvers it does not use; defaults filled in for keys added since it
    was written (the solver's ``former_defaults`` for keys whose default changed since)."""
    d = json.loads(scene_json)
    from .registry import get_solver
    try:
        cls = get_solver(d.get("solver"))
        former, guards = cls.former_defaults, cls.guard_keys
    except Exception:        # noqa: BLE001 (an unknown solver: the comparison says so)
        former, guards = {}, ()
    table = d.get(d.get("solver"))
    if isinstance(table, dict):
        for k, v in former.items():
            table.setdefault(k, v)
    try:
        d = json.loads(scene_to_json(scene_from_dict(d)))
    except SceneError:
        pass
    for k in ("output", "machine", "checkpoint"):
        d.pop(k, None)
    d.get("time", {}).pop("duration", None)
    for section, keys in (("ib", IB_GUARD_KEYS), (d.get("solver"), guards)):
        if isinstance(d.get(section), dict):
            for k in keys:
                d[section].pop(k, None)
    for name in available_solvers():
        if name != d.get("solver"):
            d.pop(name, None)
    return d


def build(scene: Scene, structures: "StructureSet | None" = None) -> Simulation:
    """Turn a validated scene into a :class:`Simulation` (checks solver parameters first)."""
    if not isinstance(scene, Scene):
        raise SceneError("build() expects a Scene from ibframe.load_scene")
    return Simulation(scene, structures)
