"""Fused D2Q9 lattice Boltzmann kernels (numba) and their plain-numpy reference.

Method
------
D2Q9 BGK / TRT lattice Boltzmann with Guo forcing, lattice units (dx = dt = 1, cs^2 = 1/3):
Crowl & Fogelson 2010, eq. 1-6 (D2Q9 BGK, equilibrium eq. 2) and eq. 11 (Guo
et al. 2002, Phys. Rev. E 65, 046308, forcing); halfway bounce-back walls (Crowl & Fogelson 2010, section 2.4,
walls at y = 0 and y = ny, nodes at y = j + 1/2), with the moving-wall term of Ladd (1994):
a population i reflected into the fluid gets + 6 w_i rho_w (e_i . u_wall), rho_w = 1.

Velocities, in the order of Crowl & Fogelson 2010, Fig. 2: 0 rest; 1 E(1,0), 2 NE(1,1),
3 N(0,1), 4 NW(-1,1), 5 W(-1,0), 6 SW(-1,-1), 7 S(0,-1), 8 SE(1,-1); opposite(i) =
((i + 3) % 8) + 1 for i >= 1.

Moments and collision (one time step at a node, F = force density):
    rho = sum_i f_i,   v = (sum_i e_i f_i + F / 2) / rho
    feq_i = w_i rho (1 + 3 e_i.v + 9/2 (e_i.v)^2 - 3/2 v.v)                       (Crowl & Fogelson 2010, eq. 2)
    S_i   = w_i [3 e_i.F + 9 (e_i.v)(e_i.F) - 3 v.F]                              (Guo, eq. 11)
    f*_i  = f_i - w+ (f_i^+ - feq_i^+) - w- (f_i^- - feq_i^-)
                + (1 - w+/2) S_i^+ + (1 - w-/2) S_i^-                             (TRT)
with g^{+-}_i = (g_i +- g_opp(i)) / 2. With w- == w+ this is algebraically BGK (Crowl & Fogelson 2010, eq. 11).

Storage: the in-place AA pattern (Bailey, Myre, Walsh, Lilja & Bauer 2009, "Accelerating lattice
Boltzmann fluid flow simulations using graphics processors", ICPP 2009). One array f of shape
(9, ny, nxp), x the contiguous last axis, nxp = padded_nx(nx) >= nx (columns x >= nx are never
read or written). Two kernels alternate:

* ``aa_even`` (state parity 0 -> 1): at each node read f_i from slot i, collide, write f*_i to
  slot opposite(i) of the same node. Purely local.
* ``aa_odd`` (state parity 1 -> 0): at node x gather the incoming population i from
  (x - e_i, slot opposite(i)) -- or, when x - e_i is solid, from (x, slot i) plus the
  moving-wall term (bounce-back) --, collide, and write f*_i to (x + e_i, slot i) -- or, when
  x + e_i is solid, to (x, slot opposite(i)) plus the moving-wall term of the reflected
  population.

Each node reads and writes the same 9 memory locations in either kernel, so both are race-free
under ``prange`` over rows. Parity 0 is the standard layout (slot i at x holds the pre-collision
f_i(x)); parity 1 (after an even step) holds post-collision values in swapped slots, and streaming
plus bounce-back happen in the next odd step's gather (``to_standard`` / ``moments`` apply the
same gather).

Kernel signature (both aa kernels)::

    aa_even(f, force, has_force, gx, gy, omega_p, omega_m, walls, ub, ut,
            rho, vel, write_macro, nx, goff, fs, vs)
    aa_odd (same)

    f           (9, ny, nxp) float64 or float32, modified in place
    force       (2, ny + 2 goff, nx) same dtype as f; read only if has_force (else a dummy
                (2, 1, 1) array may be passed): F(j, x) = (gx, gy) + fs * force[:, j + goff, x]
                (fs converts the caller's units to lattice units: the IB force density is
                passed in N/m^3 and scaled here, not in a separate pass over the grid)
    has_force   int 0/1
    gx, gy      uniform body force density (lattice units)
    omega_p     1 / tau (even-moment relaxation rate); omega_m odd-moment rate (== omega_p: BGK)
    walls       int 1: rows y < 0 and y >= ny are solid (halfway bounce-back), bottom wall moves
                with x-velocity ub, top with ut; 0: y periodic (ub, ut ignored)
    rho, vel    written only if write_macro: rho[j, x] (ny, nx) and vel[:, j + goff, x]
                (2, ny + 2 goff, nx): the moments at the start of the step (the Guo velocity
                used in the equilibrium), the velocity times vs (e.g. h / dt: m/s); dummies
                (1, 1) / (2, 1, 1) may be passed otherwise
    nx          logical width (x periodic with period nx), nx <= nxp
    goff        ghost-row offset of the force / vel arrays (2 with walls, 0 periodic)

Other functions (numba unless noted):
    padded_nx(nx) -> int                          (python) row length to allocate
    to_standard(f, parity, walls, ub, ut, nx)     -> new (9, ny, nx) standard-layout copy
    moments(f, parity, walls, ub, ut, force, has_force, gx, gy, rho_out, vel_out, nx, goff,
            fs, vs)
    total_mass(f, nx) -> float                    sum of the populations (either parity)
    reference_step / reference_collide / reference_stream / reference_moments /
    reference_equilibrium                         (plain numpy, standard layout, float64)

Implementation notes (performance): one code path per kernel. Each lattice row is handled by a
row function whose inner x-loop has no branches and no modulo (the x = 0 and x = nx - 1 nodes
and, with walls, the two wall rows go through a generic scalar node function), so LLVM
vectorises it (AVX2, checked in the assembly). Force and macro rows are always accessed: when
has_force == 0 a zero row is read instead of the force field, when write_macro == 0 the moments
go to a small per-block scratch row (L1-resident), so the dummy arrays are never touched. Rows
are processed in ``_NCHUNK`` contiguous blocks (prange over blocks).

Floating point: all arithmetic is done in the dtype of f (float32 kernels stay float32 and
vectorise; computing float32 data in float64 registers did not vectorise and was slower).
fast-math is on but for reassociation (``_FASTMATH``; not in ``guard_stats``, which must see
NaN); error_model="numpy" (a zero density gives inf/nan, no exception). Why not 'reassoc':
with it, a kernel compiled in the running process and the same kernel loaded from numba's disk
cache by another process gave results different in the last bit (measured: the velocity of one
LBM step 1e-16 relative apart), so a run resumed in another process (an ensemble's member on
another worker) was not bit for bit the uninterrupted run on a cold cache. Without it the two are
identical (tested: ``tests/test_lbm_kernels.py``).
"""
import math

