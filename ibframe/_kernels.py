"""Numba kernels for IB force spreading and velocity interpolation.

Discrete forms of Crowl & Fogelson 2010, eq. (8) (spreading) and eq. (9)
(interpolation) with a tensor-product delta ``phi(rx) phi(ry) / h^2``::

    spread:       f[c, j, i] += sum_k F[k, c] phi(rx) phi(ry) / h^2
    interpolate:  U[k, c]     = sum_{j,i} u[c, j, i] phi(rx) phi(ry)

with grid node (j, i) at (x0 + i h, y0 + j h), ``rx = (X[k,0] - x0)/h - i`` and
``ry = (X[k,1] - y0)/h - j``.  For a marker at index coordinate ``s`` the stencil
is the ``support`` nodes ``first .. first + support - 1`` with
``first = floor(s - support/2) + 1``.  x is always periodic (period nx h);
y is periodic when ``periodic_y`` is true.

Work is split as the IB step uses it: :func:`stencil` computes every marker's
weights and first indices once (and rejects non-finite markers and, with walls,
markers whose stencil leaves the grid -- for free, in the same pass);
:func:`spread_stencil` and :func:`interpolate_stencil` then reuse them (the
seed's scheme spreads and interpolates at the same positions). ``spread`` and
``interpolate`` are the one-call forms. The functions take arrays and scalars
only; :mod:`ibframe.coupling` checks shapes and contiguity and turns a rejected
marker into an error naming it. An unknown ``kid`` raises ``ValueError``.

The plain-numpy ``spread_reference`` / ``interpolate_reference`` evaluate the
kernel with :meth:`ibframe.delta.DeltaKernel.phi` (an independent
implementation of the same formulas) and are meant for tests.

Speed (the seed's 350 x 700 lattice with 38,780 markers: ``ibframe bench coupled``)
--------------------------------------------------------------------------------------
* The stencil loop is branch-free and structure-of-arrays (W is (2 support, N)), so LLVM
  vectorises it; the cosine weights come from one Taylor-series cos/sin pair per direction
  (``_cos_sin_half_pi``), no libm call; fused multiply-add allowed (``_STENCIL_FASTMATH``).
* The 4 x 4 stencil of a marker is added (gathered) as four 4-wide vector operations per
  component (``_axpy4x4``, ``_dot4x4``: LLVM vector IR through numba intrinsics); the
  interpolation prefetches the rows of the marker ``_AHEAD`` places on.
* Per-marker code is written out in the loops: a numba-inlined helper that takes arrays costs
  a reference-count pair per call, more than the arithmetic.
* Tried and measured slower or no faster (A/B, same process): weights stored per marker
  (array-of-structures, or blocks of 8 markers) -- the stencil loop then no longer vectorises;
  weights recomputed in the spread / interpolation from the offsets or from (cos, sin); the
  stencil's passes fused; 512-bit vectors; x and y force components interleaved per node (the
  bare traffic only 10 % lower, for a change of every solver's layout); prefetching in the
  spread.

Parallel strategy of the spread (a scatter-add): the rows are owned
----------------------------------------------------------------------
The grid rows are split into ``nparts`` contiguous parts (``_row_parts``; as many as threads),
holding about equal numbers of stencils (a histogram of the markers' first rows). Part t clears
its rows and then walks all markers in index order, adding each marker's contributions to the
rows it owns and skipping the others (two compares per marker it does not touch). A stencil
that lies wholly inside the part takes the vector path; one cut by a part boundary (or wrapping
in x or across the periodic y seam) goes through the scalar path, restricted to the part's rows.
No two threads ever write the same node: race-free without atomics, without per-thread copies of
the grid (a zero-fill and a reduction per thread), and without sorting the markers (membranes
keep their index order, which is also their order in space, so the weights are read in order).

Determinism: each node receives its contributions in marker order, each computed with the same
operations on either path (``wy_b * (F wx_a)``), whatever the partition: the spread is bitwise
identical for any number of parts and threads (``test_spread_bitwise_independent_of_parts``).

The interpolation is a gather: ``prange`` over markers, each writes only its own
``out[k, :]``, accumulating in float64. Both accept float32 or float64 grids
(``out`` for spread, ``u`` for interpolate); X, F are float64. With a float32
``out`` each spread contribution is computed in float64 and rounded when added.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from llvmlite import ir
from numba import njit, prange, types
from numba.extending import intrinsic

from .delta import delta_by_kid

__all__ = [
    "KNOWN_KIDS",
    "phi",
    "stencil",
    "stencil_buffers",
    "spread_stencil",
    "interpolate_stencil",
    "advance_markers",
    "spread",
    "interpolate",
    "spread_reference",
    "interpolate_reference",
    "support_rows_ok",
    "stencil_first",
]

#: kernel ids implemented by :func:`phi` (must match ibframe.delta registrations)
KNOWN_KIDS = (0, 1, 2)

_MAX_KID = 2
#: stencil width of each kid (index = kid); must match ibframe.delta
_KID_SUPPORT = (4, 4, 3)


# ---------------------------------------------------------------------------
# scalar kernel
# ---------------------------------------------------------------------------


@njit(inline="always", cache=True, fastmath=False)
def phi(kid, r):
    """1D delta kernel ``kid`` at distance ``r`` (grid spacings); 0 for unknown kid.

    kid 0 = cosine4 (Crowl & Fogelson 2010, eq. 10), 1 = peskin4 (Peskin 2002,
    eq. 6.27), 2 = roma3 (Roma, Peskin & Berger 1999).  See ibframe.delta.
    """
    a = abs(r)
    if kid == 0:
        if a < 2.0:
            return 0.25 * (1.0 + math.cos(0.5 * math.pi * a))
        return 0.0
    elif kid == 1:
        if a < 1.0:
            return (3.0 - 2.0 * a + math.sqrt(1.0 + 4.0 * a - 4.0 * a * a)) * 0.125
        if a < 2.0:
            return (5.0 - 2.0 * a - math.sqrt(-7.0 + 12.0 * a - 4.0 * a * a)) * 0.125
        return 0.0
    elif kid == 2:
        if a <= 0.5:
            return (1.0 + math.sqrt(1.0 - 3.0 * a * a)) / 3.0
        if a < 1.5:
            b = 1.0 - a
            return (5.0 - 3.0 * a - math.sqrt(1.0 - 3.0 * b * b)) / 6.0
        return 0.0
    return 0.0


_INV_FACT = [1.0 / math.factorial(n) for n in range(19)]
# Taylor coefficients of cos and sin (module constants: numba freezes them into the code)
_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8 = (
    (-1.0) ** (n // 2) * _INV_FACT[n] for n in range(0, 18, 2))
_S0, _S1, _S2, _S3, _S4, _S5, _S6, _S7, _S8 = (
    (-1.0) ** (n // 2) * _INV_FACT[n] for n in range(1, 19, 2))
_SQRT_HALF = math.sqrt(0.5)


@njit(inline="always", cache=True, fastmath=False)
def _cos_sin_half_pi(t):
    """(cos(pi t / 2), sin(pi t / 2)) for t in [1, 2), from Taylor series about 3 pi / 4 on
    |u| <= pi/4 (truncation < 3e-18): two libm calls cost more than the rest of a marker."""
    u = 0.5 * math.pi * t - 0.75 * math.pi
    v = u * u
    cu = ((((((((_C8 * v + _C7) * v + _C6) * v + _C5) * v + _C4) * v + _C3) * v + _C2) * v
           + _C1) * v + _C0)
    su = ((((((((_S8 * v + _S7) * v + _S6) * v + _S5) * v + _S4) * v + _S3) * v + _S2) * v
           + _S1) * v + _S0) * u
    return -_SQRT_HALF * (cu + su), _SQRT_HALF * (cu - su)


@njit(inline="always", cache=True, fastmath=False)
def _cosine4_weights(t):
    """The seed's cosine kernel (eq. 10) at the 4 stencil nodes of offset t = s - first in
    [1, 2): (phi(t), phi(t - 1), phi(t - 2), phi(t - 3)); see :func:`_fill_weights`.
    (Returns scalars: numba-inlined helpers that take arrays cost a reference-count pair per
    call, which in a marker loop costs more than the arithmetic.)"""
    c, q = _cos_sin_half_pi(t)
    return 0.25 * (1.0 + c), 0.25 * (1.0 + q), 0.25 * (1.0 - c), 0.25 * (1.0 - q)


@njit(inline="always", cache=True, fastmath=False)
def _fill_weights(kid, support, s, first, w, k, o):
    """w[o + a, k] = phi(s - (first + a)), a = 0 .. support-1.

    Fast paths evaluate the whole stencil from one sqrt (or one cos + sin), using
    exact identities of the kernels (the 4 or 3 distances differ by 1):

    * cosine4, ``t = s - first`` in [1, 2), ``c = cos(pi t/2)``,
      ``q = sin(pi t/2)``: weights ``(1 + c, 1 + q, 1 - c, 1 - q) / 4``;
    * peskin4, ``d = s - first - 1`` in [0, 1), ``q = sqrt(1 + 4d - 4d^2)``:
      ``(3 - 2d - q, 3 - 2d + q, 1 + 2d + q, 1 + 2d - q) / 8``;
    * roma3, ``d = s - first - 1`` in [-1/2, 1/2), ``q = sqrt(1 - 3d^2)``:
      ``((2 - 3d - q) / 6, (1 + q) / 3, (2 + 3d - q) / 6)``.

    Other kernels fall back to ``phi`` node by node.  Tested against the
    numpy reference built on ibframe.delta.
    """
    if kid == 0 and support == 4:
        w[o, k], w[o + 1, k], w[o + 2, k], w[o + 3, k] = _cosine4_weights(s - first)
    elif kid == 1 and support == 4:
        d = s - (first + 1)
        q = math.sqrt(1.0 + 4.0 * d - 4.0 * d * d)
        w[o + 0, k] = (3.0 - 2.0 * d - q) * 0.125
        w[o + 1, k] = (3.0 - 2.0 * d + q) * 0.125
        w[o + 2, k] = (1.0 + 2.0 * d + q) * 0.125
        w[o + 3, k] = (1.0 + 2.0 * d - q) * 0.125
    elif kid == 2 and support == 3:
        d = s - (first + 1)
        q = math.sqrt(1.0 - 3.0 * d * d)
        w[o + 0, k] = (2.0 - 3.0 * d - q) / 6.0
        w[o + 1, k] = (1.0 + q) / 3.0
        w[o + 2, k] = (2.0 + 3.0 * d - q) / 6.0
    else:
        for a in range(support):
            w[o + a, k] = phi(kid, s - (first + a))


@njit(cache=True, fastmath=False)
def _check_args(kid, support, ny, nx):
    if ny < 1 or nx < 1:
        raise ValueError("grid must have at least one node in each direction")
    if kid < 0 or kid > _MAX_KID:
        raise ValueError("unknown delta kernel id (kid); not implemented in ibframe._kernels.phi")
    if support != _KID_SUPPORT[kid]:
        raise ValueError("support does not match the delta kernel id (kid)")


# ---------------------------------------------------------------------------
# 4-wide vector helpers (LLVM vector IR through numba intrinsics)
# ---------------------------------------------------------------------------
#
# LLVM does not vectorise the 4 x 4 stencil of one marker by itself (the loads and stores of one
# stencil row are adjacent but numba's arrays carry no aliasing information), so the row update
# and the row gather of the 4-point kernels are written as <4 x double> operations here. Both
# read and write ``support = 4`` adjacent elements per row, ``stride`` elements apart, from flat
# element offset ``p`` of a C-contiguous float32 or float64 array; float32 data are widened to
# float64, computed, and rounded when stored (as the scalar path does). No bounds checks: the
# callers pass only stencils that lie inside the array.

_I32 = ir.IntType(32)


def _vec4_setup(context, builder, arrty, arrv):
    ary = context.make_array(arrty)(context, builder, arrv)
    elt = context.get_data_type(arrty.dtype)
    return ary.data, ir.VectorType(elt, 4), ir.VectorType(ir.DoubleType(), 4), arrty.dtype.bitwidth // 8


def _vec4_of(builder, vals):
    v = ir.Constant(ir.VectorType(ir.DoubleType(), 4), ir.Undefined)
    for i, x in enumerate(vals):
        v = builder.insert_element(v, x, ir.Constant(_I32, i))
    return v


def _vec4_splat(builder, x):
    v = builder.insert_element(ir.Constant(ir.VectorType(ir.DoubleType(), 4), ir.Undefined), x,
                               ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, 4), [0, 0, 0, 0]))


def _vec4_row_ptr(builder, data, p, stride, b, vt):
    off = builder.add(p, builder.mul(stride, ir.Constant(stride.type, b)))
    return builder.bitcast(builder.gep(data, [off]), vt.as_pointer())


def _float_array(arr):
    return isinstance(arr, types.Array) and arr.dtype in (types.float32, types.float64)


@intrinsic
def _axpy4x4(typingctx, arr, p, q, stride, a, c, wx0, wx1, wx2, wx3, wy0, wy1, wy2, wy3):
    """arr[p + b*stride + i] += a * wx_i * wy_b and arr[q + b*stride + i] += c * wx_i * wy_b for
    b, i in 0..3: both force components of one marker. (a wx) and (c wx) are formed once as
    vectors; each row is then one broadcast of wy_b, and per component one multiply, add and
    store."""
    if not _float_array(arr):
        return None
    f8 = types.float64
    sig = types.void(arr, types.intp, types.intp, types.intp, f8, f8, f8, f8, f8, f8, f8, f8, f8,
                     f8)

    def codegen(context, builder, signature, args):
        arrv, p, q, stride, a, c = args[:6]
        data, vt, dvt, size = _vec4_setup(context, builder, signature.args[0], arrv)
        wx = _vec4_of(builder, args[6:10])
        scaled = (builder.fmul(_vec4_splat(builder, a), wx), builder.fmul(_vec4_splat(builder, c), wx))
        for b in range(4):
            wyb = _vec4_splat(builder, args[10 + b])
            for base, v in zip((p, q), scaled):
                ptr = _vec4_row_ptr(builder, data, base, stride, b, vt)
                old = builder.load(ptr, align=size)
                if vt != dvt:
                    old = builder.fpext(old, dvt)
                new = builder.fadd(old, builder.fmul(wyb, v))
                if vt != dvt:
                    new = builder.fptrunc(new, vt)
                builder.store(new, ptr, align=size)
        return context.get_dummy_value()

    return sig, codegen


@intrinsic
def _dot4x4(typingctx, arr, p, stride, wx0, wx1, wx2, wx3, wy0, wy1, wy2, wy3):
    """sum_b wy_b sum_i arr[p + b*stride + i] wx_i (rows combined as vectors, one final sum)."""
    if not _float_array(arr):
        return None
    f8 = types.float64
    sig = f8(arr, types.intp, types.intp, f8, f8, f8, f8, f8, f8, f8, f8)

    def codegen(context, builder, signature, args):
        arrv, p, stride = args[:3]
        data, vt, dvt, size = _vec4_setup(context, builder, signature.args[0], arrv)
        acc = None
        for b in range(4):
            row = builder.load(_vec4_row_ptr(builder, data, p, stride, b, vt), align=size)
            if vt != dvt:
                row = builder.fpext(row, dvt)
            term = builder.fmul(_vec4_splat(builder, args[7 + b]), row)
            acc = term if acc is None else builder.fadd(acc, term)
        m = builder.fmul(acc, _vec4_of(builder, args[3:7]))
        e = [builder.extract_element(m, ir.Constant(_I32, i)) for i in range(4)]
        return builder.fadd(builder.fadd(e[0], e[1]), builder.fadd(e[2], e[3]))

    return sig, codegen


@intrinsic
def _prefetch_rows(typingctx, arr, p, q, stride):
    """Prefetch the 4-element rows ``p + b*stride`` and ``q + b*stride``, b = 0..3, of a flat
    float array for reading (llvm.prefetch: a hint, never a fault, so an offset outside the
    array is harmless)."""
    if not _float_array(arr):
        return None
    sig = types.void(arr, types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        from numba.core import cgutils
        arrv, p, q, stride = args
        data = context.make_array(signature.args[0])(context, builder, arrv).data
        i8p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [i8p, _I32, _I32, _I32])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "llvm.prefetch.p0i8")
        flags = [ir.Constant(_I32, 0), ir.Constant(_I32, 3), ir.Constant(_I32, 1)]  # read, keep
        for base in (p, q):
            for b in range(4):
                off = builder.add(base, builder.mul(stride, ir.Constant(stride.type, b)))
                builder.call(fn, [builder.bitcast(builder.gep(data, [off]), i8p)] + flags)
        return context.get_dummy_value()

    return sig, codegen


#: prefetch distance in markers of the interpolation loop: the stencil rows of marker
#: k + _AHEAD are requested while marker k is gathered (the pattern along a membrane defeats the
#: hardware prefetcher). Measured on the seed's 40 % scene, interleaved A/B runs: interpolation
#: 179 -> 164 us; the spread gains nothing from it (read or write hints, distance 16 or 48).
_AHEAD = 16


# ---------------------------------------------------------------------------
# stencils: weights and first indices of every marker, computed once per position
# ---------------------------------------------------------------------------

#: largest |index coordinate| accepted (beyond it int conversion is not exact)
_S_MAX = 2.0 ** 50

#: LLVM fast-math flags of the stencil loop: fused multiply-add, x / h as x * (1 / h), signed
#: zeros ignored. Not 'nnan' / 'ninf' (the loop rejects non-finite markers by comparison) nor
#: 'reassoc' / 'afn'. Weights then differ from the strict evaluation by a few ulp of the index
#: coordinate (measured: 4.5e-14 at 700 nodes); 28 % faster (``ibframe bench coupled``).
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
    """(tx, ty, first column, first row, ok) of a marker at (x, y) (see :func:`stencil`):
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


