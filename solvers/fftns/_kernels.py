"""Numba kernels of the FFT Navier-Stokes solver, each with a plain-numpy reference.

Advection in skew-symmetric form with second-order central differences on a doubly periodic
collocated grid (Peskin 2002, Acta Numerica, section 9 -- the form IB2d uses):

    S(u)_c = 1/2 [ u . D0 u_c + D0 . (u u_c) ]     c = x, y

D0 is the centred difference (f_{i+1} - f_{i-1}) / (2h). The skew-symmetric form conserves kinetic
energy under the discrete periodic sum, which keeps the explicit advection benign.
"""
import numba as nb
import numpy as np


@nb.njit(parallel=True, cache=True, fastmath=False)
def advection(u, h, out, force, has_force, inv_rho):
    """Skew-symmetric advection term minus the force per mass, periodic in both directions:

        out = S(u) - inv_rho * force        (force term only if has_force)

    so one forward FFT of ``out`` carries both explicit terms of a stage.
    u : (2, ny, nx) velocity [m/s]; h : spacing [m]; out : (2, ny, nx) [m/s^2], overwritten;
    force : (2, ny, nx) [N/m^3] (read only if has_force); inv_rho : 1/rho [m^3/kg].
    """
    ny, nx = u.shape[1], u.shape[2]
    inv = 0.5 / (2.0 * h)
    for j in nb.prange(ny):
        jn = j + 1 if j + 1 < ny else 0
        js = j - 1 if j > 0 else ny - 1
        for i in range(nx):
            ie = i + 1 if i + 1 < nx else 0
            iw = i - 1 if i > 0 else nx - 1
            ux = u[0, j, i]
            uy = u[1, j, i]
            uxe, uxw, uxn, uxs = u[0, j, ie], u[0, j, iw], u[0, jn, i], u[0, js, i]
            uye, uyw, uyn, uys = u[1, j, ie], u[1, j, iw], u[1, jn, i], u[1, js, i]
            # c = x
            adv = ux * (uxe - uxw) + uy * (uxn - uxs)
            div = (uxe * uxe - uxw * uxw) + (uyn * uxn - uys * uxs)
            out[0, j, i] = inv * (adv + div)
            if has_force:
                out[0, j, i] -= inv_rho * force[0, j, i]
            # c = y
            adv = ux * (uye - uyw) + uy * (uyn - uys)
            div = (uxe * uye - uxw * uyw) + (uyn * uyn - uys * uys)
            out[1, j, i] = inv * (adv + div)
            if has_force:
                out[1, j, i] -= inv_rho * force[1, j, i]


def advection_reference(u, h, force=None, inv_rho=0.0):
    """Plain-numpy reference of :func:`advection` (np.roll differences)."""
    def d0(f, axis):
        return (np.roll(f, -1, axis=axis) - np.roll(f, 1, axis=axis)) / (2.0 * h)

    ux, uy = u[0], u[1]
    out = np.empty_like(u)
    for c in range(2):
        uc = u[c]
        out[c] = 0.5 * (ux * d0(uc, 1) + uy * d0(uc, 0) + d0(ux * uc, 1) + d0(uy * uc, 0))
    if force is not None:
        out -= inv_rho * force
    return out


