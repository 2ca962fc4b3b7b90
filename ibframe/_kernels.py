"""Numba kernels of the IB coupling: stencils, spreading, interpolation, marker move.

Discrete forms of Crowl & Fogelson 2010, eq. (8) (spreading) and eq. (9) (interpolation) with a
tensor-product delta ``phi(rx) phi(ry) / h^2`` (:mod:`ibframe.delta`)::

    spread:       f[c, j, i] += sum_k F[k, c] phi(rx) phi(ry) / h^2
    interpolate:  U[k, c]     = sum_{j,i} u[c, j, i] phi(rx) phi(ry)

with grid node (j, i) at (x0 + i h, y0 + j h), ``rx = (X[k,0] - x0)/h - i`` and
``ry = (X[k,1] - y0)/h - j``. For a marker at index coordinate ``s`` the stencil is the
``support`` nodes ``first .. first + support - 1`` with ``first = floor(s - support/2) + 1``.
x is always periodic (period nx h); y is periodic when ``periodic_y`` is true.

The work is split as the IB step uses it: the stencil of :func:`stencil_kernel` computes every
marker's weights and first indices once (and, in the same pass, rejects non-finite markers and,
with walls, markers whose stencil leaves the grid); :func:`spread_stencil` and
:func:`interpolate_stencil` reuse them (the scheme of Crowl & Fogelson 2010 spreads and
interpolates at the same positions). The kernels take arrays and scalars only;
:mod:`ibframe.coupling` checks shapes and turns a rejected marker into an error naming it.
Plain-numpy references and one-call forms for the tests are in :mod:`ibframe._kernels_reference`.

Why the code has this shape
---------------------------
* The stencils are stored structure-of-arrays (W is (2 support, N)) and the stencil loop is
  branch-free, so LLVM vectorises it across markers; it is compiled once per delta kernel, with
  the kernel's ``weights`` inlined (:func:`stencil_kernel`).
* The 4 x 4 stencil of a 4-point kernel is added (gathered) as four 4-wide vector row operations
  per component (:mod:`ibframe._vec4`); the interpolation prefetches the rows of the marker
  ``_AHEAD`` places on, whose stencil the pattern along a membrane hides from the hardware
  prefetcher.
* Per-marker code is written out in the loops: a numba-inlined helper that takes arrays costs a
  reference-count pair per call, more than the arithmetic.

The spread is a scatter-add, made race-free by owning rows
---------------------------------------------------------
The grid rows are split into ``nparts`` contiguous parts (:func:`_row_parts`; as many as threads)
holding about equal numbers of stencils. Part t clears its rows and then walks all markers in
index order, adding each marker's contributions to the rows it owns and skipping the others. A
stencil wholly inside the part takes the vector path; one cut by a part boundary (or wrapping in x
or across the periodic y seam) takes the scalar path, restricted to the part's rows. No two
threads write the same node: no atomics, no per-thread copies of the grid (a zero-fill and a
reduction each), no sorting of the markers (membranes keep their index order, which is also their
order in space, so the weights are read in order).

Determinism: each node receives its contributions in marker order, each computed with the same
operations on either path (``wy_b * (F wx_a)``), whatever the partition, so the spread is bitwise
identical for any number of parts and threads.

The interpolation is a gather: ``prange`` over markers, each writing only its own ``out[k, :]``,
accumulating in float64. Both accept float32 or float64 grids (``out`` for the spread, ``u`` for
the interpolation); X, F are float64. With a float32 ``out`` each spread contribution is computed
in float64 and rounded when added.
"""

from __future__ import annotations

import functools
import hashlib
import marshal
import math

import numpy as np
from numba import njit, prange
from numba.extending import register_jitable

from ._vec4 import axpy4x4, axpy4x4_one, dot4x4, prefetch_rows4

