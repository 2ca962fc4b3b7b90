"""Channel walls built from tethered IB points (for solvers on a fully periodic box).

A wall is a row of markers at spacing ds <= h/2 along the periodic x direction, each tied by a
linear spring to a target point that is fixed (or moves with the wall velocity, for Couette):

    E = sum_k 1/2 kappa ds |X_k - T_k(t)|^2,      F_k = -dE/dX_k = -kappa ds (X_k - T_k(t))

kappa [N/m^3] is the tether stiffness per unit wall length (traction per unit displacement, the
scene's fftns.tether_stiffness). Scaling the per-marker spring constant with the marker spacing ds
(and so with h) keeps the wall's traction for a given displacement -- and hence the slip -- the
same when the grid is refined: the stiffness never needs re-tuning for a new grid. This is the
classical way of building walls in a periodic IB box (Peskin 2002, section 8; Crowl & Fogelson
2010, section 2.4, the alternative to their ghost rows).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from ibframe.structure import Structure


@dataclasses.dataclass(frozen=True)
class TetheredWallParams:
    """y : wall position [m]; length : periodic x extent [m]; spacing : marker spacing ds [m];
    velocity : wall x-velocity [m/s]; stiffness : kappa [N/m^3]."""

    y: float
    length: float
    spacing: float
    velocity: float
    stiffness: float

    def __post_init__(self):
        if not self.stiffness > 0:
            raise ValueError(f"tether stiffness must be > 0, got {self.stiffness}")
        n = self.length / self.spacing
        if abs(n - round(n)) > 1e-6:
            raise ValueError("the wall length must be a whole number of marker spacings")


class TetheredWall(Structure):
    """One wall as a structure (see module docstring). Markers are numbered along +x."""

    def __init__(self, params: TetheredWallParams, name: str = "wall"):
        self.params = params
        self.name = name
        n = int(round(params.length / params.spacing))
        self._x0 = (np.arange(n) + 0.5) * params.spacing
        self._k = params.stiffness * params.spacing  # per-marker spring constant [N/m^2]

    @classmethod
    def from_spec(cls, name: str = "wall", **params) -> "TetheredWall":
        """Build from plain keywords (what a solver's ``wall_markers()`` returns)."""
        return cls(TetheredWallParams(**params), name=name)

    @property
    def n_markers(self) -> int:
        return len(self._x0)

    def initial_positions(self) -> np.ndarray:
        return self.targets(0.0)

    def targets(self, t: float) -> np.ndarray:
        """(N, 2) target points at time t [m] (x wrapped into [0, length))."""
        p = self.params
        T = np.empty((len(self._x0), 2))
        T[:, 0] = np.mod(self._x0 + p.velocity * t, p.length)
        T[:, 1] = p.y
        return T

    def _offset(self, X, t):
        d = X - self.targets(t)
        L = self.params.length
        d[:, 0] -= L * np.round(d[:, 0] / L)  # minimum image along the periodic x
        return d

    def energy(self, X: np.ndarray, t: float) -> float:
        """Spring energy per unit depth [J/m]."""
        d = self._offset(X, t)
        return 0.5 * self._k * float(np.sum(d * d))

    def forces(self, X: np.ndarray, t: float, out: "np.ndarray | None" = None) -> np.ndarray:
        """(N, 2) marker forces [N/m]: -kappa ds (X - T(t)), into ``out`` when given."""
        return np.multiply(self._offset(X, t), -self._k, out=out)

    def report(self, X: np.ndarray, t: float, U: "np.ndarray | None") -> dict:
        """Largest marker displacement from its target [m] and slip velocity [m/s]."""
        d = self._offset(X, t)
        out = {"max_displacement_m": float(np.max(np.hypot(d[:, 0], d[:, 1])))}
        if U is not None:
            slip = U - np.array([self.params.velocity, 0.0])
            out["max_slip_velocity_m_s"] = float(np.max(np.hypot(slip[:, 0], slip[:, 1])))
        return out
