"""A mobility preconditioner for the linearly implicit IB step (``ib.scheme = "implicit"``).

The implicit step solves (I - dt M J) d = d_e for the markers' displacement d, with M = S* L S
the markers' mobility through one fluid step (spread, fluid response, interpolate; Crowl &
Fogelson 2010, eq. 8 / 9 for S and S*) and J = dF/dX the structure forces' Jacobian (see
:class:`ibframe.stepping.LinearlyImplicitScheme`). Its stiff modes are the membrane's short
waves: J grows like k^2 with the wavenumber k along the membrane, M falls like 1/k (the 2D
Stokeslet's long range) down to the kernel's width, so no local or scalar approximation of M
captures them (measured: a scalar self-mobility and mobilities truncated at 1-4 h do not
converge). This preconditioner keeps M's long range within each body:

    P = blockdiag_b (I - dt M_b J_b)

with J_b the body's block of J (assembled exactly by coloured central differences: a body's
forces couple markers at most ``bandwidth`` apart along it, measured, not assumed) and M_b its
markers' exact mobility, assembled from the fluid's grid Green's function (:class:`GridMobility`:
two fluid responses, once per run). P is refreshed every ``ib.preconditioner_refresh`` steps.
Interactions between bodies are left out of P (the Krylov method, on the exact operator, picks
them up). Bodies larger than ``MAX_BLOCK`` markers (a long wall) are split into consecutive
chunks. The preconditioner is the substructure of the classical Stokesian-dynamics / boundary-
integral block preconditioners, applied here to the IB system of Newren, Fogelson, Guy & Kirby
2007 (J. Comput. Phys. 222); Ceniceros, Fisher & Roma 2009 (J. Comput. Phys. 228) discuss why
the IB system's conditioning grows with stiffness and dt.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.sparse

#: largest block [markers] factorised densely
MAX_BLOCK = 600
#: largest force coupling along a body that is assembled (a body coupling further is treated as
#: coupling this far: the preconditioner stays a preconditioner)
MAX_BANDWIDTH = 8


class GridMobility:
    """The markers' mobility through one fluid step, from the fluid's grid Green's function.

    For a fluid step that is translation invariant on a periodic grid (the FFT solver in Stokes
    mode: one FFT Stokes solve; exact) or whose response is compact (the LBM: one step moves
    populations one node, so a table taken in the middle of the channel holds away from the
    walls and from a state far from rest, which is enough for a preconditioner) the response L to a force density is a discrete convolution,
    L f (node a) = sum_b G(a - b) f(b), so one response per force component to a unit force at one
    node tabulates G (2, 2, ny, nx) [m/s per N/m^3] over the whole box, exactly. With spreading
    and interpolation (Crowl & Fogelson 2010, eq. 8 and 9: weights w_k(a) = phi phi of marker k
    at node a) the mobility between markers k and l is then

        M_kl = (1 / h^2) sum_a sum_b w_k(a) w_l(b) G(a - b)        [m/s per N/m]

    assembled for a block of markers as W G_UU W^T / h^2 over the nodes U their stencils touch
    (W: (n, |U|) weights, G_UU gathered from the table): no approximation, the kernel's
    dependence on each marker's sub-grid position included (a table of marker offsets that
    drops it measured 0.7 % wrong on a red cell's block and left the preconditioned system as
    ill-conditioned as before: the stiff short waves sit where M is small)."""

    #: on a grid with walls the table is taken at a node in the middle and used everywhere: it
    #: must be compact (the LBM's one-step response reaches a node or two), its part farther
    #: than a quarter of the grid's rows from the source below this fraction of the whole
    COMPACT = 1e-12

    def __init__(self, coupling, response):
        g = coupling.grid
        self.coupling = coupling
        self.support = coupling.delta.support
        self.h = g.h
        self.shape = (g.ny, g.nx)
        j0, i0 = g.ny // 2, g.nx // 2
        self.G = np.empty((2, 2, g.ny, g.nx))
        for c in range(2):
            f = g.zeros(2)
            f[c, j0, i0] = 1.0
            u = np.asarray(response(f))
            for r in range(2):   # G[r, c][dj, di]: response at offset (dj, di) from the source
                self.G[r, c] = np.roll(u[r], (-j0, -i0), axis=(0, 1))
        if not g.periodic_y:
            dj = np.abs((np.arange(g.ny) + g.ny // 2) % g.ny - g.ny // 2)
            far = float(np.abs(self.G[:, :, dj > g.ny // 4]).sum())
            if far > self.COMPACT * float(np.abs(self.G).sum()):
                raise ValueError("the mobility preconditioner needs a fluid response that is "
                                 "translation invariant on a periodic grid (the FFT solver) or "
                                 "compact (the LBM's one step); this one reaches "
                                 f"{far / np.abs(self.G).sum():.2g} of its weight beyond a "
                                 "quarter of the grid")

    def block(self, stencil, lo: int, hi: int) -> np.ndarray:
        """Dense (2n, 2n) mobility [m/s per N/m] of markers lo..hi-1 of ``stencil`` (from
        :meth:`ibframe.coupling.IBCoupling.stencil`; on a staggered grid each component's
        stencils on its own faces), rows/columns in ravel order (2 k + component)."""
        ny, nx = self.shape
        n = hi - lo
        # per component the weights (n, |U|) over the nodes U its stencils touch: one set on a
        # collocated grid, each component's own faces on a staggered one (the table G is in
        # array-index offsets, which is translation invariant on both)
        pair = (stencil.x, stencil.y) if hasattr(stencil, "x") else (stencil, stencil)
        sides = [self._weights(st.W[:, lo:hi], st.I[:, lo:hi]) for st in pair]
        M = np.empty((n, 2, n, 2))
        for r in range(2):
            Wr, (rj, ri) = sides[r]
            for c in range(2):
                Wc, (cj, ci) = sides[c]
                flat = ((rj[:, None] - cj[None, :]) % ny) * nx + (ri[:, None] - ci[None, :]) % nx
                H = Wr @ self.G[r, c].ravel()[flat]            # (n, |U_c|)
                M[:, r, :, c] = (Wc @ H.T).T
        return M.reshape(2 * n, 2 * n) / (self.h * self.h)

    def _weights(self, W, I):
        """(sparse (n, |U|) weights, (rows, columns) of the nodes U) of the stencils W, I."""
        S = self.support
        ny, nx = self.shape
        n = W.shape[1]
        a = np.arange(S)
        cols = (I[0][:, None] + a[None, :]) % nx                      # (n, S)
        rows = (I[1][:, None] + a[None, :]) % ny
        node = (rows[:, :, None] * nx + cols[:, None, :]).reshape(n, S * S)
        wgt = (W[S:].T[:, :, None] * W[:S].T[:, None, :]).reshape(n, S * S)
        U, inv = np.unique(node, return_inverse=True)
        Wd = scipy.sparse.csr_matrix((wgt.ravel(), (np.repeat(np.arange(n), S * S),
                                                    inv.ravel())), shape=(n, U.size))
        return Wd, (U // nx, U % nx)


def body_ranges(structures) -> list:
    """[(start, stop, cyclic)] marker ranges of every body of a StructureSet (cyclic: a closed
    curve -- every body with more than 2 markers is treated as possibly closed; the bandwidth
    measurement decides what couples)."""
    out = []
    for i, s in enumerate(structures.structures):
        base = structures.offsets[i]
        off = np.asarray(s.body_offsets())
        for a, b in zip(off[:-1], off[1:]):
            out.append((int(base + a), int(base + b)))
    return out


def _cyclic_distance(n: int, a: np.ndarray, b: int) -> np.ndarray:
    d = np.abs(a - b)
    return np.minimum(d, n - d)


class BlockMobilityPreconditioner:
    """P^{-1} for the implicit IB system (see the module docstring): ``update(X, forces, dt)``
    assembles and factorises P at positions X (N, 2) [m]; ``solve(r)`` applies P^{-1} to a flat
    (2N,) vector. ``forces(X)`` returns the (N, 2) structure forces [N/m]; ``step`` [m] is the
    central-difference displacement."""

    def __init__(self, mobility: GridMobility, ranges, max_block: int = MAX_BLOCK):
        self.mobility = mobility
        self.ranges = list(ranges)
        self.max_block = int(max_block)
        self.bandwidth = None
        self.factors = []
        self.assembly_force_calls = 0

    def _measure_bandwidth(self, X, forces, step):
        """Largest index distance (cyclic within a body) at which a body's forces respond to one
        marker's move, over all bodies (one marker moved per body, both components)."""
        bw = 0
        for c in range(2):
            V = np.zeros_like(X)
            for a, b in self.ranges:
                V[a + (b - a) // 2, c] = 1.0
            dF = (forces(X + step * V) - forces(X - step * V))
            self.assembly_force_calls += 2
            scale = np.max(np.abs(dF)) if dF.size else 0.0
            for a, b in self.ranges:
                n = b - a
                hit = np.flatnonzero(np.any(np.abs(dF[a:b]) > 1e-12 * scale, axis=1))
                if hit.size:
                    bw = max(bw, int(np.max(_cyclic_distance(n, hit, (b - a) // 2))))
        return min(bw, MAX_BANDWIDTH)

    def jacobian_blocks(self, X, forces, step):
        """Dense J block (2n, 2n) [N/m^2] of every body, by coloured central differences: markers
        p = 2 bandwidth + 1 apart along a body share a colour (the tail of a closed curve whose
        length is not a multiple of p gets colours of its own)."""
        if self.bandwidth is None:
            self.bandwidth = self._measure_bandwidth(X, forces, step)
        w = self.bandwidth
        p = 2 * w + 1
        colours = []
        for a, b in self.ranges:
            n = b - a
            m = n % p if n > p else 0
            col = np.arange(n) % p
            if n <= p:
                col = np.arange(n)
            elif m:
                col[n - m:] = p + np.arange(m)
            colours.append(col)
        ncol = max(int(c.max()) + 1 for c in colours) if colours else 0
        blocks = [np.zeros((2 * (b - a), 2 * (b - a))) for a, b in self.ranges]
        for k in range(ncol):
            for c in range(2):
                V = np.zeros_like(X)
                for (a, b), col in zip(self.ranges, colours):
                    V[a:b][col == k, c] = 1.0
                if not V.any():
                    continue
                dF = (forces(X + step * V) - forces(X - step * V)) / (2.0 * step)
                self.assembly_force_calls += 2
                for (a, b), col, B in zip(self.ranges, colours, blocks):
                    n = b - a
                    for j in np.flatnonzero(col == k):
                        rows = np.arange(n)
                        near = rows[_cyclic_distance(n, rows, j) <= w] if n > p else rows
                        B[2 * near, 2 * j + c] = dF[a + near, 0]
                        B[2 * near + 1, 2 * j + c] = dF[a + near, 1]
        return blocks

    def update(self, X, stencil, forces, dt, step):
        """Assemble and LU-factorise P's blocks at X (N, 2) [m], ``stencil`` X's stencils."""
        self.factors = []
        for (a, b), J in zip(self.ranges, self.jacobian_blocks(X, forces, step)):
            for s in range(a, b, self.max_block):
                e = min(b, s + self.max_block)
                lo, hi = 2 * (s - a), 2 * (e - a)
                M = self.mobility.block(stencil, s, e)
                # J is banded (2 bandwidth + 1 markers): M J as a sparse product, O(n^2 w)
                Js = scipy.sparse.csc_matrix(J[lo:hi, lo:hi])
                P = np.eye(hi - lo) - dt * np.asarray((Js.T @ M.T).T)
                self.factors.append((2 * s, 2 * e, P,
                                     scipy.linalg.lu_factor(P, check_finite=False)))

    def solve(self, r: np.ndarray) -> np.ndarray:
        """P^{-1} r for a flat (2N,) vector (markers outside every body pass unchanged)."""
        out = r.copy()
        for lo, hi, _, lu in self.factors:
            out[lo:hi] = scipy.linalg.lu_solve(lu, r[lo:hi], check_finite=False)
        return out
