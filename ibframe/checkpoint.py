"""Checkpoints: the complete state of a run in one HDF5 file, written atomically.

Layout: attrs ``scene`` (JSON), ``step``, ``t`` [s], ``frames`` (output frames written so far),
``wall_seconds`` (wall time of the run's legs up to this state),
``ibframe_version``, ``git_revision``, ``rng_state`` (JSON of the run's numpy bit-generator
state); group /solver (the solver's :meth:`state`, arrays and
scalars as attrs) and /structures (``X`` marker positions [m], ``U`` last marker velocities).
A checkpoint is written to ``NAME.tmp``, flushed and fsync'ed, then renamed, so a crash leaves
either the old or the new file, never half of one; the last ``keep`` are kept.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import h5py
import numpy as np

from .errors import SceneError, SimulationError


def save_checkpoint(path, scene_json: str, model, frames: int, wall_seconds: float = 0.0) -> Path:
    """Write ``model.state()`` (:class:`ibframe.model.Model`) and the scene to ``path``
    atomically; ``frames`` : output frames written so far; ``wall_seconds`` : wall time the
    run has taken to reach this state, all its legs together [s]."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    state = model.state()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with h5py.File(tmp, "w") as f:
            from .io import git_revision, package_version
            f.attrs.update({"scene": scene_json, "step": model.step_count, "t": model.t,
                            "frames": frames, "solver": model.solver.name,
                            "wall_seconds": float(wall_seconds),
                            "ibframe_version": package_version(), "git_revision": git_revision()})
            if state["rng_state"] is not None:
                f.attrs["rng_state"] = json.dumps(state["rng_state"])
            g = f.create_group("solver")
            for k, v in state["solver"].items():
                if isinstance(v, np.ndarray):
                    g.create_dataset(k, data=v)
                else:
                    g.attrs[k] = v
            s = f.create_group("structures")
            s.create_dataset("X", data=state["X"])
            if state["U"] is not None:
                s.create_dataset("U", data=state["U"])
            f.flush()
            os.fsync(f.id.get_vfd_handle())
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink()
        except OSError:
            pass
        raise SimulationError(f"checkpoint {str(path)!r}: cannot be written ({exc}); the previous "
                              "checkpoints are kept") from None
    return path


def load_checkpoint(path) -> dict:
    """Read a checkpoint into {'scene', 'step', 't', 'frames', 'solver' (its name),
    'wall_seconds', 'solver_state', 'X', 'U', 'rng_state'} (the last four: what :meth:`Model.load_state` takes,
    with 'solver_state' as its 'solver')."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"--restart {str(path)!r}: "
                         + ("is a folder" if path.is_dir() else "no such file")
                         + " (a checkpoint is a file <name>_step<N>.ckpt.h5 beside the output)")
    try:
        with h5py.File(path, "r", swmr=True) as f:
            if "frames" in f and "solver" not in f:
                raise SceneError(f"--restart {str(path)!r}: is a run's output file, not a "
                                 "checkpoint (checkpoints are <name>_step<N>.ckpt.h5 beside it)")
            st = {k: f["solver"][k][...] for k in f["solver"]}
            st.update({k: v.item() if hasattr(v, "item") else v
                       for k, v in f["solver"].attrs.items()})
            out = {k: f.attrs[k] for k in ("scene", "step", "t", "frames", "solver")}
            out["solver_state"] = st
            out["X"] = f["structures/X"][...]
            out["U"] = f["structures/U"][...] if "U" in f["structures"] else None
            out["wall_seconds"] = float(f.attrs.get("wall_seconds", 0.0))
            rs = f.attrs.get("rng_state")
            out["rng_state"] = None if rs is None else json.loads(rs)
    except (OSError, KeyError) as exc:
        raise SceneError(f"--restart {str(path)!r}: not a readable ibframe checkpoint ({exc})") from None
    out["step"] = int(out["step"])
    out["frames"] = int(out["frames"])
    return out


def prune(directory: Path, stem: str, keep: int) -> None:
    """Delete all but the newest ``keep`` checkpoints ``stem_step*.ckpt.h5`` in directory."""
    files = sorted(Path(directory).glob(f"{stem}_step*.ckpt.h5"))
    for p in files[:-keep] if keep > 0 else []:
        try:
            p.unlink()
        except OSError:
            pass
