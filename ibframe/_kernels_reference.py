"""Plain-numpy references of the IB kernels, and one-call forms of the compiled ones, for tests.

The references evaluate Crowl & Fogelson 2010, eq. (8) (spreading) and eq. (9) (interpolation)
directly: every marker's outer-product stencil from :meth:`ibframe.delta.DeltaKernel.phi`, the
kernel's formula node by node, accumulated with numpy; no row parts, no vector paths, no fast
weight formulas, no fast-math. The one-call forms (:func:`spread`, :func:`interpolate`) run the
compiled stencil and operator of :mod:`ibframe._kernels` back to back, with the same arguments as
the references, so that a test compares the two by swapping the function.

Shared arguments: X : (N, 2) float64 marker positions [m]; F : (N, 2) float64 marker forces [N/m]
(per unit depth); grid arrays ``out`` (force density [N/m^3]) and ``u`` (velocity [m/s]) are
(2, ny, nx), node (j, i) at (x0 + i h, y0 + j h); h [m]; kernel : a
:class:`~ibframe.delta.DeltaKernel`; periodic_y : bool (x is always periodic).
"""

from __future__ import annotations

import numba
import numpy as np

from . import _kernels
from .delta import DeltaKernel

__all__ = [
    "stencil_of",
    "spread",
    "interpolate",
    "stencil_first",
    "support_rows_ok",
    "spread_reference",
    "interpolate_reference",
]


# ---------------------------------------------------------------------------
# one-call forms of the compiled kernels
# ---------------------------------------------------------------------------


def stencil_of(X, h, x0, y0, kernel: DeltaKernel, periodic_y, grid):
    """Fresh stencils (W, I) of X on the grid of the (2, ny, nx) array ``grid``, and the index of
    the first rejected marker (-1 if none): ``(W, I, bad)``."""
    W, I = _kernels.stencil_buffers(X.shape[0], kernel.support)
    bad = _kernels.stencil_kernel(kernel)(X, h, x0, y0, periodic_y, grid.shape[2], grid.shape[1],
                                          W, I)
    return W, I, bad


def spread(X, F, out, h, x0, y0, kernel: DeltaKernel, periodic_y):
    """Add the force density of the marker forces to ``out`` (C-contiguous float64 or float32):
    ``out[c, j, i] += F[k, c] phi(rx) phi(ry) / h^2``. Markers the stencil rejects (non-finite,
    or with walls a stencil leaving [0, ny)) contribute nothing."""
    W, I, _ = stencil_of(X, h, x0, y0, kernel, periodic_y, out)
    _kernels.spread_stencil(W, I, F, out, 1.0 / (h * h), kernel.support, True,
                            numba.get_num_threads())


def interpolate(u, X, h, x0, y0, kernel: DeltaKernel, periodic_y, out):
    """Velocity at the markers, ``out[k, c] = sum u[c, j, i] phi(rx) phi(ry)``; u C-contiguous
    float64 or float32, out (N, 2) float64 [m/s], overwritten (0 for rejected markers)."""
    W, I, _ = stencil_of(X, h, x0, y0, kernel, periodic_y, u)
    _kernels.interpolate_stencil(W, I, u, kernel.support, out)


# ---------------------------------------------------------------------------
# numpy references
# ---------------------------------------------------------------------------


def stencil_first(s: np.ndarray, support: int) -> np.ndarray:
    """First stencil index ``floor(s - support/2) + 1`` for index coordinates ``s`` (int64)."""
    return np.floor(np.asarray(s, dtype=np.float64) - 0.5 * support).astype(np.int64) + 1


def support_rows_ok(X: np.ndarray, h: float, y0: float, ny: int, support: int) -> bool:
    """True iff every marker's stencil rows ``first .. first+support-1`` lie in [0, ny) (the
    condition, with walls, for a marker to be accepted). NaN or infinite y give False; an empty
    marker set gives True."""
    X = np.asarray(X, dtype=np.float64)
    if X.shape[0] == 0:
        return True
    sy = (X[:, 1] - y0) / h
    if not np.all(np.isfinite(sy)):
        return False
    first = np.floor(sy - 0.5 * support) + 1.0
    return bool(np.all(first >= 0.0) and np.all(first + (support - 1) <= ny - 1))