#: the first 16 hex digits of the SHA-256 of ibframe/_vec4.py. numba refreshes a cached kernel
#: only when the kernel's own file changes, and the vector intrinsics are compiled into the
#: kernels here: a test fails when _vec4.py changes and this line does not, and changing this
#: line changes this file, so the kernels are compiled again
VEC4_SHA256 = "8b19851fe3636c74"
from .delta import DeltaKernel

__all__ = [
    "stencil_kernel",
    "stencil_buffers",
    "spread_stencil",
    "interpolate_stencil",
    "spread_stencil_staggered",
    "interpolate_stencil_staggered",
    "advance_markers",
    "zero_rows",
]


# ---------------------------------------------------------------------------
# stencils: weights and first indices of every marker, computed once per position
# ---------------------------------------------------------------------------

#: largest |index coordinate| accepted (beyond it int conversion is not exact)
_S_MAX = 2.0 ** 50

#: LLVM fast-math flags of the stencil loop: fused multiply-add, x / h as x * (1 / h), signed
#: zeros ignored. Not 'nnan' / 'ninf' (the loop rejects non-finite markers by comparison) nor
#: 'reassoc' / 'afn'. The weights then differ from the strict evaluation by a few ulp of the
#: index coordinate (4.5e-14 at 700 nodes), for a 28 % faster stencil.
_STENCIL_FASTMATH = {"contract", "arcp", "nsz"}


@njit(inline="always", cache=True, fastmath=False)
def _fwrap(f, n):
    """Integer-valued float f wrapped into [0, n) (exact for |f| < 2**50; no integer division,
    so that the stencil loop vectorises)."""
    r = f - n * math.floor(f / n)
    if r >= n:
        r -= n
    if r < 0.0:
        r += n
    return r


@njit(inline="always", cache=True, fastmath=False)
def _stencil_index(x, y, h, x0, y0, support, periodic_y, fnx, fny):
    """(tx, ty, first column, first row, ok) of a marker at (x, y) (see :func:`stencil_kernel`):
    t = s - first are the offsets in [support/2 - 1, support/2) from which the weights follow.
    Branch-free, so that the loop over markers vectorises."""
    sx = (x - x0) / h
    sy = (y - y0) / h
    ok = abs(sx) < _S_MAX and abs(sy) < _S_MAX    # false for NaN and inf too
    sx = sx if ok else 0.0
    sy = sy if ok else 0.0
    fi = math.floor(sx - 0.5 * support) + 1.0
    fj = math.floor(sy - 0.5 * support) + 1.0
    tx = sx - fi
    ty = sy - fj                   # unwrapped: the true distances
    if periodic_y:
        fj = _fwrap(fj, fny)
    else:
        ok = ok and fj >= 0.0 and fj + support <= fny
    return tx, ty, int(_fwrap(fi, fnx)) if ok else -1, int(fj) if ok else 0, ok


@njit(cache=True, fastmath=False)
def _check_grid(ny, nx):
    if ny < 1 or nx < 1:
        raise ValueError("grid must have at least one node in each direction")


def stencil_kernel(kernel: DeltaKernel):
    """The compiled stencil of ``kernel`` (one per kernel definition, cached):

        bad = stencil(X, h, x0, y0, periodic_y, nx, ny, W, I)

    X : (N, 2) float64 marker positions [m]; grid node (j, i) at (x0 + i h, y0 + j h) [m], h [m];
    the grid has ny rows and nx columns. Writes, for marker k (structure-of-arrays, so that the
    loop vectorises), with S = kernel.support:
      W[a, k], a < S                x weights phi(sx - (fi + a))  (sx = (X[k,0] - x0) / h)
      W[S + b, k]                   y weights phi(sy - (fj + b))
      I[0, k]                       first column fi wrapped into [0, nx)
      I[1, k]                       first row fj (wrapped into [0, ny) when periodic_y)
    with ``first = floor(s - S/2) + 1`` (W, I from :func:`stencil_buffers`). Returns -1, or the
    index of the first marker that is non-finite or (walls, ``periodic_y`` false) whose stencil
    rows leave [0, ny); such markers get ``I[0, k] = -1`` and are skipped by the spread and the
    interpolation. Parallel over markers (each writes only its own entries).
    """
    return _stencil_for(kernel.weights, kernel.support,
                        _definition_digest(kernel.scalar_phi, kernel.weights))


