"""Second-order finite-difference operators on the staggered (MAC) grid, as numba kernels.

Arrays carry one ghost layer per side, shape (nx+2, ny+2, nz+2). ``u[i,j,k]`` lives on the x-face
at x = i dx between cells i and i+1 (cell i spans ((i-1) dx, i dx)); ``v`` and ``w`` likewise on y-
and z-faces; scalars at cell centres. Advection is in divergence form with linear interpolation
(the energy-conserving scheme of Orlandi 2000 used by CaNS, Costa 2018), diffusion the 7-point
Laplacian.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(**_JIT)
def momentum_stage(u, v, w, du, dv, dw, us, vs, ws, dxi, dyi, dzi,
                   nu_rk, gdt, zdt, cn, fx, fy, fz):
    """One Runge–Kutta predictor: ``us = u + gdt*H + zdt*H_old + cn*L(u) + f``, then ``H_old = H``.

    H is advection plus ``nu_rk`` times the Laplacian (nu_rk = nu for explicit diffusion, 0 for
    Crank–Nicolson, whose explicit half enters through ``cn`` = alpha dt nu / 2). ``f*`` is the
    driving acceleration already multiplied by alpha dt. ``du`` etc. hold H of the previous stage.
    The inner loop runs over 1-D row views, which lets LLVM vectorise it.
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    dxi2 = dxi * dxi
    dyi2 = dyi * dyi
    dzi2 = dzi * dzi
    q = 0.25
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            u0, uxp, uxm, uyp, uym = u[i, j], u[i + 1, j], u[i - 1, j], u[i, j + 1], u[i, j - 1]
            v0, vxp, vxm, vyp, vym = v[i, j], v[i + 1, j], v[i - 1, j], v[i, j + 1], v[i, j - 1]
            w0, wxp, wxm, wyp, wym = w[i, j], w[i + 1, j], w[i - 1, j], w[i, j + 1], w[i, j - 1]
            vxpym = v[i + 1, j - 1]
            uxmyp = u[i - 1, j + 1]
            du_r, dv_r, dw_r = du[i, j], dv[i, j], dw[i, j]
            us_r, vs_r, ws_r = us[i, j], vs[i, j], ws[i, j]
            for k in range(1, nz + 1):
                uc = u0[k]
                vc = v0[k]
                wc = w0[k]
                # x-momentum at (i+1/2, j, k)
                uuip = q * (uxp[k] + uc) * (uxp[k] + uc)
                uuim = q * (uxm[k] + uc) * (uxm[k] + uc)
                uvjp = q * (uyp[k] + uc) * (vxp[k] + vc)
                uvjm = q * (uc + uym[k]) * (vxpym[k] + vym[k])
                uwkp = q * (u0[k + 1] + uc) * (wxp[k] + wc)
                uwkm = q * (uc + u0[k - 1]) * (wxp[k - 1] + w0[k - 1])
                lap = ((uxp[k] - 2.0 * uc + uxm[k]) * dxi2 + (uyp[k] - 2.0 * uc + uym[k]) * dyi2
                       + (u0[k + 1] - 2.0 * uc + u0[k - 1]) * dzi2)
                h = (-(uuip - uuim) * dxi - (uvjp - uvjm) * dyi - (uwkp - uwkm) * dzi
                     + nu_rk * lap)
                us_r[k] = uc + gdt * h + zdt * du_r[k] + cn * lap + fx
                du_r[k] = h
                # y-momentum at (i, j+1/2, k)
                uvip = q * (uc + uyp[k]) * (vc + vxp[k])
                uvim = q * (uxm[k] + uxmyp[k]) * (vc + vxm[k])
                vvjp = q * (vc + vyp[k]) * (vc + vyp[k])
                vvjm = q * (vc + vym[k]) * (vc + vym[k])
                wvkp = q * (wc + wyp[k]) * (v0[k + 1] + vc)
                wvkm = q * (w0[k - 1] + wyp[k - 1]) * (vc + v0[k - 1])
                lap = ((vxp[k] - 2.0 * vc + vxm[k]) * dxi2 + (vyp[k] - 2.0 * vc + vym[k]) * dyi2
                       + (v0[k + 1] - 2.0 * vc + v0[k - 1]) * dzi2)
                h = (-(uvip - uvim) * dxi - (vvjp - vvjm) * dyi - (wvkp - wvkm) * dzi
                     + nu_rk * lap)
                vs_r[k] = vc + gdt * h + zdt * dv_r[k] + cn * lap + fy
                dv_r[k] = h
                # z-momentum at (i, j, k+1/2)
                uwip = q * (wc + wxp[k]) * (uc + u0[k + 1])
                uwim = q * (wc + wxm[k]) * (uxm[k] + uxm[k + 1])
                vwjp = q * (wc + wyp[k]) * (vc + v0[k + 1])
                vwjm = q * (wc + wym[k]) * (vym[k] + vym[k + 1])
                wwkp = q * (wc + w0[k + 1]) * (wc + w0[k + 1])
                wwkm = q * (wc + w0[k - 1]) * (wc + w0[k - 1])
                lap = ((wxp[k] - 2.0 * wc + wxm[k]) * dxi2 + (wyp[k] - 2.0 * wc + wym[k]) * dyi2
                       + (w0[k + 1] - 2.0 * wc + w0[k - 1]) * dzi2)
                h = (-(uwip - uwim) * dxi - (vwjp - vwjm) * dyi - (wwkp - wwkm) * dzi
                     + nu_rk * lap)
                ws_r[k] = wc + gdt * h + zdt * dw_r[k] + cn * lap + fz
                dw_r[k] = h


