"""Tests of the regularized delta-kernel registry (ibframe.delta).

Generic tests take the ``kernel`` fixture, parametrised over the whole registry plus the kernels
of ``EXTRA_KERNELS``, which a test registers for its own duration (through
``register_delta`` / ``unregister_delta``, as a user adding a kernel would): so a new kernel is
exercised the day it is added, and adding one is shown to be one definition. Kernel-specific
discrete moment properties live in ``PROPERTIES`` (measured values, see the ibframe.delta
docstring); a kernel missing from that table fails ``test_properties_documented``.
"""

import contextlib
import dataclasses
import math
import zlib

import numba
import numpy as np
import pytest

from ibframe._kernels_reference import stencil_first
from ibframe.delta import (DELTA_KERNELS, DeltaKernel, get_delta, register_delta,
                           unregister_delta)


def _phi_hat2(r):
    """Test kernel: the 2-point linear hat, phi(r) = 1 - |r| for |r| < 1 (linear interpolation)."""
    a = abs(r)
    if a < 1.0:
        return 1.0 - a
    return 0.0


def _phi_cosine6(r):
    """Test kernel: a 6-point cosine, phi(r) = (1 + cos(pi r / 3)) / 6 for |r| < 3."""
    a = abs(r)
    if a < 3.0:
        return (1.0 + math.cos(math.pi * a / 3.0)) / 6.0
    return 0.0


#: kernels registered only while a test runs: name -> (support, phi); no fast weights, so the
#: compiled stencil derives them from phi
EXTRA_KERNELS = {"hat2": (2, _phi_hat2), "cosine6": (6, _phi_cosine6)}


@contextlib.contextmanager
def registered(name):
    """Kernel ``name`` of EXTRA_KERNELS in the registry for the duration of the block."""
    support, phi = EXTRA_KERNELS[name]
    register_delta(name, support=support, citation="test kernel (tests/test_delta.py)")(phi)
    try:
        yield get_delta(name)
    finally:
        unregister_delta(name)


@pytest.fixture(params=list(DELTA_KERNELS) + list(EXTRA_KERNELS))
def kernel(request):
    """Every registered kernel, and each of EXTRA_KERNELS registered for the test."""
    name = request.param
    if name in DELTA_KERNELS:
        yield DELTA_KERNELS[name]
    else:
        with registered(name) as k:
            yield k


def seed(kernel):
    """A per-kernel random seed (stable across runs)."""
    return zlib.crc32(kernel.name.encode()) % 1000


# shifts r0 in [0, 1) (fine set, includes 0 and 0.5 exactly)
R0 = np.linspace(0.0, 1.0, 4001)[:-1]

# Measured discrete properties.  even_odd: sum over even nodes == sum over odd
# nodes == 1/2.  first_moment: sum (i - r0) phi(i - r0) == 0.  sum_sq: value of
# sum phi(i - r0)^2 when it is independent of r0, else None.
PROPERTIES = {
    "cosine4": dict(even_odd=True, first_moment=False, sum_sq=3.0 / 8.0),
    "peskin4": dict(even_odd=True, first_moment=True, sum_sq=3.0 / 8.0),
    "roma3": dict(even_odd=False, first_moment=True, sum_sq=0.5),
    "hat2": dict(even_odd=False, first_moment=True, sum_sq=None),
    "cosine6": dict(even_odd=True, first_moment=False, sum_sq=0.25),
}


def _nodes(kernel):
    """Integer node offsets generously covering the support for r0 in [0, 1)."""
    w = int(math.ceil(kernel.half_width)) + 2
    return np.arange(-w, w + 2)[:, None]


def _weights(kernel):
    i = _nodes(kernel)
    return i, kernel.phi(i - R0[None, :])


# --------------------------------------------------------------------- registry


def test_registry_contents():
    assert {"cosine4", "peskin4", "roma3"} <= set(DELTA_KERNELS)
    assert get_delta("cosine4").support == 4
    assert get_delta("peskin4").support == 4
    assert get_delta("roma3").support == 3
    assert not set(EXTRA_KERNELS) & set(DELTA_KERNELS)     # the test kernels were unregistered


def test_get_delta_unknown_lists_names():
    with pytest.raises(KeyError) as exc:
        get_delta("no-such-kernel")
    msg = str(exc.value)
    for name in DELTA_KERNELS:
        assert name in msg


