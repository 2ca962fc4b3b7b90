"""Numba kernel of closed-membrane forces, with a plain-numpy reference and the discrete energy.

All membranes of a scene are one marker array X (N, 2) [m] with index arrays: ``nxt[k]`` and
``prv[k]`` (the neighbours on k's ring), per edge k -> nxt[k] its rest length ``L0[k]`` [m],
per vertex k its rest turning angle ``theta0[k]`` and dual rest length ``ell[k]`` [m]
(= (L0[prv] + L0[k]) / 2), and per marker the moduli of its cell: ``law[k]`` (0 Skalak, 1 Hooke),
``c1[k]``, ``c2[k]`` [N/m] (Skalak: G, K; Hooke: S, unused) and ``EB[k]`` [N m].

Discrete energy (per unit depth, J/m), the exact negative gradient of which is the force:

    E = sum_edges L0 W(lambda)  +  sum_vertices 1/2 (EB / ell) (theta - theta0)^2

with lambda = |X_nxt - X_k| / L0, W' = T the 1D tension law:
    Skalak (Crowl & Fogelson 2010, eq. 12)  T = (l^2 - 1)(G + K l^2 (l^2 + 1)),
                                            W = G (l^3/3 - l + 2/3) + K (l^7/7 - l^3/3 + 4/21)
    Hooke  (Crowl & Fogelson 2010, sec. 3.2) T = S (l^2 - 1),  W = S (l^3/3 - l + 2/3)
and theta the signed turning angle at a vertex (theta / ell the discrete curvature kappa), so the
bending term is the discrete form of 1/2 EB (kappa - kappa0)^2 (Crowl & Fogelson 2010, eq. 13 and 16; its
continuum force d/dq (T t + b n) is what these forces approximate).
x is periodic with period ``Lx``: edge vectors use the minimum image.
"""
import math

import numba as nb
import numpy as np


# no zero-division checks (they stop vectorising); fused multiply-add and x / y as x * (1 / y)
# allowed (measured 161 -> 138 us on Crowl & Fogelson's 40 % scene; forces change by round-off only,
# 1e-15 of the largest), never 'nnan' / 'ninf' (non-finite markers must stay visible)
_JIT = dict(cache=True, error_model="numpy", fastmath={"contract", "arcp"})

# atan(u) = u P(u^2) on |u| <= tan(pi/8): P interpolates atan(sqrt(z))/sqrt(z) at 11 Chebyshev
# nodes of [0, tan(pi/8)^2] (computed in 40-digit arithmetic; max error 1 ulp of atan)
_P = (1.0, -0.3333333333332844, 0.1999999999885511, -0.14285714180976467, 0.11111106180455946,
      -0.09090773074808414, 0.07689953496306857, -0.06640233930429408, 0.056883492268090106,
      -0.04348052215716462, 0.021135373157693246)
_P0, _P1, _P2, _P3, _P4, _P5, _P6, _P7, _P8, _P9, _P10 = _P
_TAN_PI8 = math.tan(math.pi / 8)
_QUARTER_PI = 0.25 * math.pi
_HALF_PI = 0.5 * math.pi


@nb.njit(inline="always", **_JIT)
def _atan2(y, x):
    """atan2(y, x) in [-pi, pi] without a libm call (so that loops over markers vectorise).

    With lo = min(|x|, |y|), hi = max(|x|, |y|): phi0 = atan(lo / hi) in [0, pi/4], reduced to
    pi/4 + atan((lo - hi) / (lo + hi)) when lo / hi > tan(pi/8) -- one division either way --
    and atan(u) = u P(u^2) on |u| <= tan(pi/8) (``_P``). Then phi = pi/2 - phi0 if |y| > |x|,
    pi - phi if x < 0, with the sign of y. Measured against numpy.arctan2: <= 3 ulp
    (tests/test_membrane.py). atan2(0, 0) = 0.
    """
    ax = abs(x)
    ay = abs(y)
    lo = min(ax, ay)
    hi = max(ax, ay)
    mid = lo > _TAN_PI8 * hi
    num = lo - hi if mid else lo
    den = lo + hi if mid else hi
    u = num / den if den > 0.0 else 0.0
    z = u * u
    p = ((((((((((_P10 * z + _P9) * z + _P8) * z + _P7) * z + _P6) * z + _P5) * z + _P4) * z
             + _P3) * z + _P2) * z + _P1) * z + _P0)
    phi = (_QUARTER_PI if mid else 0.0) + u * p
    phi = _HALF_PI - phi if ay > ax else phi
    phi = math.pi - phi if x < 0.0 else phi
    return math.copysign(phi, y)


