"""Random packing of cells to a target hematocrit (the scene's ``[packing]`` table).

Random sequential addition: the red cells first (largest), then the platelets; each new cell
gets a uniform random centre (x in [0, Lx), y across the channel) and orientation from the run's
generator and is kept if every one of its markers stays ``gap`` away from the walls and from the
markers of every cell placed before (x periodic), and neither cell's centre lies inside the
other. The accepted cells are returned as scene ``Cell`` entries, so the usual checks of
``structures.cells.build_cells`` (overlap, walls, self-intersection) run on them too.

The 2D hematocrit is the red cells' area fraction of the domain: n_rbc = round(Hct Lx W / A_rbc)
with A_rbc the area of the rest outline (about 14.3 um^2 for Crowl & Fogelson's 8 um cell, eq. 14-15).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ibframe.errors import SceneError
from ibframe.scene import Cell

from .cells import _inside, cell_params, initial_outline
from .shapes import place, rest_shape, signed_area


class PackingError(SceneError):
    """The packing could not place a cell (the message names it and the keys to change)."""


def _outline(kind: str, spacing: float, diameter: "float | None") -> np.ndarray:
    return rest_shape("rbc" if kind == "rbc" else "circle", spacing, diameter)


def pack_cells(scene, h: float, Lx: float, walls: bool, width: float,
               rng: np.random.Generator) -> list:
    """Cells for ``scene.packing`` (a list of ``ibframe.scene.Cell``), placed around the hand-
    listed ``scene.cells`` (at their initial outlines); draws from ``rng``. Raises PackingError
    when a cell cannot be placed in ``max_attempts`` tries (jammed, or a gap too large).

    Two outlines whose markers are all at least their marker spacing apart cannot cross (a
    crossing point lies within half a spacing of a marker of each), so the marker distance kept
    is ``max(gap, largest marker spacing)``; from a wall it is ``max(gap, h/2)``, the bound
    :func:`structures.cells.build_cells` checks."""
    pk = scene.packing
    params = cell_params(scene, h)
    gap = max(h if pk.gap is None else pk.gap, 0.5 * h, *(p.spacing for p in params))
    wall_gap = max(h if pk.gap is None else pk.gap, 0.5 * h)
    rbc = _outline("rbc", 0.5 * h, None)
    n_rbc = int(round(pk.hematocrit * Lx * width / abs(signed_area(rbc))))
    if pk.hematocrit > 0 and n_rbc == 0:
        import warnings

        from ibframe.errors import IbframeWarning
        warnings.warn(f"packing.hematocrit = {pk.hematocrit:g} rounds to 0 red cells in this "
                      f"{Lx * 1e6:.4g} x {width * 1e6:.4g} um domain (one red cell is "
                      f"{abs(signed_area(rbc)) / (Lx * width):.3g} of it); none are packed",
                      IbframeWarning, stacklevel=2)
    if walls and 2 * wall_gap >= width:
        raise SceneError(f"packing.gap = {wall_gap * 1e6:.4g} um: a cell must stay that far "
                        f"from both walls, which leaves no room in the {width * 1e6:.4g} um "
                        f"channel; packing.gap must be < {width * 1e6 / 2:.4g} um")
    if gap >= min(Lx, width):
        raise SceneError(f"packing.gap = {gap * 1e6:.4g} um: not smaller than the domain "
                        f"({Lx * 1e6:.4g} x {width * 1e6:.4g} um)")
    todo = [("rbc", None, rbc)] * n_rbc
    if pk.platelets:
        todo += [("platelet", pk.platelet_diameter,
                  _outline("platelet", 0.5 * h, pk.platelet_diameter))] * pk.platelets
    if not todo:
        return []
    # the cells placed so far (hand-listed first, at their initial outlines): centre, markers,
    # largest distance of a marker from the centre
    placed = []
    for c, p in zip(scene.cells, params):
        P = initial_outline(c, p)[1]
        c0 = np.asarray(p.center, dtype=float)
        placed.append((c0, P, float(np.max(np.hypot(*(P - c0).T)))))
    # distances with the periodic images: x always, y without walls (with walls y never wraps:
    # the tree's y period is then far larger than the channel)
    Ly = width if not walls else 4.0 * width + 4.0 * gap
    box = np.array([Lx, Ly])
    shift = np.array([0.0, 0.0 if not walls else 2.0 * width + 2.0 * gap])

    def wrapped(P):
        Q = P + shift
        return np.mod(Q, box)

    def tree():
        if not placed:
            return None
        return cKDTree(wrapped(np.concatenate([p for _, p, _ in placed])), boxsize=box)

    T = tree()
    out = []
    for n, (kind, diam, R) in enumerate(todo):
        r_out = float(np.max(np.hypot(R[:, 0], R[:, 1])))
        for _attempt in range(pk.max_attempts):
            ang = rng.uniform(0.0, 2.0 * math.pi)
            cx = rng.uniform(0.0, Lx)
            cy = rng.uniform(0.0, width) if not walls else rng.uniform(wall_gap, width - wall_gap)
            P = place(R, (cx, cy), ang)
            if walls and (P[:, 1].min() < wall_gap or P[:, 1].max() > width - wall_gap):
                continue
            if T is not None:
                # every 8th marker first: most tries are rejected, and the rejection is the
                # same (the full test only runs when the sample passes)
                Q = wrapped(P)
                if (np.isfinite(T.query(Q[::8], k=1, distance_upper_bound=gap)[0]).any()
                        or np.isfinite(T.query(Q, k=1, distance_upper_bound=gap)[0]).any()):
                    continue
                Ly_c = None if walls else width
                if any(_contains(c0, p0, r0, cx, cy, P, r_out, Lx, Ly_c) for c0, p0, r0 in placed):
                    continue
            placed.append((np.array([cx, cy]), P, r_out))
            T = tree()
            out.append(Cell(kind=kind, center=(f"{cx!r} m", f"{cy!r} m"),
                            angle_deg=math.degrees(ang),
                            diameter=None if diam is None else f"{diam!r} m",
                            preset=pk.preset if kind == "rbc" else None))
            break
        else:
            raise PackingError(
                f"packing: cell {n + 1} of {len(todo)} ({kind}) could not be placed in "
                f"{pk.max_attempts} tries (packing.max_attempts) around {len(placed)} cells "
                f"({len(scene.cells)} listed in [[cells]]); lower packing.hematocrit "
                f"({pk.hematocrit:g}), packing.platelets ({pk.platelets}) or packing.gap "
                f"({gap * 1e6:.3g} um), or change seed ({scene.seed})")
    return out


def _contains(c0, P0, r0, cx, cy, P, r_out, Lx, Ly=None) -> bool:
    """Whether the new cell (centre (cx, cy), markers P, radius r_out) and a placed one (centre c0,
    markers P0, radius r0) hold each other's centre, with the placed cell's nearest periodic image
    (x; y too when Ly is given). Only tested when they can touch: |dc| <= r0 + r_out."""
    dx = (cx - c0[0] + 0.5 * Lx) % Lx - 0.5 * Lx
    dy = cy - c0[1] if Ly is None else (cy - c0[1] + 0.5 * Ly) % Ly - 0.5 * Ly
    if math.hypot(dx, dy) > r0 + r_out:
        return False
    move = np.array([cx - dx - c0[0], cy - dy - c0[1]])   # to the image next to the new cell
    return bool(_inside(np.array([[cx, cy]]), P0 + move)[0]
                or _inside((c0 + move)[None, :], P)[0])