def _definition_digest(*fns) -> str:
    """Digest of the source files defining ``fns`` (of the code itself for generated functions).
    The stencil holds it as a closure variable: numba keys a cached closure on its closure
    variables, but refreshes its disk cache only when the closure's own file changes, so without
    it an edited formula in ibframe.delta would keep running as compiled before."""
    h = hashlib.sha256()
    for fn in fns:
        code = fn.__code__
        try:
            with open(code.co_filename, "rb") as f:
                h.update(f.read())
        except OSError:
            h.update(marshal.dumps(code))
    return h.hexdigest()


@functools.lru_cache(maxsize=None)
def _column_store(support):
    """``store(W, o, k, w)``: ``W[o + a, k] = w[a]`` for the ``support`` floats of the tuple w,
    written out with constant indices (numba indexes a tuple by a loop variable through memory,
    which stops the stencil loop vectorising: 5x slower)."""
    targets = ", ".join(f"W[o + {a}, k]" for a in range(support))
    namespace = {}
    exec(compile(f"def store(W, o, k, w):\n    {targets} = w\n",
                 f"<column store, support {support}>", "exec"), namespace)
    return register_jitable(inline="always")(namespace["store"])


@njit(parallel=True, cache=True, fastmath=_STENCIL_FASTMATH)
def _stencil_offsets(X, h, x0, y0, support, periodic_y, nx, ny, W, I):
    """The kernel-independent part of the stencil (compiled once for all kernels): first
    indices into I, offsets t = s - first into W[0, k] and W[support, k]; returns the number of
    rejected markers."""
    n = X.shape[0]
    _check_grid(ny, nx)
    fnx, fny = float(nx), float(ny)
    for k in prange(n):          # de-interleave X first (the loop below then vectorises)
        W[0, k] = X[k, 0]
        W[support, k] = X[k, 1]
    nbad = 0
    for k in prange(n):
        tx, ty, i0, j0, ok = _stencil_index(W[0, k], W[support, k], h, x0, y0, support,
                                            periodic_y, fnx, fny)
        W[0, k] = tx
        W[support, k] = ty
        I[0, k] = i0
        I[1, k] = j0
        nbad += 0 if ok else 1
    return nbad


@functools.lru_cache(maxsize=None)
def _stencil_for(weights, support, digest):
    """Compile the stencil of :func:`stencil_kernel` for one ``weights`` function (inlined: it
    then vectorises with the loop) and its ``support`` (a constant)."""
    store = _column_store(support)

    @njit(parallel=True, cache=True, fastmath=_STENCIL_FASTMATH)
    def stencil(X, h, x0, y0, periodic_y, nx, ny, W, I):
        definition = digest  # noqa: F841 (a closure variable: keys the disk cache, see above)
        nbad = _stencil_offsets(X, h, x0, y0, support, periodic_y, nx, ny, W, I)
        for k in prange(X.shape[0]):          # the weights from the offsets t = s - first
            store(W, support, k, weights(W[support, k]))
            store(W, 0, k, weights(W[0, k]))
        if nbad > 0:
            for k in range(X.shape[0]):
                if I[0, k] < 0:
                    return k
        return -1

    return stencil


def stencil_buffers(n: int, support: int):
    """Fresh (W, I) arrays for the stencil (:func:`stencil_kernel`) of n markers: (2 support, n)
    float64 and (2, n) int64."""
    return np.empty((2 * support, n)), np.empty((2, n), dtype=np.int64)


# ---------------------------------------------------------------------------
# spreading (scatter-add, row-owned: module docstring)
# ---------------------------------------------------------------------------