@nb.njit(inline="always", **_JIT)
def _edge_terms(xa, ya, xb, yb, iL02, law, c1, c2, Lx, iLx):
    """Edge a -> b (minimum image in x): (dx, dy, 1/|d|^2, T(lambda)/|d|), T the tension law
    (Skalak, Crowl & Fogelson 2010, eq. 12, when law == 0; Hooke, section 3.2, is the same formula with K = 0);
    iL02 = 1 / L0^2, iLx = 1 / Lx (one division per edge)."""
    dx = xb - xa
    dx -= Lx * math.floor(dx * iLx + 0.5)
    dy = yb - ya
    l2 = dx * dx + dy * dy
    il = 1.0 / math.sqrt(l2)
    lam2 = l2 * iL02
    K = c2 if law == 0 else 0.0
    T = (lam2 - 1.0) * (c1 + K * lam2 * (lam2 + 1.0))
    return dx, dy, il * il, T * il


@nb.njit(inline="always", **_JIT)
def _turn(ax, ay, bx, by):
    """Signed turning angle from edge a to edge b."""
    return _atan2(ax * by - ay * bx, ax * bx + ay * by)


@nb.njit(inline="always", **_JIT)
def _vertex_force(ax, ay, cx, cy, tp, tk, ia, ib, mp, mk, mq):
    """Force on the vertex between edge a (incoming) and edge c (outgoing); perp(v) = (-vy, vx)."""
    fx = tk * cx - tp * ax
    fy = tk * cy - tp * ay
    gx = mp * (-ay * ia) - mk * (-ay * ia - cy * ib) + mq * (-cy * ib)
    gy = mp * (ax * ia) - mk * (ax * ia + cx * ib) + mq * (cx * ib)
    return fx - gx, fy - gy


# The loops over a ring's interior are separate functions over slices of the cell: there LLVM
# vectorises them (4 markers per instruction); written inside the parallel loop, or with indices
# k - 1 that numba must wrap, they stay scalar. Outputs are 1D (a store into a 2D array row
# counts as a possible dependence).

@nb.njit(**_JIT)
def _edges(Xc, iL02, bx, by, il2, tn, law, c1, c2, Lx, iLx, n):
    """Edge terms of edges j -> j + 1, j < n, of one cell (see :func:`_edge_terms`)."""
    for j in range(n):
        bx[j], by[j], il2[j], tn[j] = _edge_terms(Xc[j, 0], Xc[j, 1], Xc[j + 1, 0], Xc[j + 1, 1],
                                                  iL02[j], law, c1, c2, Lx, iLx)


@nb.njit(**_JIT)
def _moments(ax, ay, bx, by, theta0, ell, m, EB, n):
    """Bending moments m[j] = EB / ell[j] (turn(a_j, b_j) - theta0[j]), j < n."""
    for j in range(n):
        m[j] = EB / ell[j] * (_turn(ax[j], ay[j], bx[j], by[j]) - theta0[j])


@nb.njit(**_JIT)
def _vertices(ax, ay, bx, by, ta, tb, ia, ib, mp, mk, mq, fx, fy, n):
    """Vertex forces (see :func:`_vertex_force`), j < n."""
    for j in range(n):
        fx[j], fy[j] = _vertex_force(ax[j], ay[j], bx[j], by[j], ta[j], tb[j], ia[j], ib[j],
                                     mp[j], mk[j], mq[j])


@nb.njit(**_JIT)
def _interleave(fx, fy, flat, n):
    """flat[2 j] = fx[j], flat[2 j + 1] = fy[j], j < n (the forces into a cell's rows of the
    (N, 2) output; as a function over slices the stores vectorise)."""
    for j in range(n):
        flat[2 * j] = fx[j]
        flat[2 * j + 1] = fy[j]