import numpy as np
import numba as nb
from numba import prange

# --- lattice constants (Crowl & Fogelson 2010, eq. 2 and Fig. 2) --------------------------------------------------
E = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1]],
             dtype=np.int64)
EX = E[:, 0].copy()
EY = E[:, 1].copy()
W = np.array([4 / 9, 1 / 9, 1 / 36, 1 / 9, 1 / 36, 1 / 9, 1 / 36, 1 / 9, 1 / 36])
OPP = np.array([0, 5, 6, 7, 8, 1, 2, 3, 4], dtype=np.int64)
CS2 = 1.0 / 3.0

#: LLVM fast-math flags of the kernels: all but 'reassoc' (module docstring)
_FASTMATH = {"nnan", "ninf", "nsz", "arcp", "contract", "afn"}
_JIT = dict(fastmath=_FASTMATH, cache=True, error_model="numpy")
_PJIT = dict(parallel=True, fastmath=_FASTMATH, cache=True, error_model="numpy")


def padded_nx(nx: int) -> int:
    """Padded row length for the population array f (9, ny, padded_nx(nx)).

    The row length is rounded up to a multiple of 8 elements (a 64-byte cache line in float64)
    and moved off multiples of 64 elements (one more cache line when the rounded width is a
    multiple of 64), so that rows never have a power-of-two stride. Measured on the 2-core
    machine (interleaved runs, float64): at 1024^2 the AA kernels showed no difference beyond
    noise (+-3 %) between nxp = 1024, 1032, 1040 and 1088; at ny = 350, nx = 700 (coupled mode)
    nxp = 768 (a multiple of 256) was ~10 % slower than 700, 704 or 712. Examples: 1024 -> 1032,
    700 -> 712, 350 -> 352. The padding columns are never read or written by the kernels.
    """
    nx = int(nx)
    if nx < 1:
        raise ValueError("nx must be >= 1")
    p = -(-nx // 8) * 8
    if p % 64 == 0:
        p += 8
    return p


# --- the node collision ---------------------------------------------------------------------------
@nb.njit(**_JIT)
def _pair(fi, fo, eu, eF, w, rho, base, uF, wp, wm, ap, am):
    """Post-collision (g_i, g_opp(i)) of the pair with e_i . v = eu, e_i . F = eF, weight w."""
    T = type(fi)
    half = T(0.5)
    three = T(3.0)
    # even part: relax to feq^+ = w rho (1 - 3/2 v.v + 9/2 (e.v)^2), source (1 - w+/2) S^+
    cp = -wp * (half * (fi + fo) - w * rho * (base + T(4.5) * eu * eu)) \
        + ap * w * (T(9.0) * eu * eF - uF)
    # odd part: relax to feq^- = 3 w rho e.v, source (1 - w-/2) S^-, S^- = 3 w e.F
    cm = -wm * (half * (fi - fo) - three * w * rho * eu) + am * three * w * eF
    return fi + cp + cm, fo + cp - cm


@nb.njit(inline="always", **_JIT)
def _collide(f0, f1, f2, f3, f4, f5, f6, f7, f8, Fx, Fy, wp, wm):
    """TRT (BGK if wm == wp) collision with Guo forcing at one node.

    Returns (rho, vx, vy, g0..g8), g_i the post-collision population of direction i. All
    arithmetic in the type of f0 (constants are cast to it).
    """
    T = type(f0)
    one = T(1.0)
    half = T(0.5)
    w0 = T(4.0 / 9.0)
    w1 = T(1.0 / 9.0)
    w2 = T(1.0 / 36.0)
    rho = f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8
    jx = f1 + f2 + f8 - f4 - f5 - f6
    jy = f2 + f3 + f4 - f6 - f7 - f8
    ir = one / rho
    vx = (jx + half * Fx) * ir
    vy = (jy + half * Fy) * ir
    base = one - T(1.5) * (vx * vx + vy * vy)   # 1 - 3/2 v.v
    uF = T(3.0) * (vx * Fx + vy * Fy)          # 3 v.F
    ap = one - half * wp                       # (1 - w+/2)
    am = one - half * wm                       # (1 - w-/2)
    # rest population (even): S_0 = -3 w0 v.F
    g0 = f0 - wp * (f0 - w0 * rho * base) - ap * w0 * uF
    g1, g5 = _pair(f1, f5, vx, Fx, w1, rho, base, uF, wp, wm, ap, am)             # e = (1, 0)
    g3, g7 = _pair(f3, f7, vy, Fy, w1, rho, base, uF, wp, wm, ap, am)             # e = (0, 1)
    g2, g6 = _pair(f2, f6, vx + vy, Fx + Fy, w2, rho, base, uF, wp, wm, ap, am)   # e = (1, 1)
    g4, g8 = _pair(f4, f8, vy - vx, Fy - Fx, w2, rho, base, uF, wp, wm, ap, am)   # e = (-1, 1)
    return rho, vx, vy, g0, g1, g2, g3, g4, g5, g6, g7, g8


@nb.njit(inline="always", **_JIT)
def _moments_only(f0, f1, f2, f3, f4, f5, f6, f7, f8, Fx, Fy):
    T = type(f0)
    rho = f0 + f1 + f2 + f3 + f4 + f5 + f6 + f7 + f8
    jx = f1 + f2 + f8 - f4 - f5 - f6
    jy = f2 + f3 + f4 - f6 - f7 - f8
    ir = T(1.0) / rho
    return rho, (jx + T(0.5) * Fx) * ir, (jy + T(0.5) * Fy) * ir


# --- gather / scatter of the odd step at a single node (generic: wraps, walls) -------------------
@nb.njit(inline="always", **_JIT)
def _gather(f, j, x, nx, ny, walls, cb, ct):
    """Pre-collision populations at node (j, x) of a parity-1 state (after an even step).

    cb = ub / 6, ct = ut / 6 are the moving-wall terms 6 w_i e_i.u_w of the diagonals.
    """
    xw = x - 1 if x > 0 else nx - 1
    xe = x + 1 if x < nx - 1 else 0
    js = j - 1 if j > 0 else ny - 1
    jn = j + 1 if j < ny - 1 else 0
    f0 = f[0, j, x]
    f1 = f[5, j, xw]
    f5 = f[1, j, xe]
    if walls != 0 and j == 0:           # bottom wall: 2, 3, 4 come back from the wall
        f2 = f[2, j, x] + cb
        f3 = f[3, j, x]
        f4 = f[4, j, x] - cb
    else:
        f2 = f[6, js, xw]
        f3 = f[7, js, x]
        f4 = f[8, js, xe]
    if walls != 0 and j == ny - 1:      # top wall: 6, 7, 8 come back from the wall
        f6 = f[6, j, x] - ct
        f7 = f[7, j, x]
        f8 = f[8, j, x] + ct
    else:
        f6 = f[2, jn, xe]
        f7 = f[3, jn, x]
        f8 = f[4, jn, xw]
    return f0, f1, f2, f3, f4, f5, f6, f7, f8


@nb.njit(**_JIT)
def _odd_node(f, j, x, nx, ny, walls, cb, ct, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs, vs):
    """The odd AA step at one node, any position (x edges, wall rows).

    fxr, fyr: force rows (length >= nx, read at x); rr, vxr, vyr: output rows (written at x).
    """
    f0, f1, f2, f3, f4, f5, f6, f7, f8 = _gather(f, j, x, nx, ny, walls, cb, ct)
    r, vx, vy, g0, g1, g2, g3, g4, g5, g6, g7, g8 = _collide(
        f0, f1, f2, f3, f4, f5, f6, f7, f8, gx + fs * fxr[x], gy + fs * fyr[x], wp, wm)
    rr[x] = r
    vxr[x] = vs * vx
    vyr[x] = vs * vy
    xw = x - 1 if x > 0 else nx - 1
    xe = x + 1 if x < nx - 1 else 0
    js = j - 1 if j > 0 else ny - 1
    jn = j + 1 if j < ny - 1 else 0
    f[0, j, x] = g0
    f[1, j, xe] = g1
    f[5, j, xw] = g5
    if walls != 0 and j == ny - 1:      # 2, 3, 4 hit the top wall and come back as 6, 7, 8
        f[6, j, x] = g2 - ct
        f[7, j, x] = g3
        f[8, j, x] = g4 + ct
    else:
        f[2, jn, xe] = g2
        f[3, jn, x] = g3
        f[4, jn, xw] = g4
    if walls != 0 and j == 0:           # 6, 7, 8 hit the bottom wall and come back as 2, 3, 4
        f[2, j, x] = g6 + cb
        f[3, j, x] = g7
        f[4, j, x] = g8 - cb
    else:
        f[6, js, xw] = g6
        f[7, js, x] = g7
        f[8, js, xe] = g8


# --- row loops (the hot paths: one code path, x-loop without branches or modulo, so that LLVM
# vectorises it; force and macro rows are always read / written -- a zero row and a per-thread
# scratch row stand in when has_force / write_macro are 0, see _rows) -----------------------
@nb.njit(inline="always", **_JIT)
def _odd_interior(f, j, js, jn, x0, x1, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs, vs):
    """Odd AA step for x in [x0, x1) of a row whose neighbours js, jn are fluid rows and with
    1 <= x0, x1 <= nx - 1 (no wrap)."""
    for x in range(x0, x1):
        f0 = f[0, j, x]
        f1 = f[5, j, x - 1]
        f5 = f[1, j, x + 1]
        f2 = f[6, js, x - 1]
        f3 = f[7, js, x]
        f4 = f[8, js, x + 1]
        f6 = f[2, jn, x + 1]
        f7 = f[3, jn, x]
        f8 = f[4, jn, x - 1]
        r, vx, vy, g0, g1, g2, g3, g4, g5, g6, g7, g8 = _collide(
            f0, f1, f2, f3, f4, f5, f6, f7, f8, gx + fs * fxr[x], gy + fs * fyr[x], wp, wm)
        rr[x] = r
        vxr[x] = vs * vx
        vyr[x] = vs * vy
        f[0, j, x] = g0
        f[1, j, x + 1] = g1
        f[5, j, x - 1] = g5
        f[2, jn, x + 1] = g2
        f[3, jn, x] = g3
        f[4, jn, x - 1] = g4
        f[6, js, x - 1] = g6
        f[7, js, x] = g7
        f[8, js, x + 1] = g8


@nb.njit(**_JIT)
def _odd_row(f, j, nx, ny, walls, cb, ct, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs, vs):
    """Odd AA step of lattice row j (wall rows and the x edges through _odd_node)."""
    if walls != 0 and (j == 0 or j == ny - 1):
        for x in range(nx):
            _odd_node(f, j, x, nx, ny, walls, cb, ct, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs,
                      vs)
    else:
        js = j - 1 if j > 0 else ny - 1
        jn = j + 1 if j < ny - 1 else 0
        _odd_interior(f, j, js, jn, 1, nx - 1, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs, vs)
        for x in range(0, nx, max(nx - 1, 1)):      # the edge nodes x = 0 and x = nx - 1
            _odd_node(f, j, x, nx, ny, walls, cb, ct, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs,
                      vs)


@nb.njit(**_JIT)
def _even_row(f, j, nx, fxr, fyr, gx, gy, wp, wm, rr, vxr, vyr, fs, vs):
    for x in range(nx):
        f0 = f[0, j, x]
        f1 = f[1, j, x]
        f2 = f[2, j, x]
        f3 = f[3, j, x]
        f4 = f[4, j, x]
        f5 = f[5, j, x]
        f6 = f[6, j, x]
        f7 = f[7, j, x]
        f8 = f[8, j, x]
        r, vx, vy, g0, g1, g2, g3, g4, g5, g6, g7, g8 = _collide(
            f0, f1, f2, f3, f4, f5, f6, f7, f8, gx + fs * fxr[x], gy + fs * fyr[x], wp, wm)
        rr[x] = r
        vxr[x] = vs * vx
        vyr[x] = vs * vy
        f[0, j, x] = g0
        f[5, j, x] = g1
        f[6, j, x] = g2
        f[7, j, x] = g3
        f[8, j, x] = g4
        f[1, j, x] = g5
        f[2, j, x] = g6
        f[3, j, x] = g7
        f[4, j, x] = g8


@nb.njit(inline="always", **_JIT)
def _rows(j, force, has_force, zero, rho, vel, write_macro, scratch, goff):
    """Force rows and macro output rows of lattice row j (1-D views)."""
    if has_force != 0:
        fxr = force[0, j + goff]
        fyr = force[1, j + goff]
    else:
        fxr = zero[0]
        fyr = zero[1]
    if write_macro != 0:
        rr = rho[j]
        vxr = vel[0, j + goff]
        vyr = vel[1, j + goff]
    else:
        rr = scratch[0]
        vxr = scratch[1]
        vyr = scratch[2]
    return fxr, fyr, rr, vxr, vyr


# rows are processed in _NCHUNK contiguous blocks (prange over blocks, statically split over the
# threads); each block allocates its own scratch rows (no false sharing, no thread-id calls,
# which would make the kernels uncacheable)
_NCHUNK = 64


@nb.njit(inline="always", **_JIT)
def _in_dtype(f, a, b, c, d, e, g):
    """The scalars converted to f's dtype (float32 kernels stay float32)."""
    T = f.dtype.type
    return T(a), T(b), T(c), T(d), T(e), T(g)


# --- public kernels ---------------------------------------------------------------------------
@nb.njit(**_PJIT)
def aa_even(f, force, has_force, gx, gy, omega_p, omega_m, walls, ub, ut, rho, vel,
            write_macro, nx, goff, fs, vs):
    """AA even step (parity 0 -> 1): local collide, f*_i stored in slot opposite(i).

    Signature and conventions: see the module docstring (Crowl & Fogelson 2010, eq. 1-6, 11;
    Guo et al. 2002; AA pattern, Bailey et al. 2009). ``walls``, ``ub``, ``ut`` are unused here
    (bounce-back happens in the odd step's gather) but kept for a common signature.
    """
    gx_, gy_, wp, wm, fs_, vs_ = _in_dtype(f, gx, gy, omega_p, omega_m, fs, vs)
    ny = f.shape[1]
    zero = np.zeros((2, nx), dtype=f.dtype)
    nch = min(ny, _NCHUNK)
    for c in prange(nch):
        scratch = np.empty((3, nx), dtype=f.dtype)
        for j in range(c * ny // nch, (c + 1) * ny // nch):
            fxr, fyr, rr, vxr, vyr = _rows(j, force, has_force, zero, rho, vel, write_macro,
                                           scratch, goff)
            _even_row(f, j, nx, fxr, fyr, gx_, gy_, wp, wm, rr, vxr, vyr, fs_, vs_)


@nb.njit(**_PJIT)
def aa_odd(f, force, has_force, gx, gy, omega_p, omega_m, walls, ub, ut, rho, vel,
           write_macro, nx, goff, fs, vs):
    """AA odd step (parity 1 -> 0): gather from neighbours (bounce-back + moving-wall term at
    solid neighbours), collide, scatter to neighbours. Afterwards f is in standard layout.

    Signature and conventions: see the module docstring (Crowl & Fogelson 2010, eq. 1-6, 11 and
    section 2.4; Guo et al. 2002; AA pattern, Bailey et al. 2009).
    """
    T = f.dtype.type
    gx_, gy_, wp, wm, fs_, vs_ = _in_dtype(f, gx, gy, omega_p, omega_m, fs, vs)
    cb = T(ub) / T(6.0)
    ct = T(ut) / T(6.0)
    ny = f.shape[1]
    zero = np.zeros((2, nx), dtype=f.dtype)
    nch = min(ny, _NCHUNK)
    for c in prange(nch):
        scratch = np.empty((3, nx), dtype=f.dtype)
        for j in range(c * ny // nch, (c + 1) * ny // nch):
            fxr, fyr, rr, vxr, vyr = _rows(j, force, has_force, zero, rho, vel, write_macro,
                                           scratch, goff)
            _odd_row(f, j, nx, ny, walls, cb, ct, fxr, fyr, gx_, gy_, wp, wm, rr, vxr, vyr, fs_,
                     vs_)


# --- state access -------------------------------------------------------------------------------
@nb.njit(**_PJIT)
def to_standard(f, parity, walls, ub, ut, nx):
    """New (9, ny, nx) array of the pre-collision populations in standard layout.

    parity 0: f is already standard (copy of f[:, :, :nx]); parity 1 (after an even step): the
    odd step's gather, incl. bounce-back and moving-wall term. nx: logical width (f may be
    padded).
    """
    ny = f.shape[1]
    out = np.empty((9, ny, nx), dtype=f.dtype)
    T = f.dtype.type
    cb = T(ub) / T(6.0)
    ct = T(ut) / T(6.0)
    for j in prange(ny):
        if parity == 0:
            for i in range(9):
                for x in range(nx):
                    out[i, j, x] = f[i, j, x]
        else:
            for x in range(nx):
                f0, f1, f2, f3, f4, f5, f6, f7, f8 = _gather(f, j, x, nx, ny, walls, cb, ct)
                out[0, j, x] = f0
                out[1, j, x] = f1
                out[2, j, x] = f2
                out[3, j, x] = f3
                out[4, j, x] = f4
                out[5, j, x] = f5
                out[6, j, x] = f6
                out[7, j, x] = f7
                out[8, j, x] = f8
    return out


@nb.njit(**_PJIT)
def moments(f, parity, walls, ub, ut, force, has_force, gx, gy, rho_out, vel_out, nx, goff,
            fs, vs):
    """Density and Guo velocity v = (sum e_i f_i + F/2) / rho at the current time, any parity.

    Writes rho_out[j, x] (ny, nx) and vs * v to vel_out[:, j + goff, x] (2, ny + 2 goff, nx);
    force (times fs) as in the aa kernels (read only if has_force).
    """
    ny = f.shape[1]
    T = f.dtype.type
    fs_ = T(fs)
    vs_ = T(vs)
    cb = T(ub) / T(6.0)
    ct = T(ut) / T(6.0)
    gx_ = T(gx)
    gy_ = T(gy)
    for j in prange(ny):
        for x in range(nx):
            if parity == 0:
                f0 = f[0, j, x]
                f1 = f[1, j, x]
                f2 = f[2, j, x]
                f3 = f[3, j, x]
                f4 = f[4, j, x]
                f5 = f[5, j, x]
                f6 = f[6, j, x]
                f7 = f[7, j, x]
                f8 = f[8, j, x]
            else:
                f0, f1, f2, f3, f4, f5, f6, f7, f8 = _gather(f, j, x, nx, ny, walls, cb, ct)
            Fx = gx_
            Fy = gy_
            if has_force != 0:
                Fx += fs_ * force[0, j + goff, x]
                Fy += fs_ * force[1, j + goff, x]
            r, vx, vy = _moments_only(f0, f1, f2, f3, f4, f5, f6, f7, f8, Fx, Fy)
            rho_out[j, x] = r
            vel_out[0, j + goff, x] = vs_ * vx
            vel_out[1, j + goff, x] = vs_ * vy


@nb.njit(parallel=True, cache=True, error_model="numpy")   # no fast-math: it must see NaN
def guard_stats(rho, vel, goff):
    """The blow-up guard's reductions over the lattice, one parallel pass: (number of nodes whose
    density or velocity is not finite, max |rho - 1|, max |v|^2) over finite nodes, for rho
    (ny, nx) and vel (2, ny + 2 goff, nx) from :func:`moments` (lattice units). Reference: the
    numpy expressions in ``tests/test_lbm_kernels.py``."""
    ny, nx = rho.shape
    bad = np.zeros(ny, dtype=np.int64)
    dev = np.zeros(ny)
    u2 = np.zeros(ny)
    for j in prange(ny):
        b = 0
        d = 0.0
        m = 0.0
        for x in range(nx):
            r = float(rho[j, x])
            vx = float(vel[0, j + goff, x])
            vy = float(vel[1, j + goff, x])
            w = vx * vx + vy * vy
            if math.isfinite(r) and math.isfinite(w):
                d = max(d, abs(r - 1.0))
                m = max(m, w)
            else:
                b += 1
        bad[j] = b
        dev[j] = d
        u2[j] = m
    return int(bad.sum()), float(dev.max()) if ny else 0.0, float(u2.max()) if ny else 0.0


@nb.njit(**_JIT)
def total_mass(f, nx):
    """Sum of all populations over the nx logical columns (float64 accumulation).

    The total is the same in either parity (the AA layouts only permute the values).
    """
    s = 0.0
    for i in range(f.shape[0]):
        for j in range(f.shape[1]):
            r = 0.0
            for x in range(nx):
                r += f[i, j, x]
            s += r
    return s


# --- plain-numpy reference (readable, slow) -----------------------------------------------------
def reference_moments(f_std, gx=0.0, gy=0.0, force=None, goff=0):
    """rho (ny, nx) and Guo velocity v (2, ny, nx) of standard-layout populations (9, ny, nx).

    force: None or (2, ny + 2 goff, nx); F = (gx, gy) + force[:, goff:goff + ny].
    """
    f = np.asarray(f_std, dtype=np.float64)
    ny, nx = f.shape[1:]
    F = _reference_force(ny, nx, gx, gy, force, goff)
    rho = f.sum(axis=0)
    j = np.tensordot(E.T.astype(np.float64), f, axes=(1, 0))       # (2, ny, nx)
    v = (j + 0.5 * F) / rho
    return rho, v


def _reference_force(ny, nx, gx, gy, force, goff):
    F = np.empty((2, ny, nx))
    F[0] = gx
    F[1] = gy
    if force is not None:
        F += np.asarray(force, dtype=np.float64)[:, goff:goff + ny, :nx]
    return F


def reference_equilibrium(rho, v):
    """Seed eq. 2: feq_i = w_i rho (1 + 3 e.v + 9/2 (e.v)^2 - 3/2 v.v), shape (9, ny, nx)."""
    ev = E[:, 0, None, None] * v[0] + E[:, 1, None, None] * v[1]
    vv = v[0] ** 2 + v[1] ** 2
    return W[:, None, None] * rho * (1.0 + 3.0 * ev + 4.5 * ev ** 2 - 1.5 * vv)


def reference_collide(f_std, omega_p, omega_m, gx=0.0, gy=0.0, force=None, goff=0):
    """TRT/BGK collision with Guo forcing (module docstring); returns post-collision f*."""
    f = np.asarray(f_std, dtype=np.float64)
    ny, nx = f.shape[1:]
    F = _reference_force(ny, nx, gx, gy, force, goff)
    rho, v = reference_moments(f, gx, gy, force, goff)
    feq = reference_equilibrium(rho, v)
    ev = E[:, 0, None, None] * v[0] + E[:, 1, None, None] * v[1]
    eF = E[:, 0, None, None] * F[0] + E[:, 1, None, None] * F[1]
    vF = v[0] * F[0] + v[1] * F[1]
    S_even = W[:, None, None] * (9.0 * ev * eF - 3.0 * vF)
    S_odd = W[:, None, None] * (3.0 * eF)
    f_p = 0.5 * (f + f[OPP])
    f_m = 0.5 * (f - f[OPP])
    feq_p = 0.5 * (feq + feq[OPP])
    feq_m = 0.5 * (feq - feq[OPP])
    return (f - omega_p * (f_p - feq_p) - omega_m * (f_m - feq_m)
            + (1.0 - 0.5 * omega_p) * S_even + (1.0 - 0.5 * omega_m) * S_odd)


def reference_stream(f_post, walls=1, ub=0.0, ut=0.0):
    """Streaming f_i(x + e_i) <- f*_i(x), x periodic; y periodic (walls=0) or halfway
    bounce-back at y = 0 and y = ny with the moving-wall term + 6 w_i e_i.u_w (walls=1)."""
    ny = f_post.shape[1]
    out = np.empty_like(f_post)
    for i in range(9):
        out[i] = np.roll(f_post[i], shift=(EY[i], EX[i]), axis=(0, 1))
    if walls:
        for i in range(9):
            if EY[i] == 1:      # entering row 0 from the bottom wall
                out[i, 0] = f_post[OPP[i], 0] + 6.0 * W[i] * EX[i] * ub
            elif EY[i] == -1:   # entering row ny - 1 from the top wall
                out[i, ny - 1] = f_post[OPP[i], ny - 1] + 6.0 * W[i] * EX[i] * ut
    return out


def reference_step(f_std, omega_p, omega_m, gx=0.0, gy=0.0, force=None, goff=0, walls=1,
                   ub=0.0, ut=0.0):
    """One standard (two-array) collide-then-stream step; standard layout in and out."""
    f_post = reference_collide(f_std, omega_p, omega_m, gx, gy, force, goff)
    return reference_stream(f_post, walls, ub, ut)