@njit(cache=True, fastmath=False)
def _scatter_rows(k, W, I, a, c, out, support, nx, ny, r0, r1):
    """Add marker k's force density (a, c) (already divided by h^2) to the rows [r0, r1) of its
    stencil, with wrap-around in x and (periodic) y, any support: the rare path of
    :func:`_spread_part`, a separate call. Each term is ``wy_b * (a * wx_e)``, as on the vector
    path, so either path gives the same bits."""
    j = I[1, k] - 1
    for b in range(support):
        j += 1
        if j == ny:
            j = 0
        if j < r0 or j >= r1:
            continue
        wyb = W[support + b, k]
        i = I[0, k]
        for e in range(support):
            w = W[e, k]
            out[0, j, i] += wyb * (a * w)
            out[1, j, i] += wyb * (c * w)
            i += 1
            if i == nx:
                i = 0


@njit(cache=True, fastmath=False)
def _spread_part(r0, r1, W, I, F, out, inv_h2, support, accumulate):
    """The rows [r0, r1) of the spread (see :func:`spread_stencil`): cleared first unless
    ``accumulate``, then every marker's contributions to them, in marker order. A plain function
    called per part: its loop compiles to tighter code than inside the parallel loop.

    The hot path is a 4 x 4 stencil inside the part that does not wrap in x; the others (cut by
    the part boundary, wrapping in x or across the periodic y seam, other kernels) go through
    :func:`_scatter_rows`. Rejected markers (``I[0, k] < 0``) are skipped."""
    ny = out.shape[1]
    nx = out.shape[2]
    if r0 >= r1:
        return
    if not accumulate:
        zero_rows(out, r0, r1)
    for k in range(F.shape[0]):
        i0 = I[0, k]
        j0 = I[1, k]
        if i0 < 0:
            continue
        if j0 + support <= ny and (j0 >= r1 or j0 + support <= r0):
            continue                                  # none of its rows is in the part
        # the per-marker code is written out here: a numba-inlined helper taking the arrays
        # costs reference counting per marker (slower threefold)
        if support == 4 and j0 >= r0 and j0 + 4 <= r1 and i0 + 4 <= nx:
            p = j0 * nx + i0
            axpy4x4(out, p, p + ny * nx, nx, F[k, 0] * inv_h2, F[k, 1] * inv_h2, W[0, k],
                     W[1, k], W[2, k], W[3, k], W[4, k], W[5, k], W[6, k], W[7, k])
        else:
            _scatter_rows(k, W, I, F[k, 0] * inv_h2, F[k, 1] * inv_h2, out, support, nx, ny,
                          r0, r1)


