"""Closed elastic membranes (red blood cells, platelets): tension + bending, all cells in one set.

Mechanics: Crowl & Fogelson 2010, section 3 -- the isotropic Skalak tension law (eq. 12) for red
cells, the Hookean law T = S (lambda^2 - 1) for platelets (section 3.2), and a bending energy
1/2 EB (kappa - kappa0)^2 toward the rest shape's curvature (eq. 13-16). The discrete energy and
its exact gradient are in :mod:`structures._kernels`. Default moduli: Crowl & Fogelson's Tables I and II.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from ibframe.structure import Structure

from . import _kernels
from .shapes import place, rest_shape

DYN_PER_CM = 1e-3     # N/m
DYN_CM = 1e-7         # N m

#: Crowl & Fogelson's Table I (red blood cell, Skalak) and Table II (platelet, Hooke)
RBC_DEFAULTS = dict(tension_law="skalak", shear_modulus=6e-3 * DYN_PER_CM,
                    area_modulus=5e2 * DYN_PER_CM, bending_modulus=2e-12 * DYN_CM)
PLATELET_DEFAULTS = dict(tension_law="hookean", stiffness=1e-1 * DYN_PER_CM,
                         bending_modulus=2e-11 * DYN_CM)

#: named red-cell moduli: 'seed' is Crowl & Fogelson's Table I as written (every rbc's
#: default); 'reduced' is Table I with a smaller area modulus K (4 dyn/cm, K/G = 667), the
#: smallest K whose single cell in shear is within 2 % of K = 20's in inclination, axis ratio
#: and tank-treading period (``ibframe validate rbc-stiffness``, 30 points, 150 ms; README "How
#: stiff is stiff enough"): the explicit-IB limit grows as 1 / sqrt(K), 11x at K = 4
RBC_PRESETS = {"seed": dict(RBC_DEFAULTS),
               "reduced": dict(RBC_DEFAULTS, area_modulus=4.0 * DYN_PER_CM)}


@dataclasses.dataclass(frozen=True)
class TensionLaw:
    """A membrane tension law, as the force kernel (:mod:`structures._kernels`) evaluates it:
    T(lambda) per edge from two per-marker coefficients.

    name : the scene's ``tension_law``. code : the kernel's branch. moduli : the CellParams
    fields it reads, as (c1, c2) of the kernel (None: 0). symbols : their names in the paper.
    citation : source of the law.
    """

    name: str
    code: int
    moduli: tuple
    symbols: tuple
    citation: str

    def coefficients(self, c: "CellParams") -> tuple[float, float]:
        """(c1, c2) of the kernel for cell c [N/m]."""
        return tuple(0.0 if m is None else getattr(c, m) for m in self.moduli)

    def stiffness(self, c: "CellParams") -> float:
        """Linearised stretching stiffness E [N/m] = dT/dlambda at lambda = 1 (both laws:
        T ~ E (lambda - 1) for small stretch)."""
        c1, c2 = self.coefficients(c)
        return 2.0 * (c1 + 2.0 * c2) if self.code == 0 else 2.0 * c1

    def check(self, moduli: dict) -> "str | None":
        """What is missing for the law to give any tension (a key and why), or None."""
        keys = [m for m in self.moduli if m is not None]
        if not any(moduli.get(m, 0.0) > 0 for m in keys):
            return (f"{' / '.join(keys)}: the {self.name.capitalize()} law needs "
                    + " or ".join(f"{sym} > 0" for sym in self.symbols))
        return None


#: the tension laws, by the scene's name (Crowl & Fogelson 2010, eq. 12 and section 3.2)
TENSION_LAWS = {
    "skalak": TensionLaw("skalak", 0, ("shear_modulus", "area_modulus"), ("G", "K"),
                         "Skalak et al. 1973, isotropic form: Crowl & Fogelson 2010, eq. 12"),
    "hookean": TensionLaw("hookean", 1, ("stiffness", None), ("S",),
                          "T = S (lambda^2 - 1): Crowl & Fogelson 2010, section 3.2"),
}


@dataclasses.dataclass(frozen=True)
class CellParams:
    """One cell: rest shape and moduli (SI).

    kind : 'rbc' | 'platelet' | 'ellipse'; center (x, y) [m]; angle [rad] (counter-clockwise);
    diameter [m] (rbc: 8 um, platelet: 2 um); axes (a, b) semi-axes [m] (ellipse);
    tension_law : 'skalak' | 'hookean'; shear_modulus G, area_modulus K (Skalak) [N/m];
    stiffness S (Hooke) [N/m]; bending_modulus EB [N m]; spacing : marker spacing [m].
    """

    kind: str
    center: tuple[float, float]
    spacing: float
    angle: float = 0.0
    diameter: float | None = None
    axes: tuple[float, float] | None = None
    tension_law: str = "hookean"
    shear_modulus: float = 0.0
    area_modulus: float = 0.0
    stiffness: float = 0.0
    bending_modulus: float = 0.0

    def rest_polygon(self) -> np.ndarray:
        """Rest shape (N, 2) [m] centred at the origin, unrotated."""
        shape = {"rbc": "rbc", "platelet": "circle", "ellipse": "ellipse"}[self.kind]
        return rest_shape(shape, self.spacing, diameter=self.diameter, axes=self.axes)


def _turning_angles(X: np.ndarray) -> np.ndarray:
    a = X - np.roll(X, 1, axis=0)
    b = np.roll(X, -1, axis=0) - X
    return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))


class MembraneSet(Structure):
    """All closed membranes of a scene as one structure (one force kernel call per step).

    The rest curvature comes from the cell's *reference* shape; for Crowl & Fogelson's red cells that is
    the biconcave outline (eq. 14-15), so a cell released as an ellipse relaxes toward it. The
    initial marker positions are the reference shape placed at the cell's center and angle,
    unless ``initial`` shapes are given (e.g. an ellipse relaxing to a circle).

    Parameters
    ----------
    cells : list of CellParams. Lx : periodic length in x [m].
    initial : optional list (per cell) of (N_i, 2) initial positions [m] (absolute).
    max_stretch, max_area_change : the blow-up guard's bounds (:meth:`guard`; the scene's
        ib.max_stretch and ib.max_area_change). warnings : set-up warnings (:meth:`warnings`).
    wall_repulsion : optional (range d0 [m], stiffness kappa [N/m^3], channel width [m]): every
        marker closer than d0 to the wall y = 0 or y = width is pushed back with the traction
        kappa (d0 - d) (``_kernels.wall_repulsion``; the scene's ib.wall_repulsion_range and
        ib.wall_repulsion_stiffness); None: no such force.
    """

    name = "cells"

    def __init__(self, cells, Lx: float, initial=None, max_stretch: float = 3.0,
                 max_area_change: float = 0.2, warnings=(), wall_repulsion=None):
        self._warnings = list(warnings)
        self.cells = list(cells)
        self.Lx = float(Lx)
        self.max_stretch = float(max_stretch)
        self.max_area_change = float(max_area_change)
        X0, nxt, prv, L0, th0, ell, law, c1, c2, EB, offs = [], [], [], [], [], [], [], [], [], [], [0]
        self.reference = []
        for i, c in enumerate(self.cells):
            R = c.rest_polygon()
            n = len(R)
            self.reference.append(R)
            base = offs[-1]
            idx = np.arange(n)
            nxt.append(base + (idx + 1) % n)
            prv.append(base + (idx - 1) % n)
            L = np.hypot(*(np.roll(R, -1, axis=0) - R).T)
            L0.append(L)
            th0.append(_turning_angles(R))
            ell.append(0.5 * (L + np.roll(L, 1)))
            tl = TENSION_LAWS[c.tension_law]
            k1, k2 = tl.coefficients(c)
            law.append(np.full(n, tl.code, dtype=np.int64))
            c1.append(np.full(n, k1))
            c2.append(np.full(n, k2))
            EB.append(np.full(n, c.bending_modulus))
            if initial is not None and initial[i] is not None:
                Xi = np.asarray(initial[i], dtype=float)
                if Xi.shape != (n, 2):
                    raise ValueError(f"cell {i}: initial shape has {Xi.shape} markers, "
                                     f"expected ({n}, 2)")
            else:
                Xi = place(R, c.center, c.angle)
            X0.append(Xi)
            offs.append(base + n)
        cat = (lambda v, dt=float: np.concatenate(v).astype(dt) if v else np.zeros(0, dt))
        self.nxt, self.prv = cat(nxt, np.int64), cat(prv, np.int64)
        self.L0, self.theta0, self.ell = cat(L0), cat(th0), cat(ell)
        self.law, self.c1, self.c2, self.EB = cat(law, np.int64), cat(c1), cat(c2), cat(EB)
        self.offsets = np.array(offs, dtype=np.int64)
        self._X0 = np.concatenate(X0) if X0 else np.zeros((0, 2))
        self._X0[:, 0] = np.mod(self._X0[:, 0], self.Lx)
        self._F = np.zeros_like(self._X0)
        self._work = np.empty((7, len(self._X0)))
        self._iL02 = 1.0 / self.L0 ** 2         # rest lengths are fixed
        self._area0 = self.areas(self._X0)      # the guard's reference areas
        self.wall_repulsion = None
        if wall_repulsion is not None and wall_repulsion[0] > 0:
            d0, kappa, width = (float(v) for v in wall_repulsion)
            self.wall_repulsion = (d0, kappa, width)
            self._w_rep = kappa * self.ell     # per-marker spring constant [N/m^2]

    # -- the Structure contract beyond forces ----------------------------------------------
    def body_offsets(self) -> np.ndarray:
        return self.offsets

    def warnings(self) -> list[str]:
        return list(self._warnings)

    def body_label(self, i: int) -> str:
        return f"cells[{i}] ({self.cells[i].kind})"

    def guard(self, X: np.ndarray) -> "str | None":
        """A membrane edge stretched past ``max_stretch``, or a cell whose enclosed area changed by
        more than ``max_area_change`` (one numba pass)."""
        if not len(self.cells):
            return None
        area, lam = self.areas_and_stretch(X)
        i_edge = int(np.argmax(lam))
        if lam[i_edge] > self.max_stretch:
            i = int(np.searchsorted(self.offsets, i_edge, side="right") - 1)
            return (f"{self.body_label(i)}: membrane stretched to lambda = {lam[i_edge]:.3g} > "
                    f"ib.max_stretch = {self.max_stretch:g}")
        change = np.abs(area / self._area0 - 1)
        i = int(np.argmax(change))
        if change[i] > self.max_area_change:
            return (f"{self.body_label(i)}: enclosed area changed by {100 * change[i]:.3g} % > "
                    f"ib.max_area_change = {100 * self.max_area_change:g} %")
        return None

    def stiffness(self) -> np.ndarray:
        """(n_cells,) linearised stretching stiffness E [N/m] of each membrane: 2 (G + 2K) for
        the Skalak law (Crowl & Fogelson 2010, eq. 12, linearised about the rest length),
        2 S for the Hookean T = S (lambda^2 - 1)."""
        return np.array([TENSION_LAWS[c.tension_law].stiffness(c) for c in self.cells])

    def stable_dt(self, scale: float) -> "tuple[float, int] | None":
        """dt_max = c sqrt(rho h^3 / E) of the stiffest cell (``scale`` = c sqrt(rho h^3), E
        from :meth:`stiffness`: the tension's alone; the bending modulus is left out, since the
        measured c held within 1.85-2.7 (LBM) and 7.6-8.9 (FFT) for red cells and platelets
        whose bending term EB pi^2 / ds^2 ranged from 1e-4 to 6 times E)."""
        if not len(self.cells):
            return None
        E = self.stiffness()
        if self.wall_repulsion is not None:
            # the wall's spring kappa ell_k on one marker, as the tension E that gives a chain of
            # springs E / ell its top mode 4 E / ell: E_wall = kappa ell^2 / 4 (an estimate)
            kappa = self.wall_repulsion[1]
            E = np.maximum(E, [0.25 * kappa * float(np.max(self.ell[self.cell_slice(i)])) ** 2
                               for i in range(len(self.cells))])
        i = int(np.argmax(E))
        return (scale / math.sqrt(E[i]), i) if E[i] > 0 else None

    @property
    def n_markers(self) -> int:
        return int(self.offsets[-1])

    def wall_push(self, X: np.ndarray) -> "tuple[float, int, float] | None":
        """(the walls' largest repulsion traction kappa (d0 - d) [Pa] on any marker of X (N, 2)
        [m], the cell it acts on, that marker's distance d [m] from its wall, y = 0 or the
        channel's width), or None without the repulsion or with every marker beyond its range
        d0 (``_kernels.wall_repulsion``; :meth:`ibframe.structure.Structure.wall_push`)."""
        if self.wall_repulsion is None or not len(X):
            return None
        d0, kappa, width = self.wall_repulsion
        d = np.minimum(X[:, 1], width - X[:, 1])
        k = int(np.argmin(d))
        if not d[k] < d0:
            return None
        i = int(np.searchsorted(self.offsets, k, side="right") - 1)
        return kappa * (d0 - float(d[k])), i, float(d[k])

    def cell_slice(self, i: int) -> slice:
        return slice(self.offsets[i], self.offsets[i + 1])

    def initial_positions(self) -> np.ndarray:
        return self._X0.copy()

    def _args(self):
        return (self.nxt, self.prv, self.L0, self.theta0, self.ell, self.law, self.c1, self.c2,
                self.EB, self.Lx)

    def forces(self, X: np.ndarray, t: float = 0.0, out: "np.ndarray | None" = None) -> np.ndarray:
        """(N, 2) marker forces [N/m] = -dE/dX (numba kernel), into ``out`` (C-contiguous
        float64) when given, else into a buffer reused by the next call."""
        out = self._F if out is None else out
        X = np.ascontiguousarray(X, dtype=np.float64)
        _kernels.membrane_forces(X, self.offsets, self._iL02, self.theta0, self.ell, self.law,
                                 self.c1, self.c2, self.EB, self.Lx, out, self._work)
        if self.wall_repulsion is not None:
            d0, _, width = self.wall_repulsion
            _kernels.wall_repulsion(X, self._w_rep, d0, width, out)
        return out

    def energy(self, X: np.ndarray) -> float:
        """Elastic energy per unit depth [J/m] (with the walls' repulsion, when on)."""
        E = _kernels.membrane_energy(X, *self._args())
        if self.wall_repulsion is not None:
            d0, _, width = self.wall_repulsion
            E += _kernels.wall_repulsion_energy(X, self._w_rep, d0, width)
        return E

    def areas(self, X: np.ndarray) -> np.ndarray:
        """(n_cells,) enclosed areas [m^2]: shoelace over each cell's outline made contiguous by
        summing minimum-image edges (valid for cells of any width below the box length)."""
        return self.areas_and_stretch(X)[0]

    def edge_stretch(self, X: np.ndarray) -> np.ndarray:
        """(N,) stretch lambda of every edge k -> nxt[k]."""
        return self.areas_and_stretch(X)[1]

    def areas_and_stretch(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """((n_cells,) enclosed areas [m^2], (N,) edge stretches), one numba pass
        (:func:`structures._kernels.areas_and_stretch`)."""
        area = np.empty(len(self.cells))
        lam = np.empty(self.n_markers)
        if len(self.cells):
            _kernels.areas_and_stretch(np.ascontiguousarray(X, dtype=np.float64), self.offsets,
                                       self.L0, self.Lx, area, lam)
        return area, lam

    # -- per-cell diagnostics --------------------------------------------------------------
    def unwrapped(self, X: np.ndarray, i: int) -> np.ndarray:
        """Cell i's markers made contiguous across the periodic x boundary."""
        Y = X[self.cell_slice(i)].copy()
        d = np.diff(Y[:, 0])
        d -= self.Lx * np.floor(d / self.Lx + 0.5)
        Y[1:, 0] = Y[0, 0] + np.cumsum(d)
        return Y

    def diagnostics(self, X: np.ndarray) -> dict[str, np.ndarray]:
        """Per-cell arrays: centroid (n, 2) [m], area [m^2], perimeter [m], inclination [rad]
        (major axis against +x, in (-pi/2, pi/2]), axis_ratio (major/minor of the equivalent
        ellipse from the polygon's second area moments), phase [rad] (angle of the cell's marker 0
        about the centroid: the tank-treading phase), max_stretch (largest edge lambda)."""
        n = len(self.cells)
        out = {k: np.zeros(n) for k in ("area", "perimeter", "inclination", "axis_ratio", "phase",
                                         "max_stretch")}
        out["centroid"] = np.zeros((n, 2))
        for i in range(n):
            Y = self.unwrapped(X, i)
            x, y = Y[:, 0], Y[:, 1]
            xn, yn = np.roll(x, -1), np.roll(y, -1)
            cr = x * yn - xn * y
            A = 0.5 * np.sum(cr)
            cx = np.sum((x + xn) * cr) / (6 * A)
            cy = np.sum((y + yn) * cr) / (6 * A)
            # second area moments about the centroid (polygon formulas)
            xs, ys, xns, yns = x - cx, y - cy, xn - cx, yn - cy
            crs = xs * yns - xns * ys
            Ixx = np.sum((ys ** 2 + ys * yns + yns ** 2) * crs) / 12   # int y^2 dA
            Iyy = np.sum((xs ** 2 + xs * xns + xns ** 2) * crs) / 12   # int x^2 dA
            Ixy = np.sum((xs * yns + 2 * xs * ys + 2 * xns * yns + xns * ys) * crs) / 24
            M = np.array([[Iyy, Ixy], [Ixy, Ixx]])
            w, v = np.linalg.eigh(M)
            major = v[:, 1]
            ang = math.atan2(major[1], major[0])
            if ang <= -math.pi / 2:
                ang += math.pi
            elif ang > math.pi / 2:
                ang -= math.pi
            L = np.hypot(*(np.roll(Y, -1, axis=0) - Y).T)
            sl = self.cell_slice(i)
            out["area"][i] = A
            out["perimeter"][i] = L.sum()
            out["centroid"][i] = (np.mod(cx, self.Lx), cy)
            out["inclination"][i] = ang
            out["axis_ratio"][i] = math.sqrt(max(w[1], 0) / max(w[0], 1e-300))
            out["phase"][i] = math.atan2(y[0] - cy, x[0] - cx)
            out["max_stretch"][i] = float(np.max(L / self.L0[sl]))
        return out

    def report(self, X, t, U) -> dict:
        d = self.diagnostics(X)
        return {"n_cells": len(self.cells), "max_stretch": float(np.max(d["max_stretch"]))
                if len(self.cells) else 1.0}

