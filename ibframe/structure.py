"""Structures: marker positions plus a force law; a set concatenates all markers into one array.

A structure (:class:`Structure`) is a group of IB bodies (cells, walls) whose markers sit in one
``(N, 2)`` block of the set's array ``X`` [m]. It must give its markers' initial positions and
forces (per unit depth, the exact negative gradient of a discrete energy, which may depend on t
through moving targets); everything else has a default here that a structure overrides when it
has something to say: body labels (errors name a body), a blow-up guard, per-body diagnostics
for the output file, a stable-dt estimate of the explicit IB step, and an end-of-run report.

Concrete membrane and wall models live in the ``structures`` package.
"""
from __future__ import annotations

import numpy as np


class Structure:
    """The structure contract (subclass it; :meth:`n_markers`, :meth:`initial_positions` and
    :meth:`forces` are required).

    Attributes
    ----------
    name : str     short name (diagnostics, error messages).
    """

    name: str = "structure"

    @property
    def n_markers(self) -> int:
        raise NotImplementedError

    def initial_positions(self) -> np.ndarray:
        """(N, 2) marker positions at t = 0 [m]."""
        raise NotImplementedError

    def forces(self, X: np.ndarray, t: float, out: "np.ndarray | None" = None) -> np.ndarray:
        """(N, 2) marker forces [N/m] at positions X (N, 2) [m] and time t [s], written into
        ``out`` when given (and returned)."""
        raise NotImplementedError

    # -- optional, with defaults ------------------------------------------------------------
    def body_offsets(self) -> np.ndarray:
        """(n_bodies + 1,) marker offsets of the bodies inside this structure (one body by
        default)."""
        return np.array([0, self.n_markers], dtype=np.int64)

    def body_label(self, i: int) -> str:
        """How errors name body i (e.g. 'cells[3] (rbc)')."""
        return self.name

    def guard(self, X: np.ndarray) -> "str | None":
        """A cheap blow-up check at positions X: None, or one line naming the body and what is
        wrong (non-finite markers are checked by the set, before this)."""
        return None

    def diagnostics(self, X: np.ndarray) -> "dict[str, np.ndarray]":
        """Per-body arrays worth saving with every output frame (name -> (n_bodies, ...))."""
        return {}

    def warnings(self) -> "list[str]":
        """One-line warnings about the set-up (e.g. markers too far apart to hold the fluid)."""
        return []

    def wall_push(self, X: np.ndarray) -> "tuple[float, int, float] | None":
        """(the largest traction [Pa] a contact force of the walls puts on the fluid at the
        positions X (N, 2) [m], the body it acts on, that marker's distance from its wall [m]),
        or None if the structure has no such force or no marker within its reach."""
        return None

    def stable_dt(self, scale: float) -> "tuple[float, int] | None":
        """(estimated largest stable dt [s] of an explicit IB step, the body that sets it), given
        the fluid solver's ``scale = c sqrt(rho h^3)`` [s sqrt(N/m)] (c from
        :meth:`ibframe.fluid.FluidSolver.membrane_dt_coefficient`: dt_max = c sqrt(rho h^3 / E)
        with E the body's stiffest mode's stiffness [N/m]); None if the structure sets no limit."""
        return None

    def report(self, X: np.ndarray, t: float, U: "np.ndarray | None") -> dict:
        """Diagnostics at the end of a run (JSON-ready); U the markers' last velocity [m/s]."""
        return {}


class StructureSet:
    """All markers of all structures in one (N, 2) array ``X`` [m], with per-structure slices."""

    def __init__(self, structures=()):
        self.structures = []
        self.offsets = np.zeros(1, dtype=int)
        self.X = np.zeros((0, 2))
        self._F = np.zeros_like(self.X)
        self.U = None  #: (N, 2) marker velocities of the last step [m/s], set by the scheme
        self.add(structures)

    def __len__(self) -> int:
        return len(self.structures)

    @property
    def n_markers(self) -> int:
        return int(self.offsets[-1])

    def slice(self, i: int) -> slice:
        return slice(self.offsets[i], self.offsets[i + 1])

    def forces(self, X: np.ndarray, t: float) -> np.ndarray:
        """(N, 2) forces of all structures at positions X [m] and time t [s], in N/m (a buffer
        reused by the next call; each structure writes its own rows of it)."""
        for i, s in enumerate(self.structures):
            sl = self.slice(i)
            s.forces(X[sl], t, out=self._F[sl])
        return self._F

    def add(self, structures) -> None:
        """Append structures (their markers go after the existing ones)."""
        new = list(structures)
        for s in new:
            if not isinstance(s, Structure):
                raise TypeError(f"{type(s).__name__}: a structure must subclass "
                                "ibframe.structure.Structure (the contract's defaults live there)")
        if not new:
            return
        self.structures += new
        sizes = [s.n_markers for s in self.structures]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.X = np.concatenate([self.X] + [s.initial_positions() for s in new])
        self._F = np.zeros_like(self.X)
        self.U = None

    def owner(self, k: int) -> str:
        """The label of the body that owns marker k (e.g. 'cells[3] (rbc)', 'bottom_wall')."""
        for i, s in enumerate(self.structures):
            sl = self.slice(i)
            if sl.start <= k < sl.stop:
                j = int(np.searchsorted(s.body_offsets(), k - sl.start, side="right") - 1)
                return s.body_label(j)
        return f"marker {k}"

    def guard(self) -> "str | None":
        """None, or one line naming the first body that is blowing up: non-finite markers, then
        each structure's own guard."""
        if self.n_markers == 0:
            return None
        bad = ~np.all(np.isfinite(self.X), axis=1)
        if np.any(bad):
            return (f"{self.owner(int(np.flatnonzero(bad)[0]))}: non-finite marker position (the "
                    "IB step became unstable)")
        for i, s in enumerate(self.structures):
            msg = s.guard(self.X[self.slice(i)])
            if msg is not None:
                return msg
        return None

    def stable_dt(self, scale: float) -> "tuple[float, str] | None":
        """(smallest estimated stable dt [s] over the structures, the label of the body that
        sets it), or None (see :meth:`Structure.stable_dt`)."""
        best = None
        for s in self.structures:
            lim = s.stable_dt(scale)
            if lim is not None and (best is None or lim[0] < best[0]):
                best = (lim[0], s.body_label(lim[1]))
        return best

    def reports(self, t: float) -> dict:
        """name -> end-of-run diagnostics, for structures that report any."""
        out = {}
        for i, s in enumerate(self.structures):
            sl = self.slice(i)
            r = s.report(self.X[sl], t, None if self.U is None else self.U[sl])
            if r:
                out[s.name if s.name != "structure" else f"structure{i}"] = r
        return out
