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
                   nu_rk, gdt, zdt, cn, fx, fy, fz, phi, pc, px, py, pz):
    """One Runge–Kutta predictor: ``us = u + gdt*H + zdt*H_old + cn*L(u) + f - pc grad(phi)``,
    then ``H_old = H``.

    H is advection plus ``nu_rk`` times the Laplacian (nu_rk = nu for explicit diffusion, 0 for
    Crank–Nicolson, whose explicit half enters through ``cn`` = alpha dt nu / 2). ``f*`` is the
    driving acceleration already multiplied by alpha dt. ``du`` etc. hold H of the previous stage.
    ``pc`` > 0 subtracts the last pressure's gradient as ``project`` does (incremental pressure;
    ``p*`` the periodic axes); pc = 0 leaves it out. The inner loop runs over 1-D row views,
    which lets LLVM vectorise it.
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    dxi2 = dxi * dxi
    dyi2 = dyi * dyi
    dzi2 = dzi * dzi
    q = 0.25
    grad = pc != 0.0
    cx, cy, cz = pc * dxi, pc * dyi, pc * dzi
    for i in prange(1, nx + 1):
        ip = i if i < nx else 0
        gx = cx if (i < nx or px) else 0.0
        for j in range(1, ny + 1):
            jp = j if j < ny else 0
            gy = cy if (j < ny or py) else 0.0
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
            if grad:  # the last pressure's gradient, in the order ``project`` takes it
                p0, pxp, pyp = phi[i - 1, j - 1], phi[ip, j - 1], phi[i - 1, jp]
                for k in range(1, nz + 1):
                    pk = p0[k - 1]
                    us_r[k] = us_r[k] - gx * (pxp[k - 1] - pk)
                    vs_r[k] = vs_r[k] - gy * (pyp[k - 1] - pk)
                for k in range(1, nz):
                    ws_r[k] = ws_r[k] - cz * (p0[k] - p0[k - 1])
                if pz:
                    ws_r[nz] = ws_r[nz] - cz * (p0[0] - p0[nz - 1])


@nb.njit(**_JIT)
def divergence(u, v, w, dxi, dyi, dzi, scale, out, comp):
    """``out[i-1,j-1,k-1] = scale * div(u)`` at cell centres (out has no ghosts).

    Returns the interior sum of component ``comp`` (0, 1, 2; -1 for none), summed row by row so
    the result does not depend on the thread count.
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    rows = np.zeros(nx)
    for i in prange(1, nx + 1):
        acc = 0.0
        for j in range(1, ny + 1):
            u0, uxm, v0, vym, w0 = u[i, j], u[i - 1, j], v[i, j], v[i, j - 1], w[i, j]
            o = out[i - 1, j - 1]
            for k in range(1, nz + 1):
                o[k - 1] = scale * ((u0[k] - uxm[k]) * dxi + (v0[k] - vym[k]) * dyi
                                    + (w0[k] - w0[k - 1]) * dzi)
            if comp == 0:
                for k in range(1, nz + 1):
                    acc += u0[k]
            elif comp == 1:
                for k in range(1, nz + 1):
                    acc += v0[k]
            elif comp == 2:
                for k in range(1, nz + 1):
                    acc += w0[k]
        rows[i - 1] = acc
    total = 0.0
    for i in range(nx):
        total += rows[i]
    return total


