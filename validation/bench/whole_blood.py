"""``ibframe bench whole-blood``: time to science of the seed's whole-blood channel (Crowl &
Fogelson 2010, section 4.2: 50 x 100 um, 1100 1/s, red cells packed to the hematocrit, 12
platelets of 2.38 um) for each solver, grid and red-cell stiffness preset, in one run.

For each combination (the LBM's also in each storage precision asked for): the dt a run would
use and why (0.7 of the stiffest membrane's explicit-IB limit c sqrt(rho h^3 / E), capped by
the LBM at the seed's tau or the FFT solver's Courant number at the centreline speed: ``validation.cases._cell_motion.capped_dt``), the seconds per step
(median over blocks, after a warm-up), and so the simulated milliseconds per wall-clock hour;
beside them where else a run's time goes: the packing and build (once), a guard (every
``ib.guard_interval`` steps), an output frame (every ``output.interval``; velocity and markers)
and a checkpoint, each timed alone and given as a fraction of the steps they accompany.

``--schemes`` adds IB time schemes: the ``implicit`` one (the FFT solver in Stokes mode, the LBM
in float64) runs at each of ``--implicit-dts`` instead of the explicit rule, and its rows add the GMRES iterations of
the last step, the operator applications per step and the preconditioner's assembly time (in
the steps' time), so one run sets the two schemes' simulated ms per wall hour side by side. A row whose scene is
refused at its dt (the LBM's Mach bound) or whose run stops (a blow-up, GMRES out of
iterations) keeps the error and no timing; the others go on.
"""
from __future__ import annotations

import statistics
import tempfile
import time
import warnings

from ..base import Benchmark, Choices, Integer, LoadRecord, OptionError, Real, Reals, \
    SchemeNames, SolverNames, Threads, Integers, options
from ..cases import _cell_motion as cm
from ..cases._common import DENSITY, VISCOSITY

#: the seed's wall shear rate [1/s], channel [m] and output interval we count frames at [s]
WALL_SHEAR_RATE = 1100.0
WIDTH, LENGTH = 50e-6, 100e-6
FRAME_INTERVAL = 5e-4


@options
class Options:
    solvers: SolverNames() = ("lbm", "fftns")
    """Fluid solvers, e.g. lbm,fftns (the default)."""
    resolutions: Integers(ge=20, example="350,150,100") = (350, 150, 100)
    """Grid nodes across the 50 um channel, e.g. 350,150,100 (the default: the seed's
    h = 1/7 um, h = 1/3 um, and the quick preset's h = 0.5 um)."""
    presets: Choices("seed", "reduced") = ("seed", "reduced")
    """Red-cell stiffness presets, e.g. seed,reduced (the default)."""
    precisions: Choices("float64", "float32") = ("float64",)
    """The LBM's storage precisions (``lbm.precision``, also that of its IB force and velocity
    grids), e.g. float64,float32; the FFT solver runs float64 only. Default float64."""
    hematocrit: Real(ge=0, lt=0.6) = 0.4
    """Red-cell area fraction. Default 0.4."""
    steps: Integer(ge=1) = 20
    """Steps per timed block. Default 20."""
    blocks: Integer(ge=1) = 3
    """Timed blocks (the median is reported). Default 3."""
    threads: Threads() = 0
    """Threads (0: automatic). Default 0."""
    schemes: SchemeNames() = ("explicit",)
    """IB time schemes, e.g. explicit,implicit. The explicit ones run at the dt rule above; a
    scheme that needs a fluid step linear in the force (implicit) runs at each of
    --implicit-dts, on the FFT solver in Stokes mode and on the LBM in float64. Default
    explicit."""
    implicit_dts: Reals(gt=0, unit="s", example="2e-8,1e-7") = (2e-8, 1e-7)
    """The implicit scheme's time steps [s], e.g. 2e-8,1e-7 (the default: the seed's dt and
    5x it)."""
    krylov_tolerance: Real(gt=0, lt=1) = 1e-8
    """The implicit scheme's GMRES relative tolerance (``ib.krylov_tolerance``), in (0, 1).
    Default 1e-8 (the scenes' default)."""