@nb.njit(parallel=True, cache=True, fastmath=False)
def spectral_update(uh, fh, has_f, inv_rho, bh, ah, has_a, sx, sy, inv_s2, A, B, dt, half, out):
    """Fused Fourier-space update of Peskin's two-stage step (see solver module docstring).

    g = inv_rho * fh (if has_f) + bh - ah (if has_a);  Pg = g - conj(s) (s . g) / |s|^2
    (s real on the collocated grid, i sin(k h) / h without its i; complex on the MAC grid,
    (exp(i k h) - 1) / h: the face-to-centre difference, whose adjoint is the gradient)
    half == 1:  out = A (uh + dt/2 Pg)         (backward-Euler half step)
    half == 0:  out = B uh + dt A Pg           (Crank-Nicolson full step; out may be uh)

    uh, fh, bh, ah, out : (2, ny, nk) complex; sx (1, nk) or (ny, nk), sy, inv_s2, A, B : (ny, nk)
    real (sx, sy complex on the MAC grid); inv_rho, dt : scalars; has_f, has_a, half : 0/1.
    """
    ny, nk = uh.shape[1], uh.shape[2]
    for j in nb.prange(ny):
        for k in range(nk):
            g0 = bh[0, j, k]
            g1 = bh[1, j, k]
            if has_f:
                g0 += inv_rho * fh[0, j, k]
                g1 += inv_rho * fh[1, j, k]
            if has_a:
                g0 -= ah[0, j, k]
                g1 -= ah[1, j, k]
            a = sx[j, k]
            b = sy[j, k]
            d = (a * g0 + b * g1) * inv_s2[j, k]
            g0 -= np.conj(a) * d
            g1 -= np.conj(b) * d
            if half:
                c = A[j, k]
                out[0, j, k] = c * (uh[0, j, k] + 0.5 * dt * g0)
                out[1, j, k] = c * (uh[1, j, k] + 0.5 * dt * g1)
            else:
                c = dt * A[j, k]
                e = B[j, k]
                out[0, j, k] = e * uh[0, j, k] + c * g0
                out[1, j, k] = e * uh[1, j, k] + c * g1


def spectral_update_reference(uh, fh, has_f, inv_rho, bh, ah, has_a, sx, sy, inv_s2, A, B, dt,
                              half):
    """Plain-numpy reference of :func:`spectral_update` (returns the result)."""
    g = bh.copy()
    if has_f:
        g = g + inv_rho * fh
    if has_a:
        g = g - ah
    d = (sx * g[0] + sy * g[1]) * inv_s2
    pg = np.stack([g[0] - np.conj(sx) * d, g[1] - np.conj(sy) * d])
    if half:
        return A * (uh + 0.5 * dt * pg)
    return B * uh + dt * A * pg


# ---------------------------------------------------------------------------
# the staggered (MAC) grid: u_x on the x-faces, u_y on the y-faces
# ---------------------------------------------------------------------------
#
# Array index (j, i) of component 0 sits at (i h, (j + 1/2) h), of component 1 at ((i + 1/2) h,
# j h) (the collocated grid's nodes are at ((i + 1/2) h, (j + 1/2) h)). Advection in the
# skew-symmetric form 1/2 [advective + divergence] of the MAC scheme (Harlow & Welch 1965, Phys.
# Fluids 8, 2182; the divergence form with the midpoint averages of Morinishi et al. 1998, J.
# Comput. Phys. 143, 90, eq. 26-29), periodic in both directions:
#
#   x-face:  div = [ (ux_{i+1/2})^2 - (ux_{i-1/2})^2 ] / h + [ uy^c ux^c |_{j+1} - |_j ] / h
#            adv = ux D0_x ux + <uy>^4 D0_y ux
#
# with ux_{i+1/2} = (ux_i + ux_{i+1}) / 2 at the cell centre, uy^c ux^c the two-point averages
# at the cell corners and <uy>^4 the four-point average of uy at the x-face (the y-face the same
# with the components and directions exchanged).