@nb.njit(**_JIT)
def divergence(u, v, w, dxi, dyi, dzi, scale, out):
    """``out[i-1,j-1,k-1] = scale * div(u)`` at cell centres (out has no ghosts)."""
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            u0, uxm, v0, vym, w0 = u[i, j], u[i - 1, j], v[i, j], v[i, j - 1], w[i, j]
            o = out[i - 1, j - 1]
            for k in range(1, nz + 1):
                o[k - 1] = scale * ((u0[k] - uxm[k]) * dxi + (v0[k] - vym[k]) * dyi
                                    + (w0[k] - w0[k - 1]) * dzi)


@nb.njit(**_JIT)
def project(us, vs, ws, p, dxi, dyi, dzi, c, u, v, w):
    """Projection (Chorin 1968): ``u = u* - c grad p`` on the faces 1..n of each axis.

    ``p`` carries its ghosts (zero normal gradient at walls), so wall faces are left unchanged.
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    cx = c * dxi
    cy = c * dyi
    cz = c * dzi
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            p0, pxp, pyp = p[i, j], p[i + 1, j], p[i, j + 1]
            u0, v0, w0, us0, vs0, ws0 = u[i, j], v[i, j], w[i, j], us[i, j], vs[i, j], ws[i, j]
            for k in range(1, nz + 1):
                pc = p0[k]
                u0[k] = us0[k] - cx * (pxp[k] - pc)
                v0[k] = vs0[k] - cy * (pyp[k] - pc)
                w0[k] = ws0[k] - cz * (p0[k + 1] - pc)


@nb.njit(**_JIT)
def scatter_interior(src, dst):
    """``dst[1:-1,1:-1,1:-1] = src`` (parallel copy into a ghosted array)."""
    nx, ny, nz = src.shape
    for i in prange(nx):
        for j in range(ny):
            for k in range(nz):
                dst[i + 1, j + 1, k + 1] = src[i, j, k]


@nb.njit(**_JIT)
def max_abs_interior(a):
    """max |a| over the interior of a ghosted array; any NaN makes the result NaN (no fastmath)."""
    nx = a.shape[0] - 2
    ny = a.shape[1] - 2
    nz = a.shape[2] - 2
    rows = np.zeros(nx)
    for i in prange(1, nx + 1):
        best = 0.0
        for j in range(1, ny + 1):
            for k in range(1, nz + 1):
                x = abs(a[i, j, k])
                if x > best or x != x:
                    best = x
                    if x != x:
                        break
        rows[i - 1] = best
    out = 0.0
    for i in range(nx):
        if rows[i] > out or rows[i] != rows[i]:
            out = rows[i]
            if out != out:
                return out
    return out


@nb.njit(**_JIT)
def add_constant_interior(a, c):
    nx = a.shape[0] - 2
    ny = a.shape[1] - 2
    nz = a.shape[2] - 2
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            for k in range(1, nz + 1):
                a[i, j, k] += c