@nb.njit(parallel=True, **_JIT)
def membrane_forces(X, offsets, iL02, theta0, ell, law, c1, c2, EB, Lx, out, work):
    """out[k] = -dE/dX_k (N/m per depth) for all markers (energy: module docstring).

    X : (N, 2) [m], C-contiguous; offsets : (n_cells + 1,) int64, cell c's ring is markers
    offsets[c] .. offsets[c+1]-1 in order (so nxt[k] = k + 1 and prv[k] = k - 1 within a ring);
    per marker iL02 = 1 / L0^2 [1/m^2] and theta0, ell, law, c1, c2, EB as in the module
    docstring (law, c1, c2, EB are read at a cell's first marker: constant per cell); Lx [m]
    the period in x; out : (N, 2) [N/m], C-contiguous, overwritten; work : (7, N) scratch.

    Parallel over cells, three passes per cell (no races: a cell writes only its own entries):
    (1) per edge k -> k+1 its vector b_k, 1/|b_k|^2 and T_k/|b_k|; (2) per vertex the bending
    moment m_k = EB/ell_k (theta_k - theta0_k), theta_k the turning angle from b_{k-1} to b_k;
    (3) per marker the gather
        F_k = T_k t_k - T_{k-1} t_{k-1} - [m_{k-1} pa - m_k (pa + pb) + m_{k+1} pb],
    pa = perp(b_{k-1})/|b_{k-1}|^2, pb = perp(b_k)/|b_k|^2. The interior of each pass is a
    vectorised loop (``_edges``, ``_moments``, ``_vertices``); the ring's wrap-around is done apart.
    """
    iLx = 1.0 / Lx
    flat = out.reshape(-1)          # (2 N,): x, y of each marker in turn
    for c in nb.prange(offsets.shape[0] - 1):
        s = offsets[c]
        e = offsets[c + 1]
        n = e - s
        if n < 3:
            for k in range(s, e):
                out[k, 0] = 0.0
                out[k, 1] = 0.0
            continue
        Xc = X[s:e]
        bx = work[0, s:e]
        by = work[1, s:e]
        il2 = work[2, s:e]
        tn = work[3, s:e]
        m = work[4, s:e]
        fx = work[5, s:e]
        fy = work[6, s:e]
        lw, a1, a2, eb = law[s], c1[s], c2[s], EB[s]
        _edges(Xc, iL02[s:e], bx, by, il2, tn, lw, a1, a2, Lx, iLx, n - 1)
        j = n - 1
        bx[j], by[j], il2[j], tn[j] = _edge_terms(Xc[j, 0], Xc[j, 1], Xc[0, 0], Xc[0, 1],
                                                  iL02[s + j], lw, a1, a2, Lx, iLx)
        m[0] = eb / ell[s] * (_turn(bx[j], by[j], bx[0], by[0]) - theta0[s])
        _moments(bx[:j], by[:j], bx[1:], by[1:], theta0[s + 1:e], ell[s + 1:e], m[1:], eb, j)
        fx[0], fy[0] = _vertex_force(bx[j], by[j], bx[0], by[0], tn[j], tn[0], il2[j], il2[0],
                                     m[j], m[0], m[1])
        _vertices(bx[:j - 1], by[:j - 1], bx[1:j], by[1:j], tn[:j - 1], tn[1:j], il2[:j - 1],
                  il2[1:j], m[:j - 1], m[1:j], m[2:], fx[1:j], fy[1:j], j - 1)
        fx[j], fy[j] = _vertex_force(bx[j - 1], by[j - 1], bx[j], by[j], tn[j - 1], tn[j],
                                     il2[j - 1], il2[j], m[j - 1], m[j], m[0])
        _interleave(fx, fy, flat[2 * s:2 * e], n)


@nb.njit(parallel=True, **_JIT)
def wall_repulsion(X, w, d0, width, out):
    """out[k, 1] += w[k] (max(d0 - y_k, 0) - max(d0 - (width - y_k), 0)): the short-range push of
    the channel walls y = 0 and y = width on every marker closer than d0 [m], the negative
    gradient of E = sum_k 1/2 w_k [max(d0 - y_k, 0)^2 + max(d0 - (width - y_k), 0)^2].

    X : (N, 2) [m]; w : (N,) [N/m^2] (kappa ell_k: the stiffness kappa [N/m^3] times the marker's
    rest dual length, so the traction does not change with the marker density); out : (N, 2)
    [N/m], added to. Not in Crowl & Fogelson 2010 (their walls reach no marker before it is on
    the halfway bounce-back line, section 2.4): a harmonic contact force standing for the
    lubrication film between a cell and the wall that a grid of spacing h cannot resolve.
    Parallel over markers (each writes its own entries).
    """
    for k in nb.prange(X.shape[0]):
        y = X[k, 1]
        out[k, 1] += w[k] * (max(d0 - y, 0.0) - max(d0 - (width - y), 0.0))


def wall_repulsion_reference(X, w, d0, width):
    """Plain-numpy reference of :func:`wall_repulsion`: the (N, 2) force alone [N/m]."""
    F = np.zeros_like(X)
    F[:, 1] = w * (np.maximum(d0 - X[:, 1], 0.0) - np.maximum(d0 - (width - X[:, 1]), 0.0))
    return F


def wall_repulsion_energy(X, w, d0, width):
    """Energy [J/m] of :func:`wall_repulsion`, plain numpy."""
    return float(np.sum(0.5 * w * (np.maximum(d0 - X[:, 1], 0.0) ** 2
                                   + np.maximum(d0 - (width - X[:, 1]), 0.0) ** 2)))