def _linear_precisions(solver: str, o: Options) -> tuple:
    """The storage precisions in which ``solver`` runs an implicit scheme: the FFT solver's
    float64; the LBM's float64, if asked (it linearises its step; float32 is refused)."""
    if solver == "fftns":
        return ("float64",)
    return tuple(p for p in o.precisions if p == "float64")


def check(o: Options) -> None:
    """Refuse, before any work, an implicit scheme with no solver to run it."""
    from ibframe.stepping import needs_linear_fluid
    linear = [s for s in o.schemes if needs_linear_fluid(s)]
    if linear and not any(_linear_precisions(s, o) for s in o.solvers):
        raise OptionError(f"--schemes {','.join(linear)} needs a fluid step linear in the force:"
                          f" add fftns to --solvers, or float64 to --precisions for the LBM "
                          f"(got --solvers {','.join(o.solvers)} --precisions "
                          f"{','.join(o.precisions)})")


def scene(solver: str, n: int, preset: str, hematocrit: float, dt: float, threads: int,
          precision: str = "float64", scheme: str = "explicit",
          krylov_tolerance: "float | None" = None) -> dict:
    from ..cases._common import stokes_if_needed
    h = WIDTH / n
    extra = {"lbm": {"precision": precision}} if solver == "lbm" else {}
    return stokes_if_needed({**extra, "name": "bench_whole_blood", "solver": solver, "seed": 1,
            "domain": {"length": f"{round(LENGTH / h) * h!r} m", "width": f"{WIDTH!r} m",
                       "h": f"{h!r} m"},
            "fluid": {"viscosity": VISCOSITY, "density": DENSITY},
            "flow": {"drive": "wall_shear_rate", "wall_shear_rate": f"{WALL_SHEAR_RATE!r} 1/s",
                     "initial": "developed"},
            "time": {"dt": f"{dt!r} s", "duration": "1 s"},
            "packing": {"hematocrit": hematocrit, "platelets": 12,
                        "platelet_diameter": "2.38 um", "preset": preset,
                        "gap": f"{h!r} m", "arrangement": "structured"},
            "output": {"profile_plot": False, "interval": f"{FRAME_INTERVAL!r} s"},
            "machine": {"threads": int(threads)},
            "ib": {"scheme": scheme, **({"krylov_tolerance": krylov_tolerance}
                                        if krylov_tolerance is not None else {})}},
        solver, scheme)


def _median(fn, k: int, blocks: int) -> float:
    out = []
    for _ in range(blocks):
        t0 = time.perf_counter()
        for _ in range(k):
            fn()
        out.append((time.perf_counter() - t0) / k)
    return statistics.median(out)


