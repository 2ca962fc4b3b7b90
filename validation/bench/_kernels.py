"""Memory-traffic probes of the IB step (``ibframe bench coupled``).

The same 4-wide vector row updates and gathers as :func:`ibframe._kernels.spread_stencil` and
:func:`ibframe._kernels.interpolate_stencil`, at the same stencils, but without weights, stencil
or race protection: the floor under the two operators that no change of weights or partition can
go below (``floor_seconds`` of the benchmark); and a streaming probe of the per-marker arrays
that the forces and the stencils must read and write (``floor_all_seconds``). For timing, not
for simulation.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from ibframe._kernels import zero_rows
from ibframe._vec4 import axpy4x4, dot4x4

__all__ = ["probe_scatter4", "probe_gather4", "probe_clear", "probe_stream_forces",
           "probe_stream_stencil", "fast_offsets"]


@njit(parallel=True, cache=True, fastmath=False)
def probe_scatter4(P, F, out, nparts):
    """Floor probe of the 4-point spread (eq. 8): for every marker with P[k] >= 0 the same 2 x 4
    row updates of 4 adjacent nodes as :func:`spread_stencil`, at the node offset P[k] = first
    row * nx + first column of its stencil, but with every weight 1/4 (no weights loaded, no
    stencil, no row parts):

        out[c, j0 + b, i0 + a] += F[k, c] / 16,   a, b in 0..3.

    ``nparts`` contiguous parts of the marker range run concurrently *without* protection
    against races, so the sum is exact only for nparts == 1 (the test); for timing only. out :
    (2, ny, nx) float64 or float32, added to; F : (N, 2) float64."""
    n = P.shape[0]
    ny = out.shape[1]
    nx = out.shape[2]
    for t in prange(nparts):
        for k in range(t * n // nparts, (t + 1) * n // nparts):
            p = P[k]
            if p >= 0:
                axpy4x4(out, p, p + ny * nx, nx, F[k, 0], F[k, 1], 0.25, 0.25, 0.25, 0.25,
                         0.25, 0.25, 0.25, 0.25)


@njit(parallel=True, cache=True, fastmath=False)
def probe_gather4(P, u, out):
    """Floor probe of the 4-point interpolation (eq. 9): out[k, c] = sum of u[c] over marker k's
    4 x 4 stencil nodes / 16 (P as in :func:`probe_scatter4`; 0 where P[k] < 0), i.e. the loads
    of :func:`interpolate_stencil` without the weights."""
    ny = u.shape[1]
    nx = u.shape[2]
    for k in prange(P.shape[0]):
        p = P[k]
        if p >= 0:
            out[k, 0] = dot4x4(u, p, nx, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25)
            out[k, 1] = dot4x4(u, p + ny * nx, nx, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25, 0.25,
                                0.25)
        else:
            out[k, 0] = 0.0
            out[k, 1] = 0.0


@njit(parallel=True, cache=True, fastmath=False)
def probe_clear(out):
    """out[...] = 0 in parallel over rows (the clearing the spread fuses into its row parts)."""
    for j in prange(out.shape[1]):
        zero_rows(out, j, j + 1)


@njit(parallel=True, cache=True, fastmath=False)
def probe_stream_forces(X, a0, a1, a2, F):
    """Floor probe of the membrane forces' traffic: read X (N, 2) and three per-marker
    constants (the forces read 1 / L0^2, theta0 and ell), write F (N, 2):
    ``F[k, :] = X[k, 0] + X[k, 1] + a0[k] + a1[k] + a2[k]``. Parallel over markers, in order."""
    for k in prange(X.shape[0]):
        s = X[k, 0] + X[k, 1] + a0[k] + a1[k] + a2[k]
        F[k, 0] = s
        F[k, 1] = s


@njit(parallel=True, cache=True, fastmath=False)
def probe_stream_stencil(X, B):
    """Floor probe of the stencils' traffic: read X (N, 2), write the rows B (r, N) (the
    stencil writes 2 support weights and 2 first indices per marker): ``B[b, k] = X[k, 0] +
    X[k, 1]``. Parallel over markers, in order."""
    r = B.shape[0]
    for k in prange(X.shape[0]):
        s = X[k, 0] + X[k, 1]
        for b in range(r):
            B[b, k] = s


def fast_offsets(I: np.ndarray, support: int, nx: int, ny: int) -> np.ndarray:
    """(N,) flat node offset first row * nx + first column of each 4 x 4 stencil that lies inside
    the (ny, nx) grid without wrapping (the fast path of the kernels), -1 for the others
    (I from the stencil, :func:`ibframe._kernels.stencil_kernel`)."""
    i0, j0 = I[0], I[1]
    ok = (support == 4) & (i0 >= 0) & (i0 + support <= nx) & (j0 + support <= ny)
    return np.where(ok, j0 * nx + i0, -1).astype(np.int64)
