"""IB coupling: spread Lagrangian forces to the grid, interpolate grid velocity to markers.

Discrete forms of Crowl & Fogelson 2010, eq. 8 and 9, with the delta kernel of eq. 10 (or any
registered kernel):

    f(x_ij)  = sum_k F_k  delta_h(x_ij - X_k)               (spread;   F_k [N/m], f [N/m^3])
    U_k      = sum_ij u(x_ij) delta_h(x_ij - X_k) h^2        (interpolate)

on the grid the fluid solver exposes for IB work (for a wall-bounded solver: its nodes plus the
kernel's :attr:`~ibframe.delta.DeltaKernel.wall_rows` rows beyond each wall). The two operators
are adjoint: sum_ij f.u h^2 = sum_k F_k.U_k. The numba kernels live in :mod:`ibframe._kernels`;
this class checks inputs, owns the buffers and holds the stencil compiled for its kernel.

On a staggered (MAC) grid (``staggered=True``) each component lives on its own faces: u_x and
f_x at (x0 - h/2 + i h, y0 + j h), u_y and f_y at (x0 + i h, y0 - h/2 + j h), so each component
is spread and interpolated with the stencils of its own face grid (Peskin 2002, Acta Numerica,
section 9: the same eq. 8 and 9 per component; the adjointness holds per component).
"""
from __future__ import annotations

import numba
import numpy as np

from . import _kernels
from .delta import DeltaKernel, get_delta
from .errors import SimulationError
from .grid import IBGrid


class Stencil:
    """The delta stencils of one set of marker positions (weights, first indices), from
    :meth:`IBCoupling.stencil`; reused by every spread and interpolation at those positions (the
    scheme of Crowl & Fogelson 2010 spreads and interpolates at the same X^n). Arrays as in
    :func:`ibframe._kernels.stencil_kernel`: W (2 support, N) weights, I (2, N) first indices."""

    __slots__ = ("W", "I", "n")

    def __init__(self, n: int, support: int):
        self.W, self.I = _kernels.stencil_buffers(n, support)
        self.n = n


class StaggeredStencil:
    """The stencils of one set of positions on the two face grids of a MAC grid: ``x`` (u_x's
    faces) and ``y`` (u_y's faces), each a :class:`Stencil`."""

    __slots__ = ("x", "y", "n")

    def __init__(self, sx: Stencil, sy: Stencil):
        self.x, self.y, self.n = sx, sy, sx.n


