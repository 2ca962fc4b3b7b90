"""Packing of cells to a target hematocrit (the scene's ``[packing]`` table).

``packing.arrangement = 'structured'`` is the seed's start (see :func:`_structured`); the
default, 'random', is random sequential addition: the red cells first (largest), then the platelets; each new cell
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
    is ``max(gap, largest marker spacing)`` (the hand-listed cells' and ``packing.marker_spacing``
    h, the placed cells'); from a wall it is ``max(gap, h/2)``, the bound
    :func:`structures.cells.build_cells` checks."""
    pk = scene.packing
    params = cell_params(scene, h)
    ms = pk.marker_spacing * h                  # the placed cells' marker spacing [m]
    gap = max(h if pk.gap is None else pk.gap, 0.5 * h, ms, *(p.spacing for p in params))
    wall_gap = max(h if pk.gap is None else pk.gap, 0.5 * h)
    n_rbc = int(round(pk.hematocrit * Lx * width
                      / abs(signed_area(_outline("rbc", 0.5 * h, None)))))
    rbc = _outline("rbc", ms, None)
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
                  _outline("platelet", ms, pk.platelet_diameter))] * pk.platelets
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

    def clashes(T, P, cx, cy, r_out) -> bool:
        """Whether a new cell (markers P, centre (cx, cy), radius r_out) comes within the gap
        of the markers in tree T, or holds or sits in a placed cell's centre."""
        if T is None:
            return False
        # every 8th marker first: most tries are rejected, and the rejection is the same (the
        # full test only runs when the sample passes)
        Q = wrapped(P)
        if (np.isfinite(T.query(Q[::8], k=1, distance_upper_bound=gap)[0]).any()
                or np.isfinite(T.query(Q, k=1, distance_upper_bound=gap)[0]).any()):
            return True
        Ly_c = None if walls else width
        return any(_contains(c0, p0, r0, cx, cy, P, r_out, Lx, Ly_c) for c0, p0, r0 in placed)

    T = tree()
    if pk.arrangement == "structured":
        return _structured(scene, todo, placed, T, clashes, gap, wall_gap, Lx, width, walls,
                           rng)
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
            if clashes(T, P, cx, cy, r_out):
                continue
            placed.append((np.array([cx, cy]), P, r_out))
            T = tree()
            out.append(_cell_entry(kind, diam, cx, cy, ang, pk.preset, pk.marker_spacing))
            break
        else:
            raise PackingError(
                f"packing: cell {n + 1} of {len(todo)} ({kind}) could not be placed in "
                f"{pk.max_attempts} tries (packing.max_attempts) around {len(placed)} cells "
                f"({len(scene.cells)} listed in [[cells]]); lower packing.hematocrit "
                f"({pk.hematocrit:g}), packing.platelets ({pk.platelets}) or packing.gap "
                f"({gap * 1e6:.3g} um), or change seed ({scene.seed}); packing.arrangement = "
                f"'structured' packs denser")
    return out


def _cell_entry(kind, diam, cx, cy, ang, preset, marker_spacing=0.5) -> Cell:
    return Cell(kind=kind, center=(f"{cx!r} m", f"{cy!r} m"), angle_deg=math.degrees(ang),
                diameter=None if diam is None else f"{diam!r} m",
                preset=preset if kind == "rbc" else None, marker_spacing=marker_spacing)


