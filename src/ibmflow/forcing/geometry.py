"""Particle–grid geometry shared by the forcing schemes: boxes, rigid velocities, colours.

Every particle owns, per velocity component, a box of B^3 staggered nodes around it (unwrapped
indices; periodic axes wrap, wall axes clip); the nodes it covers and their solid volume fractions
are in ``ibmflow.forcing.solid``.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ibmflow.box import minimum_image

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
        if 1 <= I <= n:  # the common case, without a division
            return I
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