@nb.njit(**_JIT)
def project(us, vs, ws, phi, dxi, dyi, dzi, c, px, py, pz, sx, sy, sz, u, v, w):
    """Projection (Chorin 1968): ``u = u* - c grad(phi) + s`` on the faces 1..n of each axis.

    ``phi`` is the cell-centred solution without ghosts; on the last face of an axis the gradient
    wraps (periodic, ``p* = True``) or is zero (a wall: the normal velocity stays the wall's).
    ``s*`` is a uniform shift per component (the flow-rate correction).
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    cx = c * dxi
    cy = c * dyi
    cz = c * dzi
    for i in prange(1, nx + 1):
        ip = i if i < nx else 0
        gx = 1.0 if (i < nx or px) else 0.0
        for j in range(1, ny + 1):
            jp = j if j < ny else 0
            gy = 1.0 if (j < ny or py) else 0.0
            p0, pxp, pyp = phi[i - 1, j - 1], phi[ip, j - 1], phi[i - 1, jp]
            u0, v0, w0, us0, vs0, ws0 = u[i, j], v[i, j], w[i, j], us[i, j], vs[i, j], ws[i, j]
            for k in range(1, nz + 1):
                pc = p0[k - 1]
                u0[k] = us0[k] - gx * cx * (pxp[k - 1] - pc) + sx
                v0[k] = vs0[k] - gy * cy * (pyp[k - 1] - pc) + sy
            for k in range(1, nz):
                w0[k] = ws0[k] - cz * (p0[k] - p0[k - 1]) + sz
    # the last z-face, in its own loop (inside the loop above numba 0.68 mis-compiles it)
    gz = cz if pz else 0.0
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            w[i, j, nz] = ws[i, j, nz] - gz * (phi[i - 1, j - 1, 0] - phi[i - 1, j - 1, nz - 1]) + sz


@nb.njit(**_JIT)
def fill_ghosts(f, comp, periodic, wall_velocity):
    """Ghost layers of velocity component ``comp`` (see ibmflow.grid for the rules)."""
    n0 = f.shape[0] - 2
    n1 = f.shape[1] - 2
    n2 = f.shape[2] - 2
    # axis 0
    if periodic[0]:
        for j in prange(n1 + 2):
            for k in range(n2 + 2):
                f[0, j, k] = f[n0, j, k]
                f[n0 + 1, j, k] = f[1, j, k]
    elif comp == 0:
        for j in prange(n1 + 2):
            for k in range(n2 + 2):
                f[0, j, k] = 0.0
                f[n0, j, k] = 0.0
                f[n0 + 1, j, k] = 0.0
    else:
        lo = 2.0 * wall_velocity[0, 0, comp]
        hi = 2.0 * wall_velocity[0, 1, comp]
        for j in prange(n1 + 2):
            for k in range(n2 + 2):
                f[0, j, k] = lo - f[1, j, k]
                f[n0 + 1, j, k] = hi - f[n0, j, k]
    # axis 1
    for i in prange(n0 + 2):
        if periodic[1]:
            for k in range(n2 + 2):
                f[i, 0, k] = f[i, n1, k]
                f[i, n1 + 1, k] = f[i, 1, k]
        elif comp == 1:
            for k in range(n2 + 2):
                f[i, 0, k] = 0.0
                f[i, n1, k] = 0.0
                f[i, n1 + 1, k] = 0.0
        else:
            lo = 2.0 * wall_velocity[1, 0, comp]
            hi = 2.0 * wall_velocity[1, 1, comp]
            for k in range(n2 + 2):
                f[i, 0, k] = lo - f[i, 1, k]
                f[i, n1 + 1, k] = hi - f[i, n1, k]
    # axis 2
    for i in prange(n0 + 2):
        if periodic[2]:
            for j in range(n1 + 2):
                f[i, j, 0] = f[i, j, n2]
                f[i, j, n2 + 1] = f[i, j, 1]
        elif comp == 2:
            for j in range(n1 + 2):
                f[i, j, 0] = 0.0
                f[i, j, n2] = 0.0
                f[i, j, n2 + 1] = 0.0
        else:
            lo = 2.0 * wall_velocity[2, 0, comp]
            hi = 2.0 * wall_velocity[2, 1, comp]
            for j in range(n1 + 2):
                f[i, j, 0] = lo - f[i, j, 1]
                f[i, j, n2 + 1] = hi - f[i, j, n2]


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