@nb.njit(parallel=True, **_JIT)
def areas_and_stretch(X, offsets, L0, Lx, area, lam):
    """Per cell c the enclosed area area[c] [m^2] and per edge k -> nxt[k] its stretch
    lam[k] = |X_nxt - X_k| / L0[k] (the blow-up guard's quantities), in one pass per cell.

    X : (N, 2) [m]; offsets, L0, Lx as in :func:`membrane_forces`; area : (n_cells,), lam : (N,),
    overwritten. The area is the shoelace sum over minimum-image edges d_k taken relative to the
    cell's first marker, r_k = d_first + ... + d_{k-1}: A = 1/2 sum_k r_k x d_k (valid for cells of
    any width below the box length). Plain-numpy reference: :func:`areas_reference`,
    :func:`edge_stretch_reference`."""
    iLx = 1.0 / Lx
    for c in nb.prange(offsets.shape[0] - 1):
        s = offsets[c]
        e = offsets[c + 1]
        rx = 0.0
        ry = 0.0
        A = 0.0
        for k in range(s, e):
            kn = k + 1 if k + 1 < e else s
            dx = X[kn, 0] - X[k, 0]
            dx -= Lx * math.floor(dx * iLx + 0.5)
            dy = X[kn, 1] - X[k, 1]
            A += rx * dy - ry * dx
            rx += dx
            ry += dy
            lam[k] = math.sqrt(dx * dx + dy * dy) / L0[k]
        area[c] = 0.5 * A


def edge_stretch_reference(X, nxt, L0, Lx):
    """Plain-numpy reference of the stretch in :func:`areas_and_stretch`."""
    d = _min_image(X[nxt] - X, Lx)
    return np.hypot(d[:, 0], d[:, 1]) / L0


def areas_reference(X, nxt, offsets, Lx):
    """Plain-numpy reference of the areas in :func:`areas_and_stretch` (cumulative sums)."""
    if offsets.shape[0] < 2:
        return np.zeros(0)
    d = _min_image(X[nxt] - X, Lx)
    c = np.cumsum(d, axis=0)
    start = np.repeat(offsets[:-1], np.diff(offsets))
    base = np.where(start[:, None] > 0, c[np.maximum(start - 1, 0)], 0.0)
    r = c - base - d          # position of marker k relative to its cell's first marker
    cr = r[:, 0] * d[:, 1] - r[:, 1] * d[:, 0]
    return 0.5 * np.add.reduceat(cr, offsets[:-1])


def _min_image(d, Lx):
    d = d.copy()
    d[:, 0] -= Lx * np.floor(d[:, 0] / Lx + 0.5)
    return d


def _W(law, lam, c1, c2):
    return np.where(law == 0,
                    c1 * (lam ** 3 / 3 - lam + 2 / 3) + c2 * (lam ** 7 / 7 - lam ** 3 / 3 + 4 / 21),
                    c1 * (lam ** 3 / 3 - lam + 2 / 3))


def membrane_energy(X, nxt, prv, L0, theta0, ell, law, c1, c2, EB, Lx):
    """Discrete energy E [J/m] (module docstring), plain numpy."""
    b = _min_image(X[nxt] - X, Lx)          # edge k -> nxt[k]
    a = _min_image(X - X[prv], Lx)          # edge prv[k] -> k
    lam = np.hypot(b[:, 0], b[:, 1]) / L0
    theta = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    return float(np.sum(L0 * _W(law, lam, c1, c2))
                 + np.sum(0.5 * EB / ell * (theta - theta0) ** 2))


def membrane_forces_reference(X, nxt, prv, L0, theta0, ell, law, c1, c2, EB, Lx):
    """Plain-numpy reference of :func:`membrane_forces` (scatter form over edges and vertices)."""
    F = np.zeros_like(X)
    b = _min_image(X[nxt] - X, Lx)
    lb = np.hypot(b[:, 0], b[:, 1])
    lam = lb / L0
    l2 = lam ** 2
    T = np.where(law == 0, (l2 - 1) * (c1 + c2 * l2 * (l2 + 1)), c1 * (l2 - 1))
    t = b / lb[:, None]
    np.add.at(F, np.arange(len(X)), T[:, None] * t)
    np.add.at(F, nxt, -T[:, None] * t)
    a = _min_image(X - X[prv], Lx)
    la2 = np.sum(a * a, axis=1)
    lb2 = lb ** 2
    theta = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    m = EB / ell * (theta - theta0)
    pa = np.stack([-a[:, 1], a[:, 0]], axis=1) / la2[:, None]
    pb = np.stack([-b[:, 1], b[:, 0]], axis=1) / lb2[:, None]
    np.add.at(F, prv, -m[:, None] * pa)
    np.add.at(F, np.arange(len(X)), m[:, None] * (pa + pb))
    np.add.at(F, nxt, -m[:, None] * pb)
    return F