@nb.njit(parallel=True, cache=True, fastmath=False)
def advection_mac(u, h, out, force, has_force, inv_rho):
    """Skew-symmetric MAC advection term minus the force per mass (see above), periodic:

        out = S_mac(u) - inv_rho * force        (force term only if has_force)

    u : (2, ny, nx) face velocities [m/s] (component 0 on the x-faces, 1 on the y-faces);
    h : spacing [m]; out : (2, ny, nx) [m/s^2], overwritten; force : (2, ny, nx) [N/m^3] on the
    same faces (read only if has_force); inv_rho : 1/rho [m^3/kg].
    """
    ny, nx = u.shape[1], u.shape[2]
    ih = 1.0 / h
    for j in nb.prange(ny):
        jn = j + 1 if j + 1 < ny else 0
        js = j - 1 if j > 0 else ny - 1
        for i in range(nx):
            ie = i + 1 if i + 1 < nx else 0
            iw = i - 1 if i > 0 else nx - 1
            # x-face (i, j)
            ux = u[0, j, i]
            ce = 0.5 * (ux + u[0, j, ie])                      # centre east of the face
            cw = 0.5 * (u[0, j, iw] + ux)
            cn = 0.5 * (u[1, jn, iw] + u[1, jn, i]) * 0.5 * (ux + u[0, jn, i])   # corner north
            cs = 0.5 * (u[1, j, iw] + u[1, j, i]) * 0.5 * (u[0, js, i] + ux)     # corner south
            div = (ce * ce - cw * cw + cn - cs) * ih
            vy = 0.25 * (u[1, j, iw] + u[1, j, i] + u[1, jn, iw] + u[1, jn, i])
            adv = (ux * (u[0, j, ie] - u[0, j, iw]) + vy * (u[0, jn, i] - u[0, js, i])) * 0.5 * ih
            out[0, j, i] = 0.5 * (div + adv)
            if has_force:
                out[0, j, i] -= inv_rho * force[0, j, i]
            # y-face (i, j)
            uy = u[1, j, i]
            cn = 0.5 * (uy + u[1, jn, i])
            cs = 0.5 * (u[1, js, i] + uy)
            ce = 0.5 * (u[0, js, ie] + u[0, j, ie]) * 0.5 * (uy + u[1, j, ie])   # corner east
            cw = 0.5 * (u[0, js, i] + u[0, j, i]) * 0.5 * (u[1, j, iw] + uy)     # corner west
            div = (cn * cn - cs * cs + ce - cw) * ih
            vx = 0.25 * (u[0, js, i] + u[0, js, ie] + u[0, j, i] + u[0, j, ie])
            adv = (vx * (u[1, j, ie] - u[1, j, iw]) + uy * (u[1, jn, i] - u[1, js, i])) * 0.5 * ih
            out[1, j, i] = 0.5 * (div + adv)
            if has_force:
                out[1, j, i] -= inv_rho * force[1, j, i]


def advection_mac_reference(u, h, force=None, inv_rho=0.0):
    """Plain-numpy reference of :func:`advection_mac` (np.roll averages and differences)."""
    def sh(f, dj, di):          # f at (j + dj, i + di)
        return np.roll(f, (-dj, -di), axis=(0, 1))

    ux, uy = u[0], u[1]
    out = np.empty_like(u)
    cen = 0.5 * (ux + sh(ux, 0, 1))                              # x-average at centre i + 1/2
    cor = 0.5 * (sh(uy, 0, -1) + uy) * 0.5 * (sh(ux, -1, 0) + ux)  # uy ux at corner (i, j)
    div = (cen ** 2 - sh(cen, 0, -1) ** 2 + sh(cor, 1, 0) - cor) / h
    vy = 0.25 * (sh(uy, 0, -1) + uy + sh(uy, 1, -1) + sh(uy, 1, 0))
    adv = (ux * (sh(ux, 0, 1) - sh(ux, 0, -1)) + vy * (sh(ux, 1, 0) - sh(ux, -1, 0))) / (2 * h)
    out[0] = 0.5 * (div + adv)
    cen = 0.5 * (uy + sh(uy, 1, 0))                              # y-average at centre j + 1/2
    cor = 0.5 * (sh(ux, -1, 0) + ux) * 0.5 * (sh(uy, 0, -1) + uy)  # ux uy at corner (i, j)
    div = (cen ** 2 - sh(cen, -1, 0) ** 2 + sh(cor, 0, 1) - cor) / h
    vx = 0.25 * (sh(ux, -1, 0) + sh(ux, -1, 1) + ux + sh(ux, 0, 1))
    adv = (vx * (sh(uy, 0, 1) - sh(uy, 0, -1)) + uy * (sh(uy, 1, 0) - sh(uy, -1, 0))) / (2 * h)
    out[1] = 0.5 * (div + adv)
    if force is not None:
        out -= inv_rho * force
    return out
