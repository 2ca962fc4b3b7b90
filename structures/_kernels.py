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
bending term is the discrete form of 1/2 EB (kappa - kappa0)^2 (seed eq. 13 and 16; its
continuum force d/dq (T t + b n) is what these forces approximate).
x is periodic with period ``Lx``: edge vectors use the minimum image.
"""
import math

import numba as nb
import numpy as np


_JIT = dict(cache=True, error_model="numpy")   # no zero-division checks: they stop vectorising

# Taylor coefficients of atan(v) = sum_n (-1)^n v^(2n+1) / (2n+1), |v| <= tan(pi/16)
_A0, _A1, _A2, _A3, _A4, _A5, _A6, _A7, _A8, _A9, _A10, _A11 = (
    (-1.0) ** n / (2 * n + 1) for n in range(12))
_HALF_PI = 0.5 * math.pi


@nb.njit(inline="always", **_JIT)
def _atan2(y, x):
    """atan2(y, x) in (-pi, pi] without a libm call (so that loops over markers vectorise).

    theta = 2 atan(t), t = tan(theta/2) = y / (r + x) = (r - x) / y (the form without
    cancellation); |t| > 1 folds by atan(t) = sign(t) pi/2 - atan(1/t); two half-angle steps
    atan(u) = 2 atan(u / (1 + sqrt(1 + u^2))) bring |v| below tan(pi/16) = 0.199, where 12 terms
    of the Taylor series leave < 1e-19. Measured against numpy.arctan2: <= 5 ulp
    (tests/test_membrane.py). atan2(0, 0) = 0.
    """
    r = math.sqrt(x * x + y * y)
    num = y if x >= 0.0 else r - x          # t = num / den
    den = r + x if x >= 0.0 else y
    big = abs(num) > abs(den)               # only for x < 0, where num > 0: sign(t) = sign(y)
    u = (-den / num) if big else num / den  # one division for both cases
    u = u if r > 0.0 else 0.0
    base = math.copysign(_HALF_PI, den) if big else 0.0
    w = u / (1.0 + math.sqrt(1.0 + u * u))
    v = w / (1.0 + math.sqrt(1.0 + w * w))
    z = v * v
    p = (((((((((((_A11 * z + _A10) * z + _A9) * z + _A8) * z + _A7) * z + _A6) * z + _A5) * z
              + _A4) * z + _A3) * z + _A2) * z + _A1) * z + _A0)
    return 2.0 * (base + 4.0 * v * p)


@nb.njit(inline="always", **_JIT)
def _edge_terms(xa, ya, xb, yb, iL02, law, c1, c2, Lx, iLx):
    """Edge a -> b (minimum image in x): (dx, dy, 1/|d|^2, T(lambda)/|d|), T the tension law
    (Skalak, seed eq. 12, when law == 0; Hooke, section 3.2, is the same formula with K = 0);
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


@nb.njit(parallel=True, **_JIT)
def membrane_forces(X, offsets, iL02, theta0, ell, law, c1, c2, EB, Lx, out, work):
    """out[k] = -dE/dX_k (N/m per depth) for all markers (energy: module docstring).

    X : (N, 2) [m]; offsets : (n_cells + 1,) int64, cell c's ring is markers
    offsets[c] .. offsets[c+1]-1 in order (so nxt[k] = k + 1 and prv[k] = k - 1 within a ring);
    per marker iL02 = 1 / L0^2 [1/m^2] and theta0, ell, law, c1, c2, EB as in the module
    docstring; Lx [m] the period in x; out : (N, 2) [N/m], overwritten; work : (5, N) scratch.

    Parallel over cells, three passes per cell (no races: a cell writes only its own entries):
    (1) per edge k -> k+1 its vector b_k, 1/|b_k|^2 and T_k/|b_k|; (2) per vertex the bending
    moment m_k = EB/ell_k (theta_k - theta0_k), theta_k the turning angle from b_{k-1} to b_k;
    (3) per marker the gather
        F_k = T_k t_k - T_{k-1} t_{k-1} - [m_{k-1} pa - m_k (pa + pb) + m_{k+1} pb],
    pa = perp(b_{k-1})/|b_{k-1}|^2, pb = perp(b_k)/|b_k|^2. Loops over a ring's interior have
    unit stride (the ring's wrap-around is done apart), so LLVM vectorises them.
    """
    bx = work[0]
    by = work[1]
    il2 = work[2]
    tn = work[3]
    m = work[4]
    iLx = 1.0 / Lx
    for c in nb.prange(offsets.shape[0] - 1):
        s = offsets[c]
        e = offsets[c + 1]
        if e - s < 3:
            for k in range(s, e):
                out[k, 0] = 0.0
                out[k, 1] = 0.0
            continue
        for k in range(s, e - 1):
            bx[k], by[k], il2[k], tn[k] = _edge_terms(X[k, 0], X[k, 1], X[k + 1, 0], X[k + 1, 1],
                                                      iL02[k], law[k], c1[k], c2[k], Lx, iLx)
        k = e - 1
        bx[k], by[k], il2[k], tn[k] = _edge_terms(X[k, 0], X[k, 1], X[s, 0], X[s, 1], iL02[k],
                                                  law[k], c1[k], c2[k], Lx, iLx)
        m[s] = EB[s] / ell[s] * (_turn(bx[e - 1], by[e - 1], bx[s], by[s]) - theta0[s])
        for k in range(s + 1, e):
            m[k] = EB[k] / ell[k] * (_turn(bx[k - 1], by[k - 1], bx[k], by[k]) - theta0[k])
        out[s, 0], out[s, 1] = _vertex_force(bx[e - 1], by[e - 1], bx[s], by[s], tn[e - 1],
                                             tn[s], il2[e - 1], il2[s], m[e - 1], m[s], m[s + 1])
        for k in range(s + 1, e - 1):
            out[k, 0], out[k, 1] = _vertex_force(bx[k - 1], by[k - 1], bx[k], by[k], tn[k - 1],
                                                 tn[k], il2[k - 1], il2[k], m[k - 1], m[k],
                                                 m[k + 1])
        k = e - 1
        out[k, 0], out[k, 1] = _vertex_force(bx[k - 1], by[k - 1], bx[k], by[k], tn[k - 1], tn[k],
                                             il2[k - 1], il2[k], m[k - 1], m[k], m[s])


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