def _reference_stencils(X, h, x0, y0, kernel, nx, ny, periodic_y):
    """Wrapped rows jj (N, S, 1), columns ii (N, 1, S) and weights phi(ry) phi(rx) (N, S, S) of
    every marker; ValueError naming the first marker whose rows leave [0, ny) with walls."""
    S = kernel.support
    a = np.arange(S)
    sx = (X[:, 0] - x0) / h
    sy = (X[:, 1] - y0) / h
    ii = stencil_first(sx, S)[:, None] + a
    jj = stencil_first(sy, S)[:, None] + a
    wx = kernel.phi(sx[:, None] - ii)
    wy = kernel.phi(sy[:, None] - jj)
    if periodic_y:
        jj = jj % ny
    else:
        bad = np.flatnonzero((jj.min(axis=1) < 0) | (jj.max(axis=1) >= ny))
        if bad.size:
            k = bad[0]
            raise ValueError(f"marker {k}: stencil rows {jj[k].min()}..{jj[k].max()} outside "
                             f"[0, {ny})")
    return jj[:, :, None], (ii % nx)[:, None, :], wy[:, :, None] * wx[:, None, :]


def spread_reference(X, F, out, h, x0, y0, kernel: DeltaKernel, periodic_y):
    """Plain-numpy reference of :func:`spread` (ValueError for a marker leaving the walls)."""
    ny, nx = out.shape[1], out.shape[2]
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.float64)
    jj, ii, w = _reference_stencils(X, h, x0, y0, kernel, nx, ny, periodic_y)
    jj, ii = np.broadcast_arrays(jj, ii)
    acc = np.zeros(out.shape, dtype=np.float64)
    for c in range(2):
        # np.add.at accumulates repeated nodes (overlapping stencils, tiny periodic grids)
        np.add.at(acc[c], (jj, ii), F[:, c, None, None] * (w / h**2))
    out += acc.astype(out.dtype)


def interpolate_reference(u, X, h, x0, y0, kernel: DeltaKernel, periodic_y, out):
    """Plain-numpy reference of :func:`interpolate` (ValueError for a marker leaving the
    walls)."""
    ny, nx = u.shape[1], u.shape[2]
    X = np.asarray(X, dtype=np.float64)
    jj, ii, w = _reference_stencils(X, h, x0, y0, kernel, nx, ny, periodic_y)
    for c in range(2):
        out[:, c] = np.sum(u[c][jj, ii].astype(np.float64) * w, axis=(1, 2))


def spread_staggered_reference(X, F, out, h, x0, y0, kernel: DeltaKernel):
    """Plain-numpy reference of :func:`ibframe._kernels.spread_stencil_staggered` on a periodic
    grid of centres (x0, y0): component 0 spread on the x-faces (x0 - h/2, y0), component 1 on
    the y-faces (x0, y0 - h/2), each added into ``out``."""
    for c, (ox, oy) in enumerate(((x0 - 0.5 * h, y0), (x0, y0 - 0.5 * h))):
        acc = np.zeros_like(out)
        spread_reference(X, F, acc, h, ox, oy, kernel, True)
        out[c] += acc[c]


def interpolate_staggered_reference(u, X, h, x0, y0, kernel: DeltaKernel, out):
    """Plain-numpy reference of :func:`ibframe._kernels.interpolate_stencil_staggered`: U_x from
    u[0] on the x-faces, U_y from u[1] on the y-faces (periodic)."""
    tmp = np.empty_like(out)
    for c, (ox, oy) in enumerate(((x0 - 0.5 * h, y0), (x0, y0 - 0.5 * h))):
        interpolate_reference(u, X, h, ox, oy, kernel, True, tmp)
        out[:, c] = tmp[:, c]
