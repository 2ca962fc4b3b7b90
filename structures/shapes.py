"""Rest shapes of closed membranes, as counter-clockwise polygons of equally spaced markers.

* biconcave red blood cell outline, Crowl & Fogelson 2010 eq. 14-15 (after Sui et al.):
      x = a sin t,   y = (a/2) (0.207 + 2.003 sin^2 t - 1.123 sin^4 t) cos t,
  with a = D/2 so the diameter is D (8 um: area 14.26 um^2, perimeter 19.72 um);
* circle (platelet; Crowl & Fogelson's beads are 2.38 um, default 2 um);
* ellipse (tests).

Markers are placed at equal arc length along the dense parametric curve.
"""
from __future__ import annotations

import functools

import numpy as np


def _resample_closed(x: np.ndarray, y: np.ndarray, n: int) -> np.ndarray:
    """n points at equal arc length along the closed curve through (x, y) (first == last not
    required). Returns (n, 2), counter-clockwise."""
    P = np.stack([x, y], axis=1)
    if np.allclose(P[0], P[-1]):
        P = P[:-1]
    Q = np.vstack([P, P[:1]])
    seg = np.hypot(*np.diff(Q, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    target = np.arange(n) * s[-1] / n
    out = np.stack([np.interp(target, s, Q[:, 0]), np.interp(target, s, Q[:, 1])], axis=1)
    if signed_area(out) < 0:
        out = out[::-1].copy()
    return out


def signed_area(X: np.ndarray) -> float:
    """Shoelace area of the polygon X (N, 2); positive when counter-clockwise."""
    x, y = X[:, 0], X[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def perimeter(X: np.ndarray) -> float:
    return float(np.sum(np.hypot(*(np.roll(X, -1, axis=0) - X).T)))


def biconcave_curve(diameter: float, m: int = 20000):
    """Dense points of Crowl & Fogelson's eq. 14-15 outline with diameter ``diameter`` [m]."""
    a = 0.5 * diameter
    t = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    s = np.sin(t)
    return a * s, 0.5 * a * (0.207 + 2.003 * s ** 2 - 1.123 * s ** 4) * np.cos(t)


def ellipse_curve(a: float, b: float, m: int = 20000):
    t = np.linspace(0.0, 2 * np.pi, m, endpoint=False)
    return a * np.cos(t), b * np.sin(t)


def _n_markers(x, y, spacing: float) -> int:
    P = np.stack([x, y], axis=1)
    length = perimeter(P)
    return max(8, int(np.ceil(length / spacing)))


def rest_shape(kind: str, spacing: float, diameter: float | None = None,
               axes: tuple[float, float] | None = None) -> np.ndarray:
    """Markers (N, 2) [m] of a rest shape centred at the origin, spacing <= ``spacing``.

    kind : 'rbc' (biconcave, diameter default 8 um), 'circle' (diameter default 2 um),
    'ellipse' (semi-axes ``axes``). A fresh copy of a result computed once per set of arguments
    (a scene's cells mostly share one outline).
    """
    key_axes = None if axes is None else tuple(axes)
    return _rest_shape(kind, float(spacing), diameter, key_axes).copy()


@functools.lru_cache(maxsize=64)
def _rest_shape(kind, spacing, diameter, axes) -> np.ndarray:
    if kind == "rbc":
        x, y = biconcave_curve(diameter or 8e-6)
    elif kind == "circle":
        r = 0.5 * (diameter or 2e-6)
        x, y = ellipse_curve(r, r)
    elif kind == "ellipse":
        if axes is None:
            raise ValueError("an ellipse needs its semi-axes")
        x, y = ellipse_curve(*axes)
    else:
        raise ValueError(f"unknown shape {kind!r}")
    return _resample_closed(x, y, _n_markers(x, y, spacing))


def place(X0: np.ndarray, center, angle_rad: float) -> np.ndarray:
    """Rotate the rest shape X0 (N, 2) by angle (counter-clockwise) and move it to center."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    R = np.array([[c, -s], [s, c]])
    return X0 @ R.T + np.asarray(center, dtype=float)


def self_intersects(X: np.ndarray) -> bool:
    """Whether the closed polygon X (N, 2) crosses itself (O(N^2) segment test)."""
    n = len(X)
    A = X
    B = np.roll(X, -1, axis=0)

    def orient(p, q, r):
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    for i in range(n):
        j = np.arange(i + 2, n)
        if i == 0:
            j = j[j != n - 1]
        if len(j) == 0:
            continue
        o1 = orient(A[i], B[i], A[j])
        o2 = orient(A[i], B[i], B[j])
        o3 = orient(A[j], B[j], A[i])
        o4 = orient(A[j], B[j], B[i])
        if np.any((o1 * o2 < 0) & (o3 * o4 < 0)):
            return True
    return False
