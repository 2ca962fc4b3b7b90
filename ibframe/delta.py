"""Registry of regularized (discrete) delta-function kernels for the IB method.

Every kernel is a one-dimensional function ``phi(r)`` of the distance ``r`` measured in grid
spacings ``h``; the two-dimensional discrete delta function is the tensor product (Crowl &
Fogelson 2010, eq. 10, and Peskin 2002, eq. 6.6)::

    delta_h(x, y) = phi(x / h) * phi(y / h) / h**2

A kernel is defined once, here, by :func:`register_delta`:

* ``phi(r)``: the formula, a scalar function of a float written with :mod:`math` (plain Python
  that numba can also compile). :meth:`DeltaKernel.phi` evaluates it on numpy arrays (tests,
  references); the compiled stencil of :mod:`ibframe._kernels` evaluates it through
  ``weights``.
* ``weights(t)`` (optional): the whole stencil at once, ``(phi(t), phi(t - 1), ...,
  phi(t - support + 1))`` for the offset ``t = s - first`` of a marker at index coordinate ``s``
  from its first stencil node ``first = floor(s - support/2) + 1``, so ``t`` lies in
  ``[support/2 - 1, support/2)``. A kernel whose nodes share one expensive subexpression (one
  sqrt, one cos/sin pair) writes it to compute that once per marker and direction; without it the
  weights are ``phi`` node by node. Returns scalars, not an array: numba inlines a tuple-returning
  helper with no allocation and no reference counting, which in a marker loop cost more than the
  arithmetic.

The compiled stencil specialises on ``weights`` (one compilation per kernel), so adding a kernel
is one ``@register_delta`` function (here, or anywhere before the coupling is built). The tests
(``tests/test_delta.py``, ``tests/test_spread_interp.py``) are parametrised over
:data:`DELTA_KERNELS`, and also register kernels of their own.

All registered kernels satisfy the zeroth-moment condition ``sum_i phi(i - r0) = 1`` for every
shift ``r0`` and hence integrate to one. Measured discrete moment properties (shift ``r0``
sampled finely in [0, 1)):

=========  ======  =========  ==========  ======================  =============
kernel     points  sum phi=1  even = odd  first moment 0          sum phi^2
=========  ======  =========  ==========  ======================  =============
cosine4    4       yes        yes (1/2)   no (max |m1| = 0.0211)  3/8 (exact)
peskin4    4       yes        yes (1/2)   yes                     3/8
roma3      3       yes        no          yes                     1/2
=========  ======  =========  ==========  ======================  =============

(``cosine4``: the even/odd and sum-of-squares identities follow from ``cos(t) + cos(t + pi) = 0``
and ``cos^2 + sin^2 = 1``; its first moment is ``m1(r0) = 1/2 - r0 + (sin(pi r0/2) -
cos(pi r0/2))/2`` for r0 in [0, 1].)
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Callable, Dict

import numpy as np
from numba.extending import register_jitable

__all__ = [
    "DeltaKernel",
    "DELTA_KERNELS",
    "register_delta",
    "unregister_delta",
    "get_delta",
]

ScalarPhi = Callable[[float], float]
Weights = Callable[[float], tuple]

#: name -> DeltaKernel, in registration order.
DELTA_KERNELS: Dict[str, "DeltaKernel"] = {}

#: largest support :func:`register_delta` accepts (weights are a tuple of this many scalars)
MAX_SUPPORT = 16


@dataclass(frozen=True)
class DeltaKernel:
    """A registered 1D regularized delta kernel (units of grid spacing h).

    Attributes
    ----------
    name : registry key, e.g. ``"peskin4"``.
    support : number of grid nodes per direction that can receive a nonzero weight (the kernel
        vanishes for ``|r| >= support / 2``).
    description : one-line human description.
    citation : literature source with equation number.
    scalar_phi : ``phi(r)`` of one float (module docstring); numba-compilable.
    weights : ``weights(t) -> support floats`` (module docstring); numba-compilable.
    membrane_dt_factor : the explicit-IB limit with stiff membranes, relative to the 4-point
        kernels' (measured; :meth:`ibframe.model.Model.membrane_dt_limit` multiplies by it).
    """

    name: str
    support: int
    description: str
    citation: str
    scalar_phi: ScalarPhi = field(repr=False)
    weights: Weights = field(repr=False)
    membrane_dt_factor: float = 1.0

    @functools.cached_property
    def first_moment_error(self) -> float:
        """Largest |sum_j (j - r) phi(j - r)| over offsets r (grid spacings): 0 for a kernel that
        interpolates every linear field exactly (Peskin 2002's first-moment condition), about
        0.02 for the seed's cosine kernel."""
        r = np.linspace(0.0, 1.0, 201)
        j = np.arange(-self.support, self.support + 1)[:, None]
        return float(np.max(np.abs(np.sum((j - r) * self.phi(j - r), axis=0))))

    @property
    def half_width(self) -> float:
        """Radius of the support in grid spacings, ``support / 2``."""
        return 0.5 * self.support

    @property
    def wall_rows(self) -> int:
        """Grid rows a wall-bounded grid needs beyond each wall, ``floor((support + 1) / 2)``.

        With the wall half a spacing beyond the last node (halfway bounce-back), ``G`` rows
        beyond each wall and ``n`` nodes between, a marker may sit anywhere at index coordinate
        ``s`` in ``[G - 1/2, G + n - 1/2]`` (walls included). Its stencil rows are ``first ..
        first + support - 1`` with ``first = floor(s - support/2) + 1``. At the lower wall,
        ``first >= 0`` needs ``G >= ceil((support - 1)/2)``; at the upper wall,
        ``first + support - 1 <= 2 G + n - 1`` needs ``G >= floor((support + 1)/2)``, which is
        the larger. So 2 for the 4-point kernels, 2 for roma3 (1 would do at the lower wall
        only: the floor rounds towards it), 3 for a 6-point kernel.
        """
        return (self.support + 1) // 2

    def phi(self, r: np.ndarray) -> np.ndarray:
        """Evaluate the kernel at ``r`` (grid spacings, any shape); returns a float64 array."""
        r = np.asarray(r, dtype=np.float64)
        return np.asarray(_ufunc_of(self.scalar_phi)(r), dtype=np.float64)


@functools.lru_cache(maxsize=None)
def _ufunc_of(fn: ScalarPhi):
    return np.frompyfunc(fn, 1, 1)


@functools.lru_cache(maxsize=None)
def _jitable(fn: Callable, inline: str) -> Callable:
    """``fn`` made callable from numba code. ``weights`` are inlined into the caller
    (``"always"``): compiled with the stencil's fast-math flags, and vectorised with its loop.
    ``phi`` is called (``"never"``): the default weights call it per node, where inlining each
    node's branches triples the compile time for no speed. Once per function: a second
    registration of one function would give numba two typing templates for it."""
    return register_jitable(inline=inline)(fn)


@functools.lru_cache(maxsize=None)
def _weights_from_phi(phi: ScalarPhi, support: int) -> Weights:
    """``weights(t) = (phi(t), phi(t - 1), ..., phi(t - support + 1))``, written out (numba
    builds a tuple only from a fixed list of elements); once per (phi, support), so that a kernel
    registered again reuses the compiled code."""
    src = ("def weights(t):\n    return (" +
           "".join(f"phi(t - {a}.0), " for a in range(support)) + ")\n")
    namespace = {"phi": phi}
    exec(compile(src, f"<weights of {phi.__qualname__}, support {support}>", "exec"), namespace)
    return _jitable(namespace["weights"], "always")


def register_delta(
    name: str,
    support: int,
    citation: str,
    weights: "Weights | None" = None,
    description: "str | None" = None,
    membrane_dt_factor: float = 1.0,
) -> Callable[[ScalarPhi], ScalarPhi]:
    """Decorator registering the scalar ``phi(r)`` of a kernel (module docstring).

    ``phi`` takes one float (grid spacings, any sign) and returns a float, zero for
    ``|r| >= support / 2``, written with :mod:`math` so that numba can compile it. ``weights``:
    the whole stencil from one offset (module docstring); default ``phi`` node by node.
    ``description`` defaults to the first line of ``phi``'s docstring. ``membrane_dt_factor``:
    its explicit-IB limit with stiff membranes relative to the 4-point kernels'. Raises ``ValueError`` for a
    duplicate name or an invalid support. Returns ``phi`` unchanged.
    """
    if not isinstance(support, (int, np.integer)) or not 1 <= support <= MAX_SUPPORT:
        raise ValueError(f"support must be an integer in [1, {MAX_SUPPORT}], got {support!r}")
    support = int(support)

    def deco(phi: ScalarPhi) -> ScalarPhi:
        if name in DELTA_KERNELS:
            raise ValueError(f"delta kernel {name!r} is already registered")
        desc = description
        if desc is None:
            doc = (phi.__doc__ or "").strip()
            desc = doc.splitlines()[0] if doc else name
        phi_j = _jitable(phi, "never")
        w = (_weights_from_phi(phi_j, support) if weights is None
             else _jitable(weights, "always"))
        DELTA_KERNELS[name] = DeltaKernel(name=name, support=support, description=desc,
                                          citation=citation, scalar_phi=phi_j, weights=w,
                                          membrane_dt_factor=float(membrane_dt_factor))
        return phi

    return deco


def unregister_delta(name: str) -> DeltaKernel:
    """Remove kernel ``name`` from the registry and return it (``KeyError`` if absent); for tests
    that register a kernel of their own."""
    return DELTA_KERNELS.pop(name)


def get_delta(name: str) -> DeltaKernel:
    """Return the registered kernel ``name``; ``KeyError`` lists the choices."""
    try:
        return DELTA_KERNELS[name]
    except KeyError:
        avail = ", ".join(sorted(DELTA_KERNELS))
        raise KeyError(f"unknown delta kernel {name!r}; available: {avail}") from None


# ---------------------------------------------------------------------------
# cosine4
# ---------------------------------------------------------------------------

_INV_FACT = [1.0 / math.factorial(n) for n in range(19)]
# Taylor coefficients of cos and sin (module constants: numba freezes them into the code)
_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7, _C8 = (
    (-1.0) ** (n // 2) * _INV_FACT[n] for n in range(0, 18, 2))
_S0, _S1, _S2, _S3, _S4, _S5, _S6, _S7, _S8 = (
    (-1.0) ** (n // 2) * _INV_FACT[n] for n in range(1, 19, 2))
_SQRT_HALF = math.sqrt(0.5)


@register_jitable(inline="always")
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


def _weights_cosine4(t):
    """Crowl & Fogelson 2010, eq. 10, at the 4 nodes of offset t in [1, 2): with
    ``c = cos(pi t/2)``, ``q = sin(pi t/2)`` (``cos(pi (t - 1)/2) = q``, ``cos(pi (t - 2)/2) = -c``,
    ``cos(pi (t - 3)/2) = -q``) the weights are ``(1 + c, 1 + q, 1 - c, 1 - q) / 4``."""
    c, q = _cos_sin_half_pi(t)
    return 0.25 * (1.0 + c), 0.25 * (1.0 + q), 0.25 * (1.0 - c), 0.25 * (1.0 - q)


@register_delta(
    name="cosine4",
    support=4,
    citation="Crowl & Fogelson 2010, Computational model of whole blood exhibiting lateral "
    "platelet motion induced by red blood cells, eq. (10)",
    weights=_weights_cosine4,
)
def _phi_cosine4(r):
    """Cosine 4-point kernel: phi(r) = (1 + cos(pi r / 2)) / 4 for |r| < 2, else 0.

    Crowl & Fogelson 2010, eq. (10), written in units of h: ``h * delta_hat_h(x) = phi(x / h)``
    (phi(+-2) = 0, so the support is 4 nodes).
    """
    a = abs(r)
    if a < 2.0:
        return 0.25 * (1.0 + math.cos(0.5 * math.pi * a))
    return 0.0


# ---------------------------------------------------------------------------
# peskin4
# ---------------------------------------------------------------------------


def _weights_peskin4(t):
    """Peskin 2002, eq. (6.27), at the 4 nodes of offset t in [1, 2): with ``d = t - 1`` in
    [0, 1) and ``q = sqrt(1 + 4d - 4d^2)`` (the two square roots of the formula at distances
    d, 1 - d, 1 + d, 2 - d are all q) the weights are
    ``(3 - 2d - q, 3 - 2d + q, 1 + 2d + q, 1 + 2d - q) / 8``."""
    d = t - 1.0
    q = math.sqrt(1.0 + 4.0 * d - 4.0 * d * d)
    return ((3.0 - 2.0 * d - q) * 0.125, (3.0 - 2.0 * d + q) * 0.125,
            (1.0 + 2.0 * d + q) * 0.125, (1.0 + 2.0 * d - q) * 0.125)


@register_delta(
    name="peskin4",
    support=4,
    citation="Peskin 2002, The immersed boundary method, Acta Numerica 11, 479-517, "
    "Sect. 6 (Construction of delta_h), eq. (6.27)",
    weights=_weights_peskin4,
)
def _phi_peskin4(r):
    """Peskin's standard 4-point kernel (zeroth/first moments, even-odd, sum phi^2 = 3/8).

    Peskin 2002, Sect. 6, eq. (6.27)::

        phi(r) = (3 - 2|r| + sqrt(1 + 4|r| - 4 r^2)) / 8      0 <= |r| <= 1
               = (5 - 2|r| - sqrt(-7 + 12|r| - 4 r^2)) / 8    1 <= |r| <= 2
               = 0                                            2 <= |r|
    """
    a = abs(r)
    if a < 1.0:
        return (3.0 - 2.0 * a + math.sqrt(1.0 + 4.0 * a - 4.0 * a * a)) * 0.125
    if a < 2.0:
        return (5.0 - 2.0 * a - math.sqrt(-7.0 + 12.0 * a - 4.0 * a * a)) * 0.125
    return 0.0


# ---------------------------------------------------------------------------
# roma3
# ---------------------------------------------------------------------------


def _weights_roma3(t):
    """Roma, Peskin & Berger 1999, the 3-point delta, at the 3 nodes of offset t in [1/2, 3/2):
    with ``d = t - 1`` in [-1/2, 1/2) and ``q = sqrt(1 - 3 d^2)`` (the square root of every node)
    the weights are ``((2 - 3d - q) / 6, (1 + q) / 3, (2 + 3d - q) / 6)``."""
    d = t - 1.0
    q = math.sqrt(1.0 - 3.0 * d * d)
    return (2.0 - 3.0 * d - q) / 6.0, (1.0 + q) / 3.0, (2.0 + 3.0 * d - q) / 6.0


@register_delta(
    name="roma3",
    support=3,
    citation="Roma, Peskin & Berger 1999, An adaptive version of the immersed boundary "
    "method, J. Comput. Phys. 153, 509-534 (3-point delta function)",
    weights=_weights_roma3,
    # measured 2026-12-18 (2000-step bisection trials, stiff platelets S and EB x1000 at
    # h = 0.25 um, LBM): 7.2e-9 s (ellipse) and 9.1e-9 s (circle) against 2.4e-8 s for cosine4
    # and peskin4; FFT solver, circle: 3.4e-8 s against 6.7e-8 s for cosine4 (0.5): the
    # narrower kernel couples a marker to less fluid. The smaller ratio is kept.
    membrane_dt_factor=0.3,
)
def _phi_roma3(r):
    """Roma-Peskin-Berger 3-point kernel (zeroth/first moments, sum phi^2 = 1/2).

    Roma, Peskin & Berger 1999, the 3-point delta function::

        phi(r) = (1 + sqrt(1 - 3 r^2)) / 3                     |r| <= 1/2
               = (5 - 3|r| - sqrt(1 - 3 (1 - |r|)^2)) / 6      1/2 <= |r| <= 3/2
               = 0                                             3/2 <= |r|
    """
    a = abs(r)
    if a <= 0.5:
        return (1.0 + math.sqrt(1.0 - 3.0 * a * a)) / 3.0
    if a < 1.5:
        b = 1.0 - a
        return (5.0 - 3.0 * a - math.sqrt(1.0 - 3.0 * b * b)) / 6.0
    return 0.0