def test_delta_kernel_is_frozen():
    k = get_delta("peskin4")
    with pytest.raises(dataclasses.FrozenInstanceError):
        k.support = 6  # type: ignore[misc]
    assert [f.name for f in dataclasses.fields(DeltaKernel)] == [
        "name", "support", "description", "citation", "scalar_phi", "weights",
        "membrane_dt_factor"]


def test_metadata(kernel):
    assert kernel.description and kernel.citation
    assert kernel.phi(np.zeros(3)).shape == (3,) and kernel.phi(np.zeros(3)).dtype == np.float64


def test_register_rejects_duplicates_and_bad_support():
    with pytest.raises(ValueError, match="already registered"):
        register_delta("cosine4", support=4, citation="x")(_phi_hat2)
    for bad in (0, -1, 2.0, 17):
        with pytest.raises(ValueError, match="support"):
            register_delta("bad", support=bad, citation="x")
    assert "bad" not in DELTA_KERNELS


def test_register_and_unregister_round_trip():
    before = dict(DELTA_KERNELS)
    with registered("hat2") as k:
        assert get_delta("hat2") is k and k.support == 2
        assert k.description.startswith("Test kernel: the 2-point linear hat")
    assert DELTA_KERNELS == before
    with pytest.raises(KeyError):
        unregister_delta("hat2")
    with registered("hat2") as again:                 # registering the same definition again
        assert again.weights is k.weights               # reuses its (compiled) weights


# ---------------------------------------------------------------- ghost rows


@pytest.mark.parametrize("name,rows", [("cosine4", 2), ("peskin4", 2), ("roma3", 2),
                                       ("hat2", 1), ("cosine6", 3)])
def test_wall_rows_values(name, rows):
    """2 for the 4-point kernels (the LBM's two ghost rows), 2 for roma3, 3 for a 6-point kernel,
    1 for a 2-point kernel."""
    with contextlib.ExitStack() as stack:
        k = get_delta(name) if name in DELTA_KERNELS else stack.enter_context(registered(name))
        assert k.wall_rows == rows


def test_wall_rows_is_the_fewest_that_hold_every_stencil(kernel):
    """With G = wall_rows rows beyond each wall (wall half a spacing beyond the last node), every
    marker from one wall to the other, walls included, has its stencil rows on the grid; with
    G - 1 some marker does not."""
    S = kernel.support
    n = 7                                          # nodes between the walls

    def all_inside(G):
        s = np.concatenate([np.linspace(G - 0.5, G + n - 0.5, 20_001), [G - 0.5, G + n - 0.5]])
        first = stencil_first(s, S)
        return bool(np.all(first >= 0) and np.all(first + S - 1 <= 2 * G + n - 1))

    G = kernel.wall_rows
    assert all_inside(G)
    assert not all_inside(G - 1)


# ---------------------------------------------------------------- generic tests


def test_partition_of_unity(kernel):
    _, w = _weights(kernel)
    np.testing.assert_allclose(w.sum(axis=0), 1.0, rtol=0, atol=1e-14)


def test_stencil_captures_all_weight(kernel):
    """The `support` nodes first .. first+support-1 carry the whole unit mass."""
    s = np.linspace(-3.0, 3.0, 6001)  # marker positions in index units
    first = stencil_first(s, kernel.support)
    idx = first[:, None] + np.arange(kernel.support)[None, :]
    total = kernel.phi(s[:, None] - idx).sum(axis=1)
    np.testing.assert_allclose(total, 1.0, rtol=0, atol=1e-14)


def test_support_and_symmetry(kernel):
    hw = kernel.half_width
    outside = np.concatenate([np.linspace(hw, hw + 5, 501), [hw, 1e3, np.inf]])
    assert np.all(kernel.phi(outside) == 0.0)
    assert np.all(kernel.phi(-outside) == 0.0)
    inside = np.linspace(0.0, hw, 2001)[:-1]
    vals = kernel.phi(inside)
    assert np.all(vals > 0.0)
    assert np.all(np.isfinite(vals))
    np.testing.assert_array_equal(kernel.phi(-inside), vals)


def test_continuous_integral_is_one(kernel):
    x = np.linspace(-kernel.half_width - 1, kernel.half_width + 1, 400_001)
    assert abs(np.trapezoid(kernel.phi(x), x) - 1.0) < 1e-9