@njit(parallel=True, cache=True, fastmath=_STENCIL_FASTMATH)
def stencil(X, h, x0, y0, kid, support, periodic_y, nx, ny, W, I):
    """Stencils of all markers, shared by :func:`spread_stencil` and :func:`interpolate_stencil`.

    X : (N, 2) float64 marker positions [m]; grid node (j, i) at (x0 + i h, y0 + j h).
    Writes, for marker k (structure-of-arrays, so that this loop vectorises):
      W[a, k], a < support          x weights phi(sx - (fi + a))  (sx = (X[k,0] - x0) / h)
      W[support + b, k]             y weights phi(sy - (fj + b))
      I[0, k]                       first column fi wrapped into [0, nx)
      I[1, k]                       first row fj (wrapped into [0, ny) when periodic_y)
    with ``first = floor(s - support/2) + 1`` (the module docstring). Returns -1, or the index of
    the first marker that is non-finite or (walls, ``periodic_y`` false) whose stencil rows leave
    [0, ny); such markers get ``I[0, k] = -1`` and are skipped by the spread and interpolation.
    Parallel over markers (each writes only its own entries).
    """
    n = X.shape[0]
    _check_args(kid, support, ny, nx)
    fnx, fny = float(nx), float(ny)
    for k in prange(n):          # de-interleave X first (the loops below then vectorise)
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
    # weights from the offsets; the kernel choice stays outside the loops (numba does not fold
    # it inside an inlined call, and a branch in the loop body stops LLVM vectorising)
    if kid == 0 and support == 4:
        for k in prange(n):
            W[4, k], W[5, k], W[6, k], W[7, k] = _cosine4_weights(W[4, k])
            W[0, k], W[1, k], W[2, k], W[3, k] = _cosine4_weights(W[0, k])
    else:
        for k in prange(n):
            _fill_weights(kid, support, W[support, k], 0.0, W, k, support)
            _fill_weights(kid, support, W[0, k], 0.0, W, k, 0)
    if nbad > 0:
        for k in range(n):
            if I[0, k] < 0:
                return k
    return -1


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
        _zero_rows(out, r0, r1)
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
            _axpy4x4(out, p, p + ny * nx, nx, F[k, 0] * inv_h2, F[k, 1] * inv_h2, W[0, k],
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
    added to. F : (N, 2) float64 [N/m]; inv_h2 = 1 / h^2 [1/m^2]; W, I from :func:`stencil`.

    Race-free in parallel: the rows are split into ``nparts`` parts (>= 1; as many as threads is
    best) of about equal marker counts, each part written by one thread (module docstring). The result
    is bitwise the same for any ``nparts`` and thread count.
    """
    ny = out.shape[1]
    nparts = max(1, min(nparts, ny))
    bounds = _row_parts(I, ny, nparts)
    for t in prange(nparts):
        _spread_part(bounds[t], bounds[t + 1], W, I, F, out, inv_h2, support, accumulate)


@njit(cache=True, fastmath=False)
def _zero_rows(out, r0, r1):
    """out[:, r0:r1, :] = 0."""
    for c in range(out.shape[0]):
        for j in range(r0, r1):
            for i in range(out.shape[2]):
                out[c, j, i] = 0.0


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
    out : (N, 2) float64, overwritten (0 for markers :func:`stencil` rejected). Parallel over
    markers, accumulation in float64."""
    n = out.shape[0]
    ny = u.shape[1]
    nx = u.shape[2]
    for k in prange(n):
        ka = min(k + _AHEAD, n - 1)
        pa = I[1, ka] * nx + I[0, ka]
        _prefetch_rows(u, pa, pa + ny * nx, nx)
        i0 = I[0, k]
        j0 = I[1, k]
        if i0 < 0:
            out[k, 0] = 0.0
            out[k, 1] = 0.0
        elif support == 4 and i0 + 4 <= nx and j0 + 4 <= ny:
            w0, w1, w2, w3 = W[0, k], W[1, k], W[2, k], W[3, k]
            v0, v1, v2, v3 = W[4, k], W[5, k], W[6, k], W[7, k]
            p = j0 * nx + i0
            out[k, 0] = _dot4x4(u, p, nx, w0, w1, w2, w3, v0, v1, v2, v3)
            out[k, 1] = _dot4x4(u, p + ny * nx, nx, w0, w1, w2, w3, v0, v1, v2, v3)
        else:
            _gather_general(k, W, I, u, support, nx, ny, out)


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


# ---------------------------------------------------------------------------
# one-call forms (stencil + operator)
# ---------------------------------------------------------------------------


def stencil_buffers(n: int, support: int):
    """Fresh (W, I) arrays for :func:`stencil` of n markers: (2 support, n) float64 and (2, n)
    int64."""
    return np.empty((2 * support, n)), np.empty((2, n), dtype=np.int64)


def _stencil_of(X, h, x0, y0, kid, support, periodic_y, grid):
    """Fresh stencils (W, I) of X on the grid of the (2, ny, nx) array ``grid``."""
    W, I = stencil_buffers(X.shape[0], support)
    stencil(X, h, x0, y0, kid, support, periodic_y, grid.shape[2], grid.shape[1], W, I)
    return W, I


def spread(X, F, out, h, x0, y0, kid, support, periodic_y):
    """Scatter-add the force density of Lagrangian forces into ``out``.

    ``out[c, j, i] += F[k, c] * phi(rx) * phi(ry) / h**2`` (Crowl & Fogelson 2010, eq. 8,
    discretised with the delta of eq. 10 or another registered kernel).

    X : (N, 2) float64 marker positions [m]; F : (N, 2) float64 forces [N/m] (per unit depth);
    out : (2, ny, nx) C-contiguous float64 or float32 force density [N/m^3], added to;
    h : spacing [m]; x0, y0 : position of node (0, 0) [m]; kid, support : the kernel
    (``ibframe.delta.DeltaKernel``); periodic_y : bool. Without periodic y a marker whose stencil
    rows leave [0, ny) contributes nothing (the coupling rejects such markers first).
    """
    W, I = _stencil_of(X, h, x0, y0, kid, support, periodic_y, out)
    spread_stencil(W, I, F, out, 1.0 / (h * h), support, True, numba.get_num_threads())


def interpolate(u, X, h, x0, y0, kid, support, periodic_y, out):
    """Gather grid velocity at the markers: ``out[k, c] = sum u[c,j,i] phi(rx) phi(ry)``.

    Crowl & Fogelson 2010, eq. (9), discretised. u : (2, ny, nx) C-contiguous float64 or float32
    [m/s]; X : (N, 2) float64 [m]; out : (N, 2) float64 [m/s], overwritten. Other arguments as in
    :func:`spread`.
    """
    W, I = _stencil_of(X, h, x0, y0, kid, support, periodic_y, u)
    interpolate_stencil(W, I, u, support, out)


# ---------------------------------------------------------------------------
# numpy helpers and references
# ---------------------------------------------------------------------------


def stencil_first(s: np.ndarray, support: int) -> np.ndarray:
    """First stencil index ``floor(s - support/2) + 1`` for index coordinates ``s``."""
    return np.floor(np.asarray(s, dtype=np.float64) - 0.5 * support).astype(np.int64) + 1


def support_rows_ok(X: np.ndarray, h: float, y0: float, ny: int, support: int) -> bool:
    """True iff every marker's stencil rows ``first .. first+support-1`` lie in [0, ny).

    For non-periodic y this must hold before calling :func:`spread` /
    :func:`interpolate`.  NaN or infinite y coordinates give False.  An empty
    marker set gives True.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.shape[0] == 0:
        return True
    sy = (X[:, 1] - y0) / h
    if not np.all(np.isfinite(sy)):
        return False
    first = np.floor(sy - 0.5 * support) + 1.0
    return bool(np.all(first >= 0.0) and np.all(first + (support - 1) <= ny - 1))


def _stencil(s: float, support: int, kernel):
    """Unwrapped node indices and 1D weights of one coordinate (numpy)."""
    first = int(np.floor(s - 0.5 * support)) + 1
    idx = first + np.arange(support)
    return idx, kernel.phi(s - idx)


def _reference_stencil(X, k, h, x0, y0, support, kernel, nx, ny, periodic_y):
    """Marker k's wrapped rows jj, columns ii and (support, support) weights phi(ry) phi(rx)
    (numpy); ValueError if, with walls, its rows leave [0, ny)."""
    ii, wx = _stencil((X[k, 0] - x0) / h, support, kernel)
    jj, wy = _stencil((X[k, 1] - y0) / h, support, kernel)
    ii = ii % nx
    if periodic_y:
        jj = jj % ny
    elif jj.min() < 0 or jj.max() >= ny:
        raise ValueError(f"marker {k}: stencil rows {jj.min()}..{jj.max()} outside [0, {ny})")
    return jj, ii, np.outer(wy, wx)


def spread_reference(X, F, out, h, x0, y0, kid, support, periodic_y):
    """Plain-numpy reference of :func:`spread` (loop over markers, outer-product stencil)."""
    kernel = delta_by_kid(kid)
    assert kernel.support == support
    ny, nx = out.shape[1], out.shape[2]
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.float64)
    acc = np.zeros(out.shape, dtype=np.float64)
    for k in range(X.shape[0]):
        jj, ii, w = _reference_stencil(X, k, h, x0, y0, support, kernel, nx, ny, periodic_y)
        w = w / h**2
        for c in range(2):
            # np.add.at accumulates repeated indices (tiny periodic grids)
            np.add.at(acc[c], (jj[:, None], ii[None, :]), F[k, c] * w)
    out += acc.astype(out.dtype)


def interpolate_reference(u, X, h, x0, y0, kid, support, periodic_y, out):
    """Plain-numpy reference of :func:`interpolate`."""
    kernel = delta_by_kid(kid)
    assert kernel.support == support
    ny, nx = u.shape[1], u.shape[2]
    X = np.asarray(X, dtype=np.float64)
    for k in range(X.shape[0]):
        jj, ii, w = _reference_stencil(X, k, h, x0, y0, support, kernel, nx, ny, periodic_y)
        for c in range(2):
            out[k, c] = np.sum(u[c][jj[:, None], ii[None, :]].astype(np.float64) * w)
