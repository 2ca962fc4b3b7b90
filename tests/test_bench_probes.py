"""Tests of the benchmark's memory-traffic probes (validation.bench._kernels) against numpy."""

import numpy as np

from validation.bench import _kernels as K


def test_probes_match_numpy():
    """The floor probes of ``ibframe bench coupled`` (one part: no races) against numpy: 4 x 4
    stencil sums with all weights 1/4 at the fast-path offsets; wrapping stencils skipped."""
    rng = np.random.default_rng(7)
    ny, nx, n = 13, 11, 60
    I = np.stack([rng.integers(-1, nx, n), rng.integers(0, ny - 2, n)])
    P = K.fast_offsets(I, 4, nx, ny)
    ok = (I[0] >= 0) & (I[0] + 4 <= nx) & (I[1] + 4 <= ny)
    assert np.array_equal(P >= 0, ok) and np.array_equal(P[ok], I[1, ok] * nx + I[0, ok])
    assert np.all(K.fast_offsets(I, 3, nx, ny) == -1)        # only the 4-point fast path
    F = rng.standard_normal((n, 2))
    out = rng.standard_normal((2, ny, nx))
    ref = out.copy()
    for k in np.flatnonzero(ok):
        ref[:, I[1, k]:I[1, k] + 4, I[0, k]:I[0, k] + 4] += F[k][:, None, None] / 16
    K.probe_scatter4(P, F, out, 1)
    assert np.abs(out - ref).max() < 1e-14
    u = rng.standard_normal((2, ny, nx))
    U = np.full((n, 2), np.nan)
    K.probe_gather4(P, u, U)
    for k in range(n):
        want = (u[:, I[1, k]:I[1, k] + 4, I[0, k]:I[0, k] + 4].sum(axis=(1, 2)) / 16 if ok[k]
                else np.zeros(2))
        assert np.abs(U[k] - want).max() < 1e-14
    K.probe_clear(out)
    assert not out.any()
    X = rng.standard_normal((n, 2))
    A = rng.standard_normal((3, n))
    Fs = np.full((n, 2), np.nan)
    K.probe_stream_forces(X, A[0], A[1], A[2], Fs)
    want = X.sum(axis=1) + A.sum(axis=0)
    assert np.abs(Fs - want[:, None]).max() < 1e-13
    B = np.full((10, n), np.nan)
    K.probe_stream_stencil(X, B)
    assert np.abs(B - X.sum(axis=1)).max() < 1e-14


def test_kernels_that_inline_the_vector_intrinsics_name_their_source():
    """numba recompiles a cached kernel only when its own file changes: the kernels that inline
    ibframe/_vec4.py carry its digest, so an edit there must touch them too (else they would
    keep running the intrinsics as first compiled)."""
    import hashlib
    from pathlib import Path

    import ibframe._kernels as core

    src = Path(core.__file__).with_name("_vec4.py").read_bytes()
    assert core.VEC4_SHA256 == hashlib.sha256(src).hexdigest()[:16], (
        "ibframe/_vec4.py changed: update VEC4_SHA256 in ibframe/_kernels.py")
