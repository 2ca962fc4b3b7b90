"""4-wide row operations on flat float arrays, written as LLVM vector IR (numba intrinsics).

LLVM does not vectorise the 4 x 4 stencil of one marker by itself: the loads and stores of one
stencil row are adjacent, but numba's arrays carry no aliasing information, so it cannot prove
that rows do not overlap. The row update and the row gather of the 4-point kernels are therefore
written here as ``<4 x double>`` operations.

Every operation reads or writes 4 adjacent elements per row, for 4 rows ``stride`` elements
apart, starting at flat element offset ``p`` of a C-contiguous float32 or float64 array (any
number of dimensions; offsets count elements of the flattened array). float32 data are widened
to float64, computed, and rounded when stored, as a scalar loop over the same elements would.
No bounds checks: callers pass only stencils that lie inside the array.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

__all__ = ["axpy4x4", "axpy4x4_one", "dot4x4", "prefetch_rows4"]

_I32 = ir.IntType(32)


def _vec4_setup(context, builder, arrty, arrv):
    """(data pointer, element vector type, double vector type, element size in bytes)."""
    ary = context.make_array(arrty)(context, builder, arrv)
    elt = context.get_data_type(arrty.dtype)
    return (ary.data, ir.VectorType(elt, 4), ir.VectorType(ir.DoubleType(), 4),
            arrty.dtype.bitwidth // 8)


def _vec4_of(builder, vals):
    """<4 x double> of four scalars."""
    v = ir.Constant(ir.VectorType(ir.DoubleType(), 4), ir.Undefined)
    for i, x in enumerate(vals):
        v = builder.insert_element(v, x, ir.Constant(_I32, i))
    return v


def _vec4_splat(builder, x):
    """<4 x double> with x in every lane."""
    v = builder.insert_element(ir.Constant(ir.VectorType(ir.DoubleType(), 4), ir.Undefined), x,
                               ir.Constant(_I32, 0))
    return builder.shuffle_vector(v, v, ir.Constant(ir.VectorType(_I32, 4), [0, 0, 0, 0]))


def _vec4_row_ptr(builder, data, p, stride, b, vt):
    """Pointer (as a vt vector) to row b: flat element offset p + b * stride."""
    off = builder.add(p, builder.mul(stride, ir.Constant(stride.type, b)))
    return builder.bitcast(builder.gep(data, [off]), vt.as_pointer())


def _float_array(arr):
    return isinstance(arr, types.Array) and arr.dtype in (types.float32, types.float64)


@intrinsic
def axpy4x4(typingctx, arr, p, q, stride, a, c, wx0, wx1, wx2, wx3, wy0, wy1, wy2, wy3):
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
        scaled = (builder.fmul(_vec4_splat(builder, a), wx),
                  builder.fmul(_vec4_splat(builder, c), wx))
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
def axpy4x4_one(typingctx, arr, p, stride, a, wx0, wx1, wx2, wx3, wy0, wy1, wy2, wy3):
    """arr[p + b*stride + i] += a * wx_i * wy_b for b, i in 0..3: one force component (a
    staggered grid spreads each component with its own stencil). The same operations per
    element as :func:`axpy4x4`, so the same bits."""
    if not _float_array(arr):
        return None
    f8 = types.float64
    sig = types.void(arr, types.intp, types.intp, f8, f8, f8, f8, f8, f8, f8, f8, f8)

    def codegen(context, builder, signature, args):
        arrv, p, stride, a = args[:4]
        data, vt, dvt, size = _vec4_setup(context, builder, signature.args[0], arrv)
        v = builder.fmul(_vec4_splat(builder, a), _vec4_of(builder, args[4:8]))
        for b in range(4):
            wyb = _vec4_splat(builder, args[8 + b])
            ptr = _vec4_row_ptr(builder, data, p, stride, b, vt)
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
def dot4x4(typingctx, arr, p, stride, wx0, wx1, wx2, wx3, wy0, wy1, wy2, wy3):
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
def prefetch_rows4(typingctx, arr, p, q, stride):
    """Prefetch the 4-element rows ``p + b*stride`` and ``q + b*stride``, b = 0..3, of a flat
    float array for reading (llvm.prefetch: a hint, never a fault, so an offset outside the
    array is harmless)."""
    if not _float_array(arr):
        return None
    sig = types.void(arr, types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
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
