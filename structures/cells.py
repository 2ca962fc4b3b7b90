"""Cells from a scene: defaults from Crowl & Fogelson's tables, and the checks made before a run."""
from __future__ import annotations

import math

import numpy as np

from ibframe.errors import SceneError

from .membrane import PLATELET_DEFAULTS, RBC_PRESETS, TENSION_LAWS, CellParams, MembraneSet
from .shapes import ellipse_curve, self_intersects, _resample_closed, place, signed_area


class CellError(SceneError):
    """A cell's set-up is impossible (message names the cell and the key)."""


#: the most markers one cell may have (a marker spacing typed in metres instead of h would
#: otherwise build an outline of millions of markers)
MAX_MARKERS_PER_CELL = 100_000


def _perimeter(c) -> float:
    """The rest outline's length [m] of scene cell ``c``, before any outline is built: pi D for
    a red cell (its biconcave outline is within 3 % of its circle) and a platelet, Ramanujan's
    formula for an ellipse."""
    if c.kind == "ellipse" and c.axes is not None:
        a, b = c.axes
        return math.pi * (3 * (a + b) - math.sqrt((3 * a + b) * (a + 3 * b)))
    return math.pi * (c.diameter or (8e-6 if c.kind == "rbc" else 2e-6))


def _label(i, c):
    return (f"cells[{i}] ({c.kind} at ({c.center[0] * 1e6:.4g}, {c.center[1] * 1e6:.4g}) um)")


def cell_params(scene, h: float) -> list[CellParams]:
    out = []
    for i, c in enumerate(scene.cells):
        if c.preset is not None and c.kind != "rbc":
            raise CellError(f"{_label(i, c)}: cells[{i}].preset: used only with kind = 'rbc' "
                            f"(a {c.kind} takes its moduli from Table II or its own keys)")
        d = dict(RBC_PRESETS[c.preset or "seed"] if c.kind == "rbc" else PLATELET_DEFAULTS)
        if c.tension_law is not None:
            d["tension_law"] = c.tension_law
        for key in ("shear_modulus", "area_modulus", "stiffness", "bending_modulus"):
            v = getattr(c, key)
            if v is not None:
                d[key] = v
        law = TENSION_LAWS[d["tension_law"]]
        for key in ("shear_modulus", "area_modulus", "stiffness"):
            if getattr(c, key) is not None and key not in law.moduli:
                raise CellError(f"{_label(i, c)}: cells[{i}].{key}: not used by the "
                                f"{law.name} tension law (it takes: "
                                f"{', '.join(m for m in law.moduli if m)}); remove it or set "
                                f"cells[{i}].tension_law")
        if c.axes is not None and c.kind != "ellipse":
            raise CellError(f"{_label(i, c)}: cells[{i}].axes: used only with kind = 'ellipse' "
                            f"(a {c.kind} takes cells[{i}].diameter)")
        if c.diameter is not None and c.kind == "ellipse":
            raise CellError(f"{_label(i, c)}: cells[{i}].diameter: not used by an ellipse "
                            f"(it takes cells[{i}].axes)")
        missing = law.check(d)
        if missing:
            raise CellError(f"{_label(i, c)}: cells[{i}].{missing}")
        if c.kind == "ellipse" and c.axes is None:
            raise CellError(f"{_label(i, c)}: cells[{i}].axes: an ellipse needs its semi-axes")
        n = _perimeter(c) / (c.marker_spacing * h)
        if n > MAX_MARKERS_PER_CELL or n < 8:
            hi = _perimeter(c) / (8 * h)
            lo = _perimeter(c) / (MAX_MARKERS_PER_CELL * h)
            raise CellError(f"{_label(i, c)}: cells[{i}].marker_spacing = {c.marker_spacing:g} "
                            f"(in units of h) gives {n:.3g} markers on its outline: must be "
                            f"from {lo:.3g} to {hi:.3g} (8 to {MAX_MARKERS_PER_CELL} markers)")
        out.append(CellParams(kind=c.kind, center=tuple(c.center), spacing=c.marker_spacing * h,
                              angle=math.radians(c.angle_deg), diameter=c.diameter,
                              axes=tuple(c.axes) if c.axes else None, **d))
    return out