class IBCoupling:
    """Spreading and interpolation on one :class:`IBGrid` with one delta kernel.

    Parameters
    ----------
    grid : the solver's IB grid.
    delta : a registered kernel name or a :class:`DeltaKernel`.
    dtype : dtype of the Eulerian force buffer (the solver's precision).
    staggered : the solver's velocity is on a MAC grid (module docstring; the grid's nodes are
        its cell centres, and y must be periodic).
    """

    def __init__(self, grid: IBGrid, delta: "str | DeltaKernel" = "cosine4", dtype=np.float64,
                 staggered: bool = False):
        self.grid = grid
        self.staggered = bool(staggered)
        if self.staggered:
            if not grid.periodic_y:
                raise ValueError("a staggered IB grid must be periodic in y")
            # the face grids' origins: u_x half a cell left of the centres, u_y half a cell below
            self._origins = ((grid.x0 - 0.5 * grid.h, grid.y0), (grid.x0, grid.y0 - 0.5 * grid.h))
        self.delta = get_delta(delta) if isinstance(delta, str) else delta
        self.dtype = np.dtype(dtype)
        self._force = grid.zeros(2, self.dtype)
        self._stencil = _kernels.stencil_kernel(self.delta)
        self._stencils: dict = {}

    def stencil(self, X: np.ndarray, slot: int = 0) -> "Stencil | StaggeredStencil":
        """Stencils of the markers X (N, 2) [m], checked: raises SimulationError naming the first
        marker that is non-finite or whose stencil leaves the channel (walls). The result lives in
        buffer ``slot`` (0 or 1, reused across calls: a scheme that needs two sets of positions
        at once uses both). On a staggered grid, a :class:`StaggeredStencil`."""
        if X.ndim != 2 or X.shape[1] != 2:
            raise ValueError(f"marker positions must have shape (N, 2), got {X.shape}")
        X = np.ascontiguousarray(X, dtype=np.float64)
        g = self.grid
        if self.staggered:
            pair = []
            for c, (x0, y0) in enumerate(self._origins):
                st = self._buffer((slot, c), X.shape[0])
                bad = self._stencil(X, g.h, x0, y0, True, g.nx, g.ny, st.W, st.I)
                if bad >= 0:
                    self._raise_bad_marker(X, bad)
                pair.append(st)
            return StaggeredStencil(*pair)
        st = self._buffer(slot, X.shape[0])
        bad = self._stencil(X, g.h, g.x0, g.y0, g.periodic_y, g.nx, g.ny, st.W, st.I)
        if bad >= 0:
            self._raise_bad_marker(X, bad)
        return st

    def _buffer(self, key, n: int) -> Stencil:
        st = self._stencils.get(key)
        if st is None or st.n != n:
            st = self._stencils[key] = Stencil(n, self.delta.support)
        return st

    def _raise_bad_marker(self, X: np.ndarray, k: int) -> None:
        if not np.all(np.isfinite(X[k])):
            raise SimulationError(f"marker {k}: non-finite position {X[k].tolist()}", marker=k)
        lo, hi = self.grid.y_range
        raise SimulationError(f"marker {k}: y = {X[k, 1]:.6g} m is outside the channel "
                              f"[{lo:.6g}, {hi:.6g}] m", marker=k)

    def advance(self, X: np.ndarray, U: np.ndarray, dt: float,
                out: "np.ndarray | None" = None) -> np.ndarray:
        """Marker positions X + dt U (N, 2) [m], x wrapped into the periodic box. ``out`` may be
        X (update in place) or another C-contiguous float64 (N, 2) array; default a new one."""
        X = np.ascontiguousarray(X, dtype=np.float64)
        if out is None:
            out = np.empty_like(X)
        elif not (out.flags.c_contiguous and out.flags.writeable and out.dtype == np.float64
                  and out.shape == X.shape):
            raise ValueError(f"out must be a writeable C-contiguous float64 array of shape "
                             f"{X.shape}")
        _kernels.advance_markers(X, np.ascontiguousarray(U, dtype=np.float64), float(dt),
                                 self.grid.period_x, out)
        return out

    def spread(self, X: np.ndarray, F: np.ndarray, out: "np.ndarray | None" = None,
               stencil: "Stencil | None" = None) -> np.ndarray:
        """Eulerian force density of marker forces.

        X : (N, 2) marker positions [m]; F : (N, 2) marker forces [N/m] (force per unit depth).
        out : (2, ny, nx) C-contiguous buffer to fill (default: an internal buffer, overwritten).
        stencil : the stencils of X (:meth:`stencil`), computed (and checked) here if omitted.
        Returns the (2, ny, nx) force density [N/m^3].
        """
        st = self.stencil(X) if stencil is None else stencil
        out = self._force if out is None else out
        if not out.flags.c_contiguous or out.shape != (2,) + self.grid.shape:
            raise ValueError(f"out must be a C-contiguous array of shape {(2,) + self.grid.shape}")
        F = np.ascontiguousarray(F, dtype=np.float64)
        if F.shape != (st.n, 2):
            raise ValueError(f"forces must have shape ({st.n}, 2), got {F.shape}")
        g = self.grid
        args = (1.0 / (g.h * g.h), self.delta.support, False, numba.get_num_threads())
        if self.staggered:    # each component on its faces: f_x from the x stencils, f_y the y
            _kernels.spread_stencil_staggered(st.x.W, st.x.I, st.y.W, st.y.I, F, out, *args)
            return out
        _kernels.spread_stencil(st.W, st.I, F, out, *args)
        return out

    def interpolate(self, u: np.ndarray, X: np.ndarray, out: "np.ndarray | None" = None,
                    stencil: "Stencil | None" = None) -> np.ndarray:
        """Velocity at the markers.

        u : (2, ny, nx) velocity on the IB grid [m/s] (ghost rows filled by the solver).
        X : (N, 2) marker positions [m]; stencil : their stencils (:meth:`stencil`), computed
        and checked here if omitted. Returns (N, 2) [m/s].
        """
        st = self.stencil(X) if stencil is None else stencil
        u = np.ascontiguousarray(u)
        if u.shape != (2,) + self.grid.shape:
            raise ValueError(f"u must have shape {(2,) + self.grid.shape}, got {u.shape}")
        if out is None:
            out = np.empty((st.n, 2), dtype=np.float64)
        if self.staggered:    # U_x from the x-faces' stencils, U_y from the y-faces'
            _kernels.interpolate_stencil_staggered(st.x.W, st.x.I, st.y.W, st.y.I, u,
                                                   self.delta.support, out)
            return out
        _kernels.interpolate_stencil(st.W, st.I, u, self.delta.support, out)
        return out
