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
    """
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    dxi2 = dxi * dxi
    dyi2 = dyi * dyi
    dzi2 = dzi * dzi
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            for k in range(1, nz + 1):
                uc = u[i, j, k]
                vc = v[i, j, k]
                wc = w[i, j, k]
                # x-momentum at (i+1/2, j, k)
                uuip = 0.25 * (u[i + 1, j, k] + uc) * (u[i + 1, j, k] + uc)
                uuim = 0.25 * (u[i - 1, j, k] + uc) * (u[i - 1, j, k] + uc)
                uvjp = 0.25 * (u[i, j + 1, k] + uc) * (v[i + 1, j, k] + vc)
                uvjm = 0.25 * (uc + u[i, j - 1, k]) * (v[i + 1, j - 1, k] + v[i, j - 1, k])
                uwkp = 0.25 * (u[i, j, k + 1] + uc) * (w[i + 1, j, k] + wc)
                uwkm = 0.25 * (uc + u[i, j, k - 1]) * (w[i + 1, j, k - 1] + w[i, j, k - 1])
                lap = ((u[i + 1, j, k] - 2.0 * uc + u[i - 1, j, k]) * dxi2
                       + (u[i, j + 1, k] - 2.0 * uc + u[i, j - 1, k]) * dyi2
                       + (u[i, j, k + 1] - 2.0 * uc + u[i, j, k - 1]) * dzi2)
                h = (-(uuip - uuim) * dxi - (uvjp - uvjm) * dyi - (uwkp - uwkm) * dzi
                     + nu_rk * lap)
                us[i, j, k] = uc + gdt * h + zdt * du[i, j, k] + cn * lap + fx
                du[i, j, k] = h
                # y-momentum at (i, j+1/2, k)
                uvip = 0.25 * (uc + u[i, j + 1, k]) * (vc + v[i + 1, j, k])
                uvim = 0.25 * (u[i - 1, j, k] + u[i - 1, j + 1, k]) * (vc + v[i - 1, j, k])
                vvjp = 0.25 * (vc + v[i, j + 1, k]) * (vc + v[i, j + 1, k])
                vvjm = 0.25 * (vc + v[i, j - 1, k]) * (vc + v[i, j - 1, k])
                wvkp = 0.25 * (wc + w[i, j + 1, k]) * (v[i, j, k + 1] + vc)
                wvkm = 0.25 * (w[i, j, k - 1] + w[i, j + 1, k - 1]) * (vc + v[i, j, k - 1])
                lap = ((v[i + 1, j, k] - 2.0 * vc + v[i - 1, j, k]) * dxi2
                       + (v[i, j + 1, k] - 2.0 * vc + v[i, j - 1, k]) * dyi2
                       + (v[i, j, k + 1] - 2.0 * vc + v[i, j, k - 1]) * dzi2)
                h = (-(uvip - uvim) * dxi - (vvjp - vvjm) * dyi - (wvkp - wvkm) * dzi
                     + nu_rk * lap)
                vs[i, j, k] = vc + gdt * h + zdt * dv[i, j, k] + cn * lap + fy
                dv[i, j, k] = h
                # z-momentum at (i, j, k+1/2)
                uwip = 0.25 * (wc + w[i + 1, j, k]) * (uc + u[i, j, k + 1])
                uwim = 0.25 * (wc + w[i - 1, j, k]) * (u[i - 1, j, k] + u[i - 1, j, k + 1])
                vwjp = 0.25 * (wc + w[i, j + 1, k]) * (vc + v[i, j, k + 1])
                vwjm = 0.25 * (wc + w[i, j - 1, k]) * (v[i, j - 1, k] + v[i, j - 1, k + 1])
                wwkp = 0.25 * (wc + w[i, j, k + 1]) * (wc + w[i, j, k + 1])
                wwkm = 0.25 * (wc + w[i, j, k - 1]) * (wc + w[i, j, k - 1])
                lap = ((w[i + 1, j, k] - 2.0 * wc + w[i - 1, j, k]) * dxi2
                       + (w[i, j + 1, k] - 2.0 * wc + w[i, j - 1, k]) * dyi2
                       + (w[i, j, k + 1] - 2.0 * wc + w[i, j, k - 1]) * dzi2)
                h = (-(uwip - uwim) * dxi - (vwjp - vwjm) * dyi - (wwkp - wwkm) * dzi
                     + nu_rk * lap)
                ws[i, j, k] = wc + gdt * h + zdt * dw[i, j, k] + cn * lap + fz
                dw[i, j, k] = h


@nb.njit(**_JIT)
def divergence(u, v, w, dxi, dyi, dzi, scale, out):
    """``out[i-1,j-1,k-1] = scale * div(u)`` at cell centres (out has no ghosts)."""
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    for i in prange(1, nx + 1):
        for j in range(1, ny + 1):
            for k in range(1, nz + 1):
                out[i - 1, j - 1, k - 1] = scale * (
                    (u[i, j, k] - u[i - 1, j, k]) * dxi
                    + (v[i, j, k] - v[i, j - 1, k]) * dyi
                    + (w[i, j, k] - w[i, j, k - 1]) * dzi)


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
            for k in range(1, nz + 1):
                pc = p[i, j, k]
                u[i, j, k] = us[i, j, k] - cx * (p[i + 1, j, k] - pc)
                v[i, j, k] = vs[i, j, k] - cy * (p[i, j + 1, k] - pc)
                w[i, j, k] = ws[i, j, k] - cz * (p[i, j, k + 1] - pc)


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