def _inside(P, poly):
    """Even-odd point-in-polygon for points P (m, 2) against polygon (n, 2)."""
    x, y = P[:, 0][:, None], P[:, 1][:, None]
    xa, ya = poly[:, 0][None, :], poly[:, 1][None, :]
    xb, yb = np.roll(poly[:, 0], -1)[None, :], np.roll(poly[:, 1], -1)[None, :]
    cond = (ya > y) != (yb > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = xa + (y - ya) * (xb - xa) / (yb - ya)
    return np.sum(cond & (x < xint), axis=1) % 2 == 1


def initial_outline(c, p) -> "tuple[np.ndarray, np.ndarray, bool]":
    """(rest polygon, initial markers (N, 2) [m], whether they differ from the placed rest shape)
    of scene cell ``c`` with parameters ``p`` (:func:`cell_params`): an ``initial_axes`` cell
    starts as that ellipse, resampled to the rest shape's marker count."""
    R = p.rest_polygon()
    if c.initial_axes is not None:
        x, y = ellipse_curve(*c.initial_axes)
        return R, place(_resample_closed(x, y, len(R)), p.center, p.angle), True
    return R, place(R, p.center, p.angle), False


def _thickness(R) -> float:
    """The smallest width of a closed outline R (N, 2) over its edge directions (its minimum
    caliper width, from the convex hull's edges) [m]."""
    from scipy.spatial import ConvexHull
    H = R[ConvexHull(R).vertices]
    best = math.inf
    for a, b in zip(H, np.roll(H, -1, axis=0)):
        e = b - a
        n = np.array([-e[1], e[0]]) / max(np.hypot(*e), 1e-300)
        w = (H - a) @ n
        best = min(best, w.max() - w.min())
    return best


def _unresolved(scene, params, h: float) -> list:
    """One warning naming the cells thinner than the delta kernel's support: the regularised
    force and velocity cannot resolve their shape (they act as blobs of the kernel's width)."""
    from ibframe.delta import get_delta
    support = get_delta(scene.ib.delta).support
    thin, widths = [], {}
    for i, p in enumerate(params):
        key = (p.kind, p.spacing, p.diameter, p.axes)
        if key not in widths:
            widths[key] = _thickness(p.rest_polygon())
        if widths[key] < 0.95 * support * h:   # 5 %: a polygon is a little inside its curve
            thin.append(i)
    if not thin:
        return []
    w = min(widths[(params[i].kind, params[i].spacing, params[i].diameter, params[i].axes)]
            for i in thin)
    shown = thin if len(thin) <= 6 else thin[:6] + ["..."]
    return [f"cells{shown}: thinner than the delta kernel's support ({w * 1e6:.3g} um < "
            f"{support} h = {support * h * 1e6:.3g} um for ib.delta = '{scene.ib.delta}'): the "
            f"grid cannot resolve their shape; use domain.h <= {w / support * 1e6:.3g} um"]


#: the stiffness E [N/m] (linearised tension, ``TensionLaw.stiffness``) above which a kernel
#: without the first-moment condition holds a body back: ``ibframe validate kernel-mobility``
#: (LBM, h = 0.25 um, 1200 1/s) measured the seed's platelet (E = 2e-4 N/m) rotating at 0.911 of
#: the rigid rate with cosine4 and 0.916 with peskin4, at 10x its moduli (E = 2e-3) at 0.926
#: against 0.980, and from 100x (E = 2e-2) not at all (0.00 against 0.98)
LOCKING_STIFFNESS = 2e-3


def _held_back(scene, params) -> list:
    """One warning naming the cells stiff enough to be held back by a kernel that lacks the
    first-moment condition (:data:`LOCKING_STIFFNESS`)."""
    from ibframe.delta import get_delta
    from .membrane import TENSION_LAWS
    k = get_delta(scene.ib.delta)
    if k.first_moment_error < 1e-6:
        return []
    stiff = [i for i, p in enumerate(params)
             if TENSION_LAWS[p.tension_law].stiffness(p) >= LOCKING_STIFFNESS]
    if not stiff:
        return []
    shown = stiff if len(stiff) <= 6 else stiff[:6] + ["..."]
    return [f"cells{shown}: membranes this stiff (E >= {LOCKING_STIFFNESS:g} N/m) are held back "
            f"by ib.delta = '{k.name}', which does not interpolate linear flows exactly (first "
            f"moment error {k.first_moment_error:.2g} h): a stiff capsule in shear rotated 7 % "
            "slow at E = 2e-3 N/m and not at all from 2e-2 (ibframe validate kernel-mobility); "
            "use ib.delta = 'peskin4'"]


def build_cells(scene, h: float, Lx: float, walls: bool, width: float) -> MembraneSet:
    """A MembraneSet for ``scene.cells``; raises CellError naming the cell for an impossible
    set-up (self-intersecting rest shape, outside the domain, through a wall, overlapping)."""
    params = cell_params(scene, h)
    initial = []
    polys = []
    simple = {}            # self-intersection of each distinct rest shape, tested once
    for i, (c, p) in enumerate(zip(scene.cells, params)):
        R, Xi, moved = initial_outline(c, p)
        key = (p.kind, p.spacing, p.diameter, p.axes)
        if key not in simple:
            simple[key] = not self_intersects(R)
        if not simple[key]:
            raise CellError(f"{_label(i, c)}: the rest shape intersects itself")
        initial.append(Xi if moved else None)
        ys = Xi[:, 1]
        span_x = Xi[:, 0].max() - Xi[:, 0].min()
        if span_x >= Lx:
            raise CellError(f"{_label(i, c)}: the cell is {span_x * 1e6:.4g} um long in x, not "
                            f"shorter than the periodic domain.length = {Lx * 1e6:.4g} um (it "
                            f"would overlap its own periodic image; cells[{i}].angle_deg, "
                            "domain.length)")
        if not walls and ys.max() - ys.min() >= width:
            raise CellError(f"{_label(i, c)}: the cell is {(ys.max() - ys.min()) * 1e6:.4g} um "
                            f"across in y, not shorter than the periodic domain.width = "
                            f"{width * 1e6:.4g} um (it would overlap its own periodic image)")
        if walls and ys.max() - ys.min() > width:
            raise CellError(f"{_label(i, c)}: the cell is {(ys.max() - ys.min()) * 1e6:.4g} um "
                            f"across in y but the channel is only {width * 1e6:.4g} um wide "
                            f"(cells[{i}].angle_deg, cells[{i}].diameter)")
        if walls and (ys.min() < 0 or ys.max() > width):
            where = "below y = 0" if ys.min() < 0 else f"above y = {width * 1e6:.4g} um"
            raise CellError(f"{_label(i, c)}: cells[{i}].center: the cell reaches {where} "
                            "(through a wall or outside the domain)")
        if walls and (ys.min() < 0.5 * h or ys.max() > width - 0.5 * h):
            raise CellError(f"{_label(i, c)}: cells[{i}].center: the cell overlaps a wall (closer "
                            "than h/2)")
        if not (0 <= c.center[0] < Lx) or (not walls and not (0 <= c.center[1] < width)):
            raise CellError(f"{_label(i, c)}: cells[{i}].center: outside the domain "
                            f"[0, {Lx * 1e6:.4g}) x [0, {width * 1e6:.4g}] um")
        polys.append(Xi)
    # overlaps (with the periodic images in x, and in y without walls), bounding boxes first
    lo = np.array([P.min(axis=0) for P in polys]).reshape(-1, 2)
    hi = np.array([P.max(axis=0) for P in polys]).reshape(-1, 2)
    shifts = [(sx, sy) for sx in (-Lx, 0.0, Lx) for sy in ((0.0,) if walls else (-width, 0.0, width))]
    for i in range(len(polys)):
        for j in range(i):
            for sx, sy in shifts:
                if (lo[i, 0] > hi[j, 0] + sx or hi[i, 0] < lo[j, 0] + sx
                        or lo[i, 1] > hi[j, 1] + sy or hi[i, 1] < lo[j, 1] + sy):
                    continue
                Pj = polys[j] + np.array([sx, sy])
                if np.any(_inside(polys[i], Pj)) or np.any(_inside(Pj, polys[i])):
                    raise CellError(f"{_label(i, scene.cells[i])}: overlaps cells[{j}] "
                                    f"({scene.cells[j].kind}); move cells[{i}].center")
    coarse = [i for i, c in enumerate(scene.cells) if c.marker_spacing > 0.5]
    warn = ([f"cells{coarse}: marker_spacing above h/2: cells may leak or interpenetrate "
             "(Crowl & Fogelson 2010, section 2.2)"] if coarse else [])
    warn += _unresolved(scene, params, h)
    warn += _held_back(scene, params)
    d0 = scene.ib.wall_repulsion_range
    if d0 > 0 and not walls:
        raise CellError(f"ib.wall_repulsion_range = {d0 * 1e6:.4g} um: the domain has no walls "
                        "(domain.y_boundary = 'periodic'); leave it 0")
    if d0 > 0 and not d0 < 0.25 * width:
        raise CellError(f"ib.wall_repulsion_range = {d0 * 1e6:.4g} um: must be below a quarter "
                        f"of the channel's width ({0.25 * width * 1e6:.4g} um); about h is meant")
    rep = (d0, scene.ib.wall_repulsion_stiffness, width) if d0 > 0 else None
    return MembraneSet(params, Lx, initial=initial, max_stretch=scene.ib.max_stretch,
                       max_area_change=scene.ib.max_area_change, warnings=warn,
                       wall_repulsion=rep)
