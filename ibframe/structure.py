"""Structures: marker positions plus a force law; a set concatenates all markers into one array.

A structure is anything with

    X : (N, 2) float array of marker positions [m] (the set assigns it a view)
    forces(X, t) -> (N, 2) marker forces [N/m] at time t [s] (force per unit depth; the exact
                 negative gradient of a discrete energy, which may depend on t through moving
                 targets)
    report(X, t, U) -> dict (optional) diagnostics, U the markers' last velocity [m/s]

Concrete membrane and wall models live in the ``structures`` package.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np


class Structure(Protocol):
    name: str

    @property
    def n_markers(self) -> int: ...

    def initial_positions(self) -> np.ndarray:
        """(N, 2) marker positions at t = 0 [m]."""

    def forces(self, X: np.ndarray, t: float, out: "np.ndarray | None" = None) -> np.ndarray:
        """(N, 2) marker forces [N/m] at positions X (N, 2) [m] and time t [s], written into
        ``out`` when given (and returned)."""


class StructureSet:
    """All markers of all structures in one (N, 2) array ``X`` [m], with per-structure slices."""

    def __init__(self, structures=()):
        self.structures = list(structures)
        sizes = [s.n_markers for s in self.structures]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.X = (np.concatenate([s.initial_positions() for s in self.structures])
                  if self.structures else np.zeros((0, 2)))
        self._F = np.zeros_like(self.X)
        self.U = None  #: (N, 2) marker velocities of the last step [m/s], set by the scheme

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
        if not new:
            return
        self.structures += new
        sizes = [s.n_markers for s in self.structures]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.X = np.concatenate([self.X] + [s.initial_positions() for s in new])
        self._F = np.zeros_like(self.X)
        self.U = None

    def reports(self, t: float) -> dict:
        """name -> diagnostics dict, for structures that provide ``report``."""
        out = {}
        for i, s in enumerate(self.structures):
            if hasattr(s, "report"):
                sl = self.slice(i)
                out[getattr(s, "name", f"structure{i}")] = s.report(
                    self.X[sl], t, None if self.U is None else self.U[sl])
        return out