def lattices(n: int, extent, gap: float, Lx: float, height: float) -> list:
    """Columns and rows (nc, nr) of the staggered slot lattices that hold ``n`` cells of bounding
    box ``extent`` = (ex, ey) [m] at rest orientation in an Lx x height strip: nc nr >= n slots
    of Lx/nc x height/nr, each at least the box plus ``gap``; best first: the larger the smaller
    relative slack (x or y), the more room jitter has both ways. Empty when none fits."""
    ex, ey = extent
    found = []
    for nc in range(1, int(Lx // (ex + gap)) + 1):
        for nr in range(-(-n // nc), int(height // (ey + gap)) + 1):
            sx, sy = Lx / nc, height / nr
            if sy < (ey + gap) * (1 + 1e-9) or sx < (ex + gap) * (1 + 1e-9):
                continue                 # no slack: round-off could refuse even the rest angle
            found.append((-min((sx - ex - gap) / ex, (sy - ey - gap) / ey), nc, nr))
    return [(nc, nr) for _, nc, nr in sorted(found)]


def _structured(scene, todo, placed, hand, clashes, gap, wall_gap, Lx, width, walls,
                rng) -> list:
    """The seed's structured start (Crowl & Fogelson 2010, section 4.2): the cells of ``todo``
    in the slots of a staggered lattice (odd rows shifted half a slot; :func:`lattices`, the
    first with enough slots free of the hand-listed cells), the
    platelets' slots one per band of rows so that they start spread evenly across the channel,
    the red cells' slots drawn at random among the rest. Each cell is turned by up to
    ``packing.angle_jitter_deg`` (less where the slot is too tight) and moved at random inside
    its slot less gap/2 on every side, so two cells' markers are always at least ``gap`` apart;
    hand-listed cells (``placed``; ``hand`` the tree of their markers, or None) are avoided by the
    random packing's own test, ``clashes`` (a slot they block is swapped for a free one)."""
    pk = scene.packing
    y0 = wall_gap if walls else 0.0
    height = width - 2.0 * wall_gap if walls else width
    extent = np.max([np.ptp(R, axis=0) for _, _, R in todo], axis=0)
    n = len(todo)
    # hand-listed markers block the slots they come within the gap of; the first lattice with
    # enough free slots left is taken
    Ph = np.concatenate([p for _, p, _ in placed]) if placed else np.zeros((0, 2))
    for nc, nr in lattices(n, extent, gap, Lx, height):
        sx, sy = Lx / nc, height / nr
        free = np.ones((nr, nc), dtype=bool)
        for row in range(nr):
            dx = (Ph[:, 0] - (0.5 + 0.5 * (row % 2)) * sx) % Lx
            col = np.floor(dx / sx + 0.5).astype(int) % nc   # nearest slot centre in the row
            dy = Ph[:, 1] - y0 - (row + 0.5) * sy
            if not walls:                                      # y periodic: nearest image
                dy = (dy + 0.5 * width) % width - 0.5 * width
            near = ((np.abs(dy) <= 0.5 * sy + gap)
                    & (np.abs((dx - col * sx + 0.5 * Lx) % Lx - 0.5 * Lx) <= 0.5 * sx + gap))
            free[row, col[near]] = False
            # a marker near a slot edge blocks the neighbour too
            edge = near & (np.abs((dx - col * sx + 0.5 * Lx) % Lx - 0.5 * Lx) > 0.5 * sx - gap)
            side = np.sign((dx - col * sx + 0.5 * Lx) % Lx - 0.5 * Lx).astype(int)
            free[row, (col[edge] + side[edge]) % nc] = False
        if free.sum() >= n:
            break
    else:
        raise PackingError(
            f"packing: {n} cells ({extent[0] * 1e6:.3g} x {extent[1] * 1e6:.3g} um each, "
            f"packing.gap = {gap * 1e6:.3g} um) do not fit a lattice of slots in the "
            f"{Lx * 1e6:.4g} x {height * 1e6:.4g} um free strip"
            + (f" beside the {len(placed)} cells listed in [[cells]]" if placed else "")
            + f"; lower packing.hematocrit ({pk.hematocrit:g}), packing.platelets "
            f"({pk.platelets}) or packing.gap")
    kinds = [k for k, _, _ in todo]
    n_pl = kinds.count("platelet")
    slot_of = [None] * n
    for k, i in enumerate(j for j, kind in enumerate(kinds) if kind == "platelet"):
        row = min(nr - 1, int((k + rng.uniform()) * nr / n_pl))
        rows = sorted(range(nr), key=lambda r: abs(r - row))
        row = next(r for r in rows if free[r].any())
        col = rng.choice(np.flatnonzero(free[row]))
        free[row, col] = False
        slot_of[i] = (row, col)
    others = [i for i in range(n) if slot_of[i] is None]
    cand = np.flatnonzero(free.ravel())
    for i, s in zip(others, rng.choice(cand, size=len(others), replace=False)):
        slot_of[i] = divmod(int(s), nc)
        free.flat[s] = False
    max_ang = math.radians(pk.angle_jitter_deg)
    out = []
    for i, (kind, diam, R) in enumerate(todo):
        row, col = slot_of[i]
        for _swap in range(nr * nc):
            xs = (col + 0.5 + 0.5 * (row % 2)) * sx
            ys = y0 + (row + 0.5) * sy
            for attempt in range(pk.max_attempts):
                a = max_ang * (1.0 - (attempt + 1) / pk.max_attempts)   # 0 on the last try
                ang = rng.uniform(-a, a) if a > 0 else 0.0
                Q = place(R, (0.0, 0.0), ang)
                lo, hi = Q.min(axis=0), Q.max(axis=0)
                xr = (xs - 0.5 * sx + 0.5 * gap - lo[0], xs + 0.5 * sx - 0.5 * gap - hi[0])
                yr = (ys - 0.5 * sy + 0.5 * gap - lo[1], ys + 0.5 * sy - 0.5 * gap - hi[1])
                if xr[0] > xr[1] or yr[0] > yr[1]:
                    continue
                cx, cy = rng.uniform(*xr), rng.uniform(*yr)
                P = Q + (cx, cy)
                if clashes(hand, P, cx, cy, float(np.max(np.hypot(*Q.T)))):
                    continue
                out.append(_cell_entry(kind, diam, cx % Lx, cy, ang, pk.preset,
                                       pk.marker_spacing))
                break
            else:
                if not free.any():
                    raise PackingError(
                        f"packing: cell {i + 1} of {n} ({kind}): its slot is blocked by the "
                        f"cells listed in [[cells]] and no slot is left; lower "
                        f"packing.hematocrit ({pk.hematocrit:g}) or packing.platelets "
                        f"({pk.platelets})")
                s = int(rng.choice(np.flatnonzero(free.ravel())))
                free.flat[s] = False
                row, col = divmod(s, nc)
                continue
            break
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
