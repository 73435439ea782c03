"""Particle–grid geometry shared by the forcing schemes: boxes, solid volume fractions, colours.

Every particle owns, per velocity component, a box of B^3 staggered nodes around it (unwrapped
indices; periodic axes wrap, wall axes clip). In it the solid volume fraction of each node's control
volume follows the level-set formula of Kempe & Fröhlich (2012, JCP 231, eq. 32):
alpha = sum_m -phi_m H(-phi_m) / sum_m |phi_m| over the 8 corners of the control volume, phi the
signed distance to the sphere (negative inside).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.box import minimum_image

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(cache=True, inline="always")
def node_offset(comp, axis):
    """Ghosted index i of velocity component ``comp`` (MAC grid: on the faces normal to it, at
    cell centres along the other axes) sits at (i + offset) * h along ``axis``."""
    return 0.0 if comp == axis else -0.5


def box_size(radius_max: float, h: float, margin: int) -> int:
    return int(np.ceil(2.0 * radius_max / h)) + 2 * margin + 2


def box_origins(position: np.ndarray, spacing, B: int) -> np.ndarray:
    """origin[p, comp, axis]: unwrapped ghosted index of the first node of each particle box."""
    n = len(position)
    out = np.empty((n, 3, 3), dtype=np.int64)
    for c in range(3):
        for a in range(3):
            s = node_offset(c, a)
            centre = np.floor(position[:, a] / spacing[a] - s).astype(np.int64)
            out[:, c, a] = centre - B // 2 + 1
    return out


@nb.njit(cache=True, nogil=True)
def wrap_index(I, n, periodic, upper):
    """Ghosted interior index for unwrapped I, or -1 when I lies outside a wall-bounded axis.

    ``upper`` is the last valid interior index (n, or n-1 for the wall-normal component).
    """
    if periodic:
        return (I - 1) % n + 1
    if I < 1 or I > upper:
        return -1
    return I


@nb.njit(cache=True, nogil=True, inline="always")
def rigid_velocity(c, p, velocity, omega, rx, ry, rz):
    """Component c of u_p + omega_p x r (seed eq. 60)."""
    if c == 0:
        return velocity[p, 0] + omega[p, 1] * rz - omega[p, 2] * ry
    if c == 1:
        return velocity[p, 1] + omega[p, 2] * rx - omega[p, 0] * rz
    return velocity[p, 2] + omega[p, 0] * ry - omega[p, 1] * rx


@nb.njit(cache=True, nogil=True, inline="always")
def add_moment(t, c, rx, ry, rz, val):
    """t += r x (val e_c): the moment of a contribution to component c at r."""
    if c == 0:
        t[1] += rz * val
        t[2] -= ry * val
    elif c == 1:
        t[2] += rx * val
        t[0] -= rz * val
    else:
        t[0] += ry * val
        t[1] -= rx * val


@nb.njit(**_JIT)
def volume_fractions(position, radius, origin, spacing, B, alpha):
    """alpha[p, comp, i, j, k] for the boxes of every particle (Kempe & Fröhlich eq. 32)."""
    npart = position.shape[0]
    hx, hy, hz = spacing[0], spacing[1], spacing[2]
    for task in prange(npart * 3):
        p = task // 3
        c = task % 3
        r = radius[p]
        ox = (origin[p, c, 0] + node_offset(c, 0)) * hx - position[p, 0]
        oy = (origin[p, c, 1] + node_offset(c, 1)) * hy - position[p, 1]
        oz = (origin[p, c, 2] + node_offset(c, 2)) * hz - position[p, 2]
        # signed distance on the corner lattice (node +- h/2)
        phi = np.empty((B + 1, B + 1, B + 1))
        for i in range(B + 1):
            x = ox + (i - 0.5) * hx
            for j in range(B + 1):
                y = oy + (j - 0.5) * hy
                for k in range(B + 1):
                    z = oz + (k - 0.5) * hz
                    phi[i, j, k] = np.sqrt(x * x + y * y + z * z) - r
        # corners lie within half a cell diagonal of their node: beyond it alpha is 0 or 1 exactly
        reach = 0.5 * np.sqrt(hx * hx + hy * hy + hz * hz)
        for i in range(B):
            x = ox + i * hx
            for j in range(B):
                y = oy + j * hy
                for k in range(B):
                    z = oz + k * hz
                    d = np.sqrt(x * x + y * y + z * z) - r
                    if d > reach:
                        alpha[p, c, i, j, k] = 0.0
                        continue
                    if d < -reach:
                        alpha[p, c, i, j, k] = 1.0
                        continue
                    neg = 0.0
                    tot = 0.0
                    for di in range(2):
                        for dj in range(2):
                            for dk in range(2):
                                f = phi[i + di, j + dj, k + dk]
                                if f < 0.0:
                                    neg -= f
                                    tot -= f
                                else:
                                    tot += f
                    alpha[p, c, i, j, k] = neg / tot if tot > 0.0 else 1.0


@nb.njit(**_JIT)
def inside_momentum(u, v, w, position, origin, spacing, periodic, cells, B, alpha, out_lin, out_ang):
    """Volume-fraction-weighted integrals of u and r x u over each particle, per unit density."""
    npart = position.shape[0]
    dV = spacing[0] * spacing[1] * spacing[2]
    for p in prange(npart):
        lin = np.zeros(3)
        ang = np.zeros(3)
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            for i in range(B):
                I = wrap_index(origin[p, c, 0] + i, cells[0], periodic[0],
                               cells[0] - (1 if (c == 0 and not periodic[0]) else 0))
                if I < 0:
                    continue
                rx = (origin[p, c, 0] + i + node_offset(c, 0)) * spacing[0] - position[p, 0]
                for j in range(B):
                    J = wrap_index(origin[p, c, 1] + j, cells[1], periodic[1],
                                   cells[1] - (1 if (c == 1 and not periodic[1]) else 0))
                    if J < 0:
                        continue
                    ry = (origin[p, c, 1] + j + node_offset(c, 1)) * spacing[1] - position[p, 1]
                    for k in range(B):
                        a = alpha[p, c, i, j, k]
                        if a == 0.0:
                            continue
                        K = wrap_index(origin[p, c, 2] + k, cells[2], periodic[2],
                                       cells[2] - (1 if (c == 2 and not periodic[2]) else 0))
                        if K < 0:
                            continue
                        rz = (origin[p, c, 2] + k + node_offset(c, 2)) * spacing[2] - position[p, 2]
                        val = a * f[I, J, K] * dV
                        lin[c] += val
                        add_moment(ang, c, rx, ry, rz, val)
        for d in range(3):
            out_lin[p, d] = lin[d]
            out_ang[p, d] = ang[d]


def colour_groups(position: np.ndarray, reach: float, lengths, periodic) -> list[np.ndarray]:
    """Split particles into groups whose boxes (half-width ``reach``) never overlap (greedy colouring).

    Particles of one group can be forced in parallel without write conflicts; the groups run in
    order, so the result does not depend on the thread count.
    """
    n = len(position)
    if n == 0:
        return []
    colour = -np.ones(n, dtype=np.int64)
    L = np.asarray(lengths, float)
    for p in range(n):
        d = minimum_image(position - position[p], L, periodic)
        near = np.all(np.abs(d) < 2 * reach, axis=1)
        near[p] = False
        used = set(colour[near & (colour >= 0)].tolist())
        c = 0
        while c in used:
            c += 1
        colour[p] = c
    return [np.nonzero(colour == c)[0] for c in range(colour.max() + 1)]