def one(solver: str, n: int, preset: str, hematocrit: float, steps: int, blocks: int,
        threads: int, precision: str = "float64", scheme: str = "explicit",
        dt: "float | None" = None, krylov_tolerance: "float | None" = None) -> dict:
    """One combination (module docstring); ``dt`` [s] given (the implicit scheme's) or None (the
    explicit rule)."""
    from ibframe.errors import IbframeWarning
    from ibframe.scene import load_scene, scene_to_dict
    from ibframe.simulation import build
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        probe = build(load_scene(scene(solver, n, preset, hematocrit, 1e-9, threads,
                                       precision, scheme, krylov_tolerance)))
    pack_build = time.perf_counter() - t0
    raw = scene_to_dict(probe.scene)             # the packed cells, reused
    h = WIDTH / n
    if dt is None:
        dt, why = cm.capped_dt(raw, solver, h, wall_speed=WALL_SHEAR_RATE * WIDTH / 4)
    else:
        from ibframe.scene import IMPLICIT_ONLY_KEYS
        explicit = dict(raw, ib={**{k: v for k, v in raw.get("ib", {}).items()
                                    if k not in IMPLICIT_ONLY_KEYS}, "scheme": "explicit"})
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IbframeWarning)
            lim = build(load_scene(explicit)).membrane_dt_limit()[0]
        why = (f"given (--implicit-dts): {dt / lim:.3g}x the explicit step's membrane limit "
               f"(estimate)")
    raw["time"]["dt"] = f"{dt!r} s"
    from ibframe.errors import SceneError, SimulationError

    def failed(precision, error, steps_done, **more):
        """The row of a run refused or stopped: its error kept, no timing."""
        return {"solver": solver, "scheme": scheme, "precision": precision, "n_across": n,
                "h_m": h, "preset": preset, **more, "dt_s": dt, "dt_rule": why,
                "error": str(error), "steps_done": steps_done, "seconds_per_step": None,
                "simulated_ms_per_wall_hour": None}

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", IbframeWarning)
        try:
            sim = build(load_scene(raw))
        except SceneError as e:                  # a given dt the solver refuses (LBM: Mach)
            return failed(str(probe.solver.dtype), e, 0)
    m, S = sim.model, sim.solver
    try:
        m.step(3)                                # warm-up (compilation, caches)
        per_step = _median(lambda: m.step(steps), 1, blocks) / steps
    except SimulationError as e:                 # a dt the scheme cannot take: a result too
        return failed(str(S.dtype), e, int(S.step_count),
                      markers=int(sim.structures.n_markers))
    guard = _median(sim.model.guard, 3, blocks)
    with tempfile.TemporaryDirectory() as d:
        from ibframe.io import OutputWriter
        from ibframe.scene import scene_to_json
        g, sc = S.ib_grid, sim.scene
        w = OutputWriter(f"{d}/f.h5", scene_to_json(sc), S.name, S.report(), g.x,
                         g.y[g.interior], fields=sc.output.fields, dt=dt)
        w.enable_cells([c.kind for c in sc.cells], sim.cells.body_offsets())
        fld = S.fields()
        frame = _median(lambda: sim._write(w, fld), 2, blocks)
        w.close()
        ck = _median(lambda: sim.checkpoint(d), 1, 1)
    steps_per_frame = FRAME_INTERVAL / dt
    gi = sim.scene.ib.guard_interval
    extra = ({"gmres_iterations_last_step": sim.scheme.last_iterations,
              "applications_per_step": sim.scheme.applications / max(1, S.step_count),
              "preconditioner_seconds": sim.scheme.setup_seconds}
             if hasattr(sim.scheme, "applications") else {})
    return {"solver": solver, "scheme": scheme, **extra, "precision": str(S.dtype),
            "n_across": n, "h_m": h, "preset": preset,
            "red_cells": sum(c.kind == "rbc" for c in sim.scene.cells),
            "platelets": sum(c.kind == "platelet" for c in sim.scene.cells),
            "markers": int(sim.structures.n_markers), "dt_s": dt, "dt_rule": why,
            "lbm_tau": S.report().get("tau"), "seconds_per_step": per_step,
            "simulated_ms_per_wall_hour": dt * 1e3 * 3600.0 / per_step,
            "wall_hours_for_400_ms": 0.4 / dt * per_step / 3600.0,
            "pack_and_build_seconds": pack_build,
            "guard_seconds": guard, "guard_fraction": guard / (gi * per_step),
            "frame_seconds": frame, "frame_fraction": frame / (steps_per_frame * per_step),
            "checkpoint_seconds": ck}


def run(o: Options) -> dict:
    """``ibframe bench whole-blood`` (module docstring): every combination, in one run."""
    from ibframe.threads import auto_threads
    used = auto_threads(int(o.threads))
    record = LoadRecord()
    record.start()
    from ibframe.stepping import needs_linear_fluid
    runs = []
    for sch in o.schemes:
        linear = needs_linear_fluid(sch)
        for s in o.solvers:
            precisions = (_linear_precisions(s, o) if linear
                          else o.precisions if s == "lbm" else ("float64",))
            for n in o.resolutions:
                for p in o.presets:
                    for f in precisions:
                        for dt in (o.implicit_dts if linear else (None,)):
                            runs.append((s, n, p, f, sch, dt))
    rows = [one(s, n, p, o.hematocrit, o.steps, o.blocks, used, f, sch, dt,
                o.krylov_tolerance if needs_linear_fluid(sch) else None)
            for s, n, p, f, sch, dt in runs]
    record.stop()
    return {"case": "whole-blood", "hematocrit": o.hematocrit, "threads": used,
            "frame_interval_s": FRAME_INTERVAL, "rows": rows, **record.fields()}


BENCHMARK = Benchmark("whole-blood", "time to science of the seed's whole-blood channel: dt, "
                      "seconds per step and simulated ms per wall hour for each solver, grid and "
                      "stiffness preset, with packing, guards, frames and checkpoints",
                      Options, run, check)