def test_weights_equal_phi_node_by_node(kernel):
    """The one-call-per-stencil weight formulas (the kernel's ``weights``, or phi node by node)
    equal phi at the nodes first .. first + support - 1, for offsets t = s - first covering
    [support/2 - 1, support/2) (evaluated in Python: the identities, not the compilation)."""
    S = kernel.support
    t = np.concatenate([np.linspace(0.5 * S - 1, 0.5 * S, 4001)[:-1],
                        np.random.default_rng(seed(kernel)).uniform(0.5 * S - 1, 0.5 * S, 2000)])
    got = np.array([kernel.weights(float(x)) for x in t])
    assert got.shape == (len(t), S)
    ref = kernel.phi(t[:, None] - np.arange(S)[None, :])
    np.testing.assert_allclose(got, ref, rtol=0, atol=4e-16)


def test_numba_phi_matches_numpy(kernel):
    """The formula compiled by numba (as the stencil inlines it) equals its Python evaluation."""
    phi = kernel.scalar_phi

    @numba.njit
    def compiled(r, out):
        for k in range(r.shape[0]):
            out[k] = phi(r[k])

    r = np.linspace(-kernel.half_width - 1, kernel.half_width + 1, 10_001)
    got = np.empty_like(r)
    compiled(r, got)
    np.testing.assert_allclose(got, kernel.phi(r), rtol=0, atol=2e-16)


def test_properties_documented(kernel):
    assert kernel.name in PROPERTIES, (
        f"add the measured moment properties of {kernel.name!r} to PROPERTIES")


# ------------------------------------------------------- kernel-specific moments


def _props(kernel):
    if kernel.name not in PROPERTIES:
        pytest.fail(f"no PROPERTIES entry for {kernel.name!r}")
    return PROPERTIES[kernel.name]


def test_even_odd(kernel):
    i, w = _weights(kernel)
    even = w[(i[:, 0] % 2) == 0].sum(axis=0)
    odd = w[(i[:, 0] % 2) == 1].sum(axis=0)
    dev = np.max(np.abs(even - 0.5))
    if _props(kernel)["even_odd"]:
        assert dev < 1e-14
        np.testing.assert_allclose(odd, 0.5, rtol=0, atol=1e-14)
    else:
        # roma3: even sum ranges over [1/3, 2/3] (max deviation 1/6, measured); hat2: [0, 1]
        assert dev > 0.1


def test_first_moment(kernel):
    i, w = _weights(kernel)
    m1 = ((i - R0[None, :]) * w).sum(axis=0)
    if _props(kernel)["first_moment"]:
        np.testing.assert_allclose(m1, 0.0, rtol=0, atol=1e-14)
    else:
        assert np.max(np.abs(m1)) > 1e-3


def test_cosine4_first_moment_closed_form():
    """cosine4 first moment is NOT zero: m1 = 1/2 - r0 + (sin t - cos t)/2, t = pi r0/2.

    Measured max |m1| = 0.021088 (near r0 = 0.213, and antisymmetrically near
    0.787); m1 vanishes at r0 = 0, 1/2, 1.
    """
    k = get_delta("cosine4")
    i, w = _weights(k)
    m1 = ((i - R0[None, :]) * w).sum(axis=0)
    t = 0.5 * np.pi * R0
    np.testing.assert_allclose(m1, 0.5 - R0 + 0.5 * (np.sin(t) - np.cos(t)), rtol=0, atol=1e-14)
    assert abs(np.max(np.abs(m1)) - 0.021088) < 1e-5


def test_sum_of_squares(kernel):
    _, w = _weights(kernel)
    sq = (w * w).sum(axis=0)
    expected = _props(kernel)["sum_sq"]
    if expected is None:
        assert np.ptp(sq) > 0.1                    # hat2: (1 - r0)^2 + r0^2, from 1/2 to 1
        return
    np.testing.assert_allclose(sq, expected, rtol=0, atol=1e-14)


def test_specific_values():
    np.testing.assert_allclose(get_delta("cosine4").phi(np.array([0.0, 1.0, 2.0])),
                               [0.5, 0.25, 0.0], atol=1e-16)
    np.testing.assert_allclose(get_delta("peskin4").phi(np.array([0.0, 1.0, 2.0])),
                               [0.5, 0.25, 0.0], atol=1e-16)
    np.testing.assert_allclose(get_delta("roma3").phi(np.array([0.0, 0.5, 1.0, 1.5])),
                               [2.0 / 3.0, 0.5, 1.0 / 6.0, 0.0], atol=1e-16)