@njit(cache=True, fastmath=False)
def _row_parts(I, ny, nparts):
    """(nparts + 1,) row bounds 0 = b_0 <= ... <= b_nparts = ny splitting the rows so that every
    part holds about as many first stencil rows I[1, k] as the others (rejected markers, with
    I[0, k] < 0, not counted). From every ``stride``-th marker (2048 to 4096 of them): the
    balance needs no more, and the partition does not change the result, only the load."""
    n = I.shape[1]
    stride = max(1, n // 2048)
    hist = np.zeros(ny, dtype=np.int64)
    total = 0
    for k in range(0, n, stride):
        if I[0, k] >= 0:
            hist[I[1, k]] += 1
            total += 1
    bounds = np.empty(nparts + 1, dtype=np.int64)
    bounds[0] = 0
    t = 1
    acc = 0
    for j in range(ny):
        acc += hist[j]
        while t < nparts and acc * nparts >= t * total:
            bounds[t] = j + 1
            t += 1
    while t <= nparts:
        bounds[t] = ny
        t += 1
    return bounds


@njit(parallel=True, cache=True, fastmath=False)
def spread_stencil(W, I, F, out, inv_h2, support, accumulate, nparts):
    """Scatter-add of marker forces with precomputed stencils (Crowl & Fogelson 2010, eq. 8):

        out[c, j, i] (+)= sum_k F[k, c] / h^2  W[support + b, k] W[a, k]

    over k's stencil nodes (j, i) = (I[1, k] + b, I[0, k] + a) (wrapped). ``out`` : (2, ny, nx)
    C-contiguous float64 or float32, force density [N/m^3]: overwritten (``accumulate`` false; the
    zeroing is fused into the parts, so each row is cleared by the thread that then writes it) or
    added to. F : (N, 2) float64 [N/m]; inv_h2 = 1 / h^2 [1/m^2]; W, I from the stencil
    (:func:`stencil_kernel`), whose kernel has ``support`` nodes per direction.

    Race-free in parallel: the rows are split into ``nparts`` parts (>= 1; as many as threads is
    best) of about equal marker counts, each part written by one thread (module docstring). The
    result is bitwise the same for any ``nparts`` and thread count.
    """
    ny = out.shape[1]
    nparts = max(1, min(nparts, ny))
    bounds = _row_parts(I, ny, nparts)
    for t in prange(nparts):
        _spread_part(bounds[t], bounds[t + 1], W, I, F, out, inv_h2, support, accumulate)


@njit(cache=True, fastmath=False)
def zero_rows(out, r0, r1):
    """out[:, r0:r1, :] = 0."""
    for c in range(out.shape[0]):
        for j in range(r0, r1):
            for i in range(out.shape[2]):
                out[c, j, i] = 0.0


# ---------------------------------------------------------------------------
# interpolation (gather) and the marker move
# ---------------------------------------------------------------------------

#: prefetch distance in markers of the interpolation loop: the stencil rows of marker
#: k + _AHEAD are requested while marker k is gathered
_AHEAD = 16


@njit(cache=True, fastmath=False)
def _gather_general(k, W, I, u, support, nx, ny, out):
    """Marker k's gather with wrap-around in x and (periodic) y, any support (the rare path)."""
    ux = 0.0
    uy = 0.0
    j = I[1, k] - 1
    for b in range(support):
        j += 1
        if j == ny:
            j = 0
        rowx = 0.0
        rowy = 0.0
        i = I[0, k]
        for a in range(support):
            rowx += u[0, j, i] * W[a, k]
            rowy += u[1, j, i] * W[a, k]
            i += 1
            if i == nx:
                i = 0
        ux += rowx * W[support + b, k]
        uy += rowy * W[support + b, k]
    out[k, 0] = ux
    out[k, 1] = uy


@njit(parallel=True, cache=True, fastmath=False)
def interpolate_stencil(W, I, u, support, out):
    """Gather ``out[k, c] = sum u[c, j, i] W[support + b, k] W[a, k]`` over k's stencil
    (Crowl & Fogelson 2010, eq. 9). u : (2, ny, nx) C-contiguous float64 or float32 [m/s];
    out : (N, 2) float64, overwritten (0 for markers the stencil rejected). Parallel over
    markers, accumulation in float64."""
    n = out.shape[0]
    ny = u.shape[1]
    nx = u.shape[2]
    for k in prange(n):
        ka = min(k + _AHEAD, n - 1)
        pa = I[1, ka] * nx + I[0, ka]
        prefetch_rows4(u, pa, pa + ny * nx, nx)
        i0 = I[0, k]
        j0 = I[1, k]
        if i0 < 0:
            out[k, 0] = 0.0
            out[k, 1] = 0.0
        elif support == 4 and i0 + 4 <= nx and j0 + 4 <= ny:
            w0, w1, w2, w3 = W[0, k], W[1, k], W[2, k], W[3, k]
            v0, v1, v2, v3 = W[4, k], W[5, k], W[6, k], W[7, k]
            p = j0 * nx + i0
            out[k, 0] = dot4x4(u, p, nx, w0, w1, w2, w3, v0, v1, v2, v3)
            out[k, 1] = dot4x4(u, p + ny * nx, nx, w0, w1, w2, w3, v0, v1, v2, v3)
        else:
            _gather_general(k, W, I, u, support, nx, ny, out)


# ---------------------------------------------------------------------------
# a staggered (MAC) grid: each component with the stencils of its own faces
# ---------------------------------------------------------------------------


@njit(cache=True, fastmath=False)
def _scatter_rows_one(k, W, I, a, out, c, support, nx, ny, r0, r1):
    """:func:`_scatter_rows` for one component c (force density a): the same terms."""
    j = I[1, k] - 1
    for b in range(support):
        j += 1
        if j == ny:
            j = 0
        if j < r0 or j >= r1:
            continue
        wyb = W[support + b, k]
        i = I[0, k]
        for e in range(support):
            w = W[e, k]
            out[c, j, i] += wyb * (a * w)
            i += 1
            if i == nx:
                i = 0


@njit(cache=True, fastmath=False)
def _spread_part_staggered(r0, r1, Wx, Ix, Wy, Iy, F, out, inv_h2, support, accumulate):
    """The rows [r0, r1) of :func:`spread_stencil_staggered`, as :func:`_spread_part` but
    component 0 with the stencils (Wx, Ix) and component 1 with (Wy, Iy), one pass over the
    markers."""
    ny = out.shape[1]
    nx = out.shape[2]
    plane = ny * nx
    if r0 >= r1:
        return
    if not accumulate:
        zero_rows(out, r0, r1)
    # the two components are written out (choosing between the arrays in the loop costs a
    # reference-count pair per marker: measured 2x slower)
    for k in range(F.shape[0]):
        i0 = Ix[0, k]
        j0 = Ix[1, k]
        if i0 >= 0 and not (j0 + support <= ny and (j0 >= r1 or j0 + support <= r0)):
            a = F[k, 0] * inv_h2
            if support == 4 and j0 >= r0 and j0 + 4 <= r1 and i0 + 4 <= nx:
                axpy4x4_one(out, j0 * nx + i0, nx, a, Wx[0, k], Wx[1, k], Wx[2, k], Wx[3, k],
                            Wx[4, k], Wx[5, k], Wx[6, k], Wx[7, k])
            else:
                _scatter_rows_one(k, Wx, Ix, a, out, 0, support, nx, ny, r0, r1)
        i0 = Iy[0, k]
        j0 = Iy[1, k]
        if i0 >= 0 and not (j0 + support <= ny and (j0 >= r1 or j0 + support <= r0)):
            a = F[k, 1] * inv_h2
            if support == 4 and j0 >= r0 and j0 + 4 <= r1 and i0 + 4 <= nx:
                axpy4x4_one(out, plane + j0 * nx + i0, nx, a, Wy[0, k], Wy[1, k], Wy[2, k],
                            Wy[3, k], Wy[4, k], Wy[5, k], Wy[6, k], Wy[7, k])
            else:
                _scatter_rows_one(k, Wy, Iy, a, out, 1, support, nx, ny, r0, r1)


@njit(parallel=True, cache=True, fastmath=False)
def spread_stencil_staggered(Wx, Ix, Wy, Iy, F, out, inv_h2, support, accumulate, nparts):
    """Scatter-add on a staggered grid (Crowl & Fogelson 2010, eq. 8, per component; Peskin
    2002, section 9): ``out[0]`` (+)= the spread of F[:, 0] with the x-faces' stencils (Wx, Ix),
    ``out[1]`` (+)= that of F[:, 1] with the y-faces' (Wy, Iy); arguments otherwise as
    :func:`spread_stencil`. Race-free by owning rows, as it; bitwise what two calls of
    :func:`spread_stencil` (one per stencil, each component kept from its own) give, at half
    their work."""
    ny = out.shape[1]
    nparts = max(1, min(nparts, ny))
    bounds = _row_parts(Ix, ny, nparts)
    for t in prange(nparts):
        _spread_part_staggered(bounds[t], bounds[t + 1], Wx, Ix, Wy, Iy, F, out, inv_h2,
                               support, accumulate)


@njit(cache=True, fastmath=False)
def _gather_one(k, W, I, u, c, support, nx, ny):
    """:func:`_gather_general` for one component c: the same sums in the same order."""
    acc = 0.0
    j = I[1, k] - 1
    for b in range(support):
        j += 1
        if j == ny:
            j = 0
        row = 0.0
        i = I[0, k]
        for a in range(support):
            row += u[c, j, i] * W[a, k]
            i += 1
            if i == nx:
                i = 0
        acc += row * W[support + b, k]
    return acc


@njit(parallel=True, cache=True, fastmath=False)
def interpolate_stencil_staggered(Wx, Ix, Wy, Iy, u, support, out):
    """Gather on a staggered grid (Crowl & Fogelson 2010, eq. 9, per component): ``out[k, 0]``
    from u[0] with the x-faces' stencils, ``out[k, 1]`` from u[1] with the y-faces'; otherwise
    as :func:`interpolate_stencil`, whose per-component result it equals bitwise."""
    n = out.shape[0]
    ny = u.shape[1]
    nx = u.shape[2]
    plane = ny * nx
    for k in prange(n):
        ka = min(k + _AHEAD, n - 1)
        prefetch_rows4(u, Ix[1, ka] * nx + Ix[0, ka], plane + Iy[1, ka] * nx + Iy[0, ka], nx)
        i0 = Ix[0, k]                   # the components written out (as in the spread)
        j0 = Ix[1, k]
        if i0 < 0:
            out[k, 0] = 0.0
        elif support == 4 and i0 + 4 <= nx and j0 + 4 <= ny:
            out[k, 0] = dot4x4(u, j0 * nx + i0, nx, Wx[0, k], Wx[1, k], Wx[2, k], Wx[3, k],
                               Wx[4, k], Wx[5, k], Wx[6, k], Wx[7, k])
        else:
            out[k, 0] = _gather_one(k, Wx, Ix, u, 0, support, nx, ny)
        i0 = Iy[0, k]
        j0 = Iy[1, k]
        if i0 < 0:
            out[k, 1] = 0.0
        elif support == 4 and i0 + 4 <= nx and j0 + 4 <= ny:
            out[k, 1] = dot4x4(u, plane + j0 * nx + i0, nx, Wy[0, k], Wy[1, k], Wy[2, k],
                               Wy[3, k], Wy[4, k], Wy[5, k], Wy[6, k], Wy[7, k])
        else:
            out[k, 1] = _gather_one(k, Wy, Iy, u, 1, support, nx, ny)


@njit(parallel=True, cache=True, fastmath=False)
def advance_markers(X, U, dt, Lx, out):
    """Explicit marker update out = X + dt U with x wrapped into [0, Lx) (Crowl & Fogelson 2010,
    section 2.3: X^{n+1} = X^n + dt U). X, U, out : (N, 2) float64 C-contiguous [m], [m/s], [m];
    out may be X. Two passes: the update over the flat arrays (vectorised), then the wrap of the
    few markers that crossed the period (r = x - Lx floor(x / Lx), exact for x in [0, Lx), so
    both passes give what one would; measured 2.5x faster than one pass)."""
    Xf = X.reshape(-1)
    Uf = U.reshape(-1)
    of = out.reshape(-1)
    for i in prange(Xf.shape[0]):
        of[i] = Xf[i] + dt * Uf[i]
    for k in prange(out.shape[0]):
        x = out[k, 0]
        if x >= Lx or x < 0.0:
            r = x - Lx * math.floor(x / Lx)
            if r >= Lx:
                r -= Lx
            if r < 0.0:
                r += Lx
            out[k, 0] = r
