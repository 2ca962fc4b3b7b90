"""Grids: the physical box, and the (possibly ghost-extended) grid on which IB work happens."""
from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass(frozen=True)
class IBGrid:
    """A uniform cell-centred grid for spreading and interpolation.

    Node ``(j, i)`` sits at ``(x0 + i*h, y0 + j*h)`` [m]. Arrays on this grid have shape
    ``(ny, nx)`` per component (vector fields: ``(2, ny, nx)``), x the last axis.
    x is always periodic with period ``nx*h``; y is periodic when ``periodic_y``. The
    ``outside_rows`` rows below y = 0 and above y = width lie outside the physical domain (the
    channel): the IB spreads and interpolates there, fields and profiles leave them out. What the
    solver keeps in them is its own business.

    Attributes
    ----------
    nx, ny : node counts (ny includes the outside rows).
    h : spacing [m].
    x0, y0 : position of node (0, 0) [m].
    periodic_y : whether y wraps.
    outside_rows : rows outside the physical domain on each side.
    """

    nx: int
    ny: int
    h: float
    x0: float
    y0: float
    periodic_y: bool
    outside_rows: int = 0

    def __post_init__(self):
        if self.nx < 1 or self.ny < 1 or not self.h > 0:
            raise ValueError(f"IBGrid needs nx, ny >= 1 and h > 0, got {self.nx}, {self.ny}, {self.h}")
        if 2 * self.outside_rows >= self.ny:
            raise ValueError("IBGrid: the outside rows leave no physical rows")

    @property
    def shape(self) -> tuple[int, int]:
        return (self.ny, self.nx)

    @property
    def x(self) -> np.ndarray:
        """Node x-coordinates, shape (nx,) [m]."""
        return self.x0 + self.h * np.arange(self.nx)

    @property
    def y(self) -> np.ndarray:
        """Node y-coordinates, shape (ny,) [m] (outside rows included)."""
        return self.y0 + self.h * np.arange(self.ny)

    @property
    def interior(self) -> slice:
        """Row slice of the physical rows (the channel, without the outside rows)."""
        return slice(self.outside_rows, self.ny - self.outside_rows)

    @property
    def period_x(self) -> float:
        return self.nx * self.h

    @property
    def y_range(self) -> tuple[float, float]:
        """(ymin, ymax) [m] a marker may occupy: the walls when walled, the box when periodic."""
        if self.periodic_y:
            return (-np.inf, np.inf)
        return (self.y0 + (self.outside_rows - 0.5) * self.h, self.y0 + (self.ny - self.outside_rows - 0.5) * self.h)

    def zeros(self, ncomp: int = 2, dtype=np.float64) -> np.ndarray:
        """A zero field on this grid, shape (ncomp, ny, nx)."""
        return np.zeros((ncomp, self.ny, self.nx), dtype=dtype)


def fill_ghosts_odd(u: np.ndarray, ghost: int, wall_bottom, wall_top) -> None:
    """Fill ghost rows by odd reflection across the walls (Crowl & Fogelson 2010, section 2.4).

    The wall lies half a spacing below the first interior row (halfway bounce-back). Ghost row
    ``g - 1 - k`` is the image of interior row ``g + k``: ``u_ghost = 2 U_wall - u_image``, so an
    interpolated velocity tends to the wall's velocity at the wall (exactly, for a symmetric kernel
    whose weights sum to one).

    Parameters
    ----------
    u : (ncomp, ny, nx) array, modified in place; rows ``[0, ghost)`` and ``[ny-ghost, ny)`` are ghosts.
    ghost : number of ghost rows per side.
    wall_bottom, wall_top : sequences of ncomp wall velocity components [m/s].
    """
    if ghost == 0:
        return
    ny = u.shape[1]
    if ny >= 3 * ghost:
        # at least `ghost` interior rows: every image row is interior, so each side is one call
        w = np.empty((u.shape[0], 1, 1), dtype=u.dtype)     # 2 U_wall in u's precision, as
        w[:, 0, 0] = [2.0 * float(v) for v in wall_bottom]  # the row-by-row form rounds it
        np.subtract(w, u[:, ghost:2 * ghost][:, ::-1], out=u[:, :ghost])
        w[:, 0, 0] = [2.0 * float(v) for v in wall_top]
        np.subtract(w, u[:, ny - 2 * ghost:ny - ghost][:, ::-1], out=u[:, ny - ghost:])
        return
    # a channel thinner than the ghost rows: images of ghost rows, filled row by row, sides
    # alternating (the outer rows then reflect the freshly filled inner ones)
    for c in range(u.shape[0]):
        ub, ut = float(wall_bottom[c]), float(wall_top[c])
        for k in range(ghost):
            u[c, ghost - 1 - k, :] = 2.0 * ub - u[c, ghost + k, :]
            u[c, ny - ghost + k, :] = 2.0 * ut - u[c, ny - ghost - 1 - k, :]
