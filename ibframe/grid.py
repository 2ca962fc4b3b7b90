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
