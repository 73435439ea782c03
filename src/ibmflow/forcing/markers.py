"""Lagrangian markers on spheres and the kernels of direct forcing (``direct_forcing``): marker
stencils of the regularised delta kernel (seed eqs. 41–43), interpolation and spreading, and one
forcing pass (44–46); the marker systems are solved in ``marker_box``."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.geometry import add_moment, node_offset, rigid_velocity, wrap_index
from ibmflow.forcing.kernels import weights_1d

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


def sphere_markers(n: int) -> np.ndarray:
    """About n nearly uniform unit vectors, 6 m^2 with m = round(sqrt(n / 6)): cell centres of an
    m x m equiangular grid on each face of the cube, projected onto the sphere (Ronchi, Iacono &
    Paolucci 1996). The set is symmetric under reflection of each axis and under permutation of
    the axes, so a sphere on a symmetry plane of the flow feels no force across it from the
    layout of its markers (a Fibonacci lattice has no such symmetry)."""
    m = max(1, int(round((n / 6.0) ** 0.5)))
    t = np.tan(0.25 * np.pi * (-1.0 + (2.0 * np.arange(m) + 1.0) / m))
    a, b = (g.ravel() for g in np.meshgrid(t, t, indexing="ij"))
    one = np.ones_like(a)
    faces = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            p = np.empty((a.size, 3))
            p[:, axis] = sign * one
            p[:, (axis + 1) % 3] = a
            p[:, (axis + 2) % 3] = b
            faces.append(p)
    pts = np.concatenate(faces)
    return pts / np.linalg.norm(pts, axis=1)[:, None]


@nb.njit(cache=True, nogil=True, inline="always")
def _reflect(l, c, a, n, idx, w, na, top, base, B, IDX, W, LOC, beyond, mirror):
    """Kernel nodes of marker l beyond a wall of axis a, reflected (odd about the wall, the
    no-slip and no-penetration conditions): a tangential component's node at raw index i below
    the low wall reads 2 u_w - u at its mirror 1 - i (the ghost rule of ibmflow.grid, extended),
    one above the high wall 2 u_w - u at 2 n + 1 - i; the wall-normal component's node on a wall
    is zero and one beyond reads -u at its mirror. The mirror's weight is -w, merged into the
    kernel's own node where it has one; beyond[side] sums the reflected tangential weights (the
    2 u_w part, added by the caller). Without ``mirror`` a node beyond a wall reads the wall's
    velocity instead (weight 0 on the field, beyond[side] its weight: the u_w part)."""
    for m in range(n):
        if IDX[l, c, a, m] >= 0 or w[m] == 0.0:
            continue
        raw = idx[m]
        W[l, c, a, m] = 0.0
        if c == a:
            if raw == 0 or raw == na:
                continue  # on the wall: zero
            side = 0 if raw < 0 else 1
            mir = -raw if side == 0 else 2 * na - raw
        else:
            side = 0 if raw < 1 else 1
            mir = 1 - raw if side == 0 else 2 * na + 1 - raw
            beyond[side] += w[m]
        if not mirror or mir < 1 or mir > top:
            continue  # farther than the kernel's width beyond the wall: dropped
        merged = False
        for j in range(n):
            if idx[j] == mir and IDX[l, c, a, j] >= 0:
                W[l, c, a, j] -= w[m]
                merged = True
        if not merged and 0 <= mir - base < B:
            IDX[l, c, a, m] = mir
            W[l, c, a, m] = -w[m]
            LOC[l, c, a, m] = mir - base


@nb.njit(**_JIT)
def marker_stencils(position, mk_start, mk_dir, mk_r, spacing, periodic, cells, kind, B, IDX, W,
                    LOC, GMAP, IMG, mirror):
    """Per marker and component: wrapped node indices (-1 where none) and kernel weights along
    each axis, IDX[l, c, axis, :] and W[l, c, axis, :]; computed once per step (seed eqs. 41-43).
    Nodes beyond a wall are reflected (``_reflect``), so that the interpolation meets the walls'
    boundary conditions: a marker near a wall moving with it sees the wall's velocity, not the
    part of it its interior nodes carry. IMG[l, c, a, side] is the weight beyond the wall (the
    weight beyond along the wall axis times the kernel's along the others): the
    interpolation's constant part is that times u_w (twice that, reflected), and with it the
    images carry a marker's impulse to the wall (``DirectForcing``). LOC holds the same
    nodes as indices into a particle's local box of B nodes per axis (the wrapped interior
    index where a periodic axis is shorter than the box), for the marker system's matrix-free
    products; GMAP[p, c, axis, i] the field index of the box's node i (-1 outside a wall)."""
    for p in prange(position.shape[0]):
        idx = np.empty(4, dtype=np.int64)
        w = np.empty(4)
        for c in range(3):
            for a in range(3):
                if periodic[a] and B >= cells[a]:
                    for i in range(cells[a]):
                        GMAP[p, c, a, i] = i + 1
                    continue
                base = int(np.floor(position[p, a] / spacing[a] - node_offset(c, a))) - B // 2 + 1
                for i in range(B):
                    GMAP[p, c, a, i] = wrap_index(
                        base + i, cells[a], periodic[a],
                        cells[a] - (1 if (c == a and not periodic[a]) else 0))
        beyond = np.zeros((3, 2))
        for l in range(mk_start[p], mk_start[p + 1]):
            for c in range(3):
                beyond[:] = 0.0
                for a in range(3):
                    off = node_offset(c, a)
                    base = int(np.floor(position[p, a] / spacing[a] - off)) - B // 2 + 1
                    x = position[p, a] + mk_r[l] * mk_dir[l, a]
                    n = weights_1d(x, spacing[a], off, kind, idx, w)
                    top = cells[a] - (1 if (c == a and not periodic[a]) else 0)
                    for m in range(n):
                        I = wrap_index(idx[m], cells[a], periodic[a], top)
                        IDX[l, c, a, m] = I
                        W[l, c, a, m] = w[m]
                        if I < 0:
                            LOC[l, c, a, m] = -1
                        elif periodic[a] and B >= cells[a]:
                            LOC[l, c, a, m] = I - 1
                        else:
                            LOC[l, c, a, m] = idx[m] - base
                    if not periodic[a]:
                        _reflect(l, c, a, n, idx, w, cells[a], top, base, B, IDX, W, LOC,
                                 beyond[a], mirror)
                # the weight beyond each wall, times the kernel's along the other axes (the
                # constant part it gives is exact for walls moving on one axis)
                for a in range(3):
                    for side in range(2):
                        IMG[l, c, a, side] = 0.0
                        if beyond[a, side] != 0.0:
                            rest = 1.0
                            for b in range(3):
                                if b != a:
                                    sb = 0.0
                                    for m in range(n):
                                        if IDX[l, c, b, m] >= 0:
                                            sb += W[l, c, b, m]
                                    rest *= sb
                            IMG[l, c, a, side] = beyond[a, side] * rest


@nb.njit(cache=True, nogil=True, inline="always")
def _interp(f, ix, iy, iz, wx, wy, wz, nx):
    U = 0.0
    for a in range(nx):
        if ix[a] < 0:
            continue
        for b in range(nx):
            if iy[b] < 0:
                continue
            wab = wx[a] * wy[b]
            for e in range(nx):
                if iz[e] >= 0:
                    U += wab * wz[e] * f[ix[a], iy[b], iz[e]]
    return U


@nb.njit(cache=True, nogil=True, inline="always")
def _spread(f, ix, iy, iz, wx, wy, wz, nx, val):
    for a in range(nx):
        if ix[a] < 0:
            continue
        for b in range(nx):
            if iy[b] < 0:
                continue
            wab = wx[a] * wy[b] * val
            for e in range(nx):
                if iz[e] >= 0:
                    f[ix[a], iy[b], iz[e]] += wab * wz[e]


@nb.njit(**_JIT)
def force_markers(u, v, w, members, velocity, omega, mk_start, mk_dir, mk_r, mk_dv, IDX, W,
                  AFF, nx, h3, force, torque, xs):
    """One forcing pass over the markers of ``members``; writes the impulse per unit density,
    and adds each marker's to xs[l, c]."""
    for m in prange(members.shape[0]):
        p = members[m]
        fs = np.zeros(3)
        ts = np.zeros(3)
        for l in range(mk_start[p], mk_start[p + 1]):
            r = mk_r[l]
            rx, ry, rz = r * mk_dir[l, 0], r * mk_dir[l, 1], r * mk_dir[l, 2]
            scale = mk_dv[l] / h3
            for c in range(3):
                f = u if c == 0 else (v if c == 1 else w)
                ud = rigid_velocity(c, p, velocity, omega, rx, ry, rz) - AFF[l, c]
                ix, iy, iz = IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2]
                wx, wy, wz = W[l, c, 0], W[l, c, 1], W[l, c, 2]
                dF = ud - _interp(f, ix, iy, iz, wx, wy, wz, nx)  # dt * F_l (seed eq. 44)
                _spread(f, ix, iy, iz, wx, wy, wz, nx, dF * scale)
                xs[l, c] += dF
                val = dF * mk_dv[l]
                fs[c] += val
                add_moment(ts, c, rx, ry, rz, val)
        for d in range(3):
            force[p, d] = fs[d]
            torque[p, d] = ts[d]


@nb.njit(cache=True, nogil=True)
def spread_component(buf, c, IDX, W, nx, vals):
    """buf += sum_l vals[l] delta_h(x - X_l) on component c's nodes (serial: markers share nodes)."""
    for l in range(vals.shape[0]):
        if vals[l] != 0.0:
            _spread(buf, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                    W[l, c, 2], nx, vals[l])


@nb.njit(**_JIT)
def interp_component(f, c, IDX, W, nx, ok, out):
    for l in prange(out.shape[0]):
        out[l] = _interp(f, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                         W[l, c, 2], nx) if ok[l] else 0.0


def contact_zone(position, radius, mk_start, mk_dir, mk_r, lengths, periodic, width):
    """The markers that lie within ``width`` of another particle's surface, as (marker, that
    particle) pairs: where two particles nearly touch, their markers' kernels share grid nodes."""
    n = len(radius)
    none = (np.zeros(0, np.int64), np.zeros(0, np.int64))
    if n < 2 or width <= 0.0:
        return none
    from scipy.spatial import cKDTree

    L, per = np.asarray(lengths, float), np.asarray(periodic, bool)
    # a periodic axis wraps; any other axis gets a period no pair can span
    pts = np.where(per, np.mod(position, L), position - position.min(axis=0))
    box = np.where(per, L, 4.0 * (np.ptp(position, axis=0) + L))
    pairs = cKDTree(pts, boxsize=box).query_pairs(2.0 * radius.max() + width,
                                                  output_type="ndarray")
    if not len(pairs):
        return none
    a = np.concatenate([pairs[:, 0], pairs[:, 1]])
    b = np.concatenate([pairs[:, 1], pairs[:, 0]])
    sep = position[a] - position[b]
    sep -= np.where(per, L * np.round(sep / L), 0.0)
    cnt = mk_start[a + 1] - mk_start[a]
    rows = np.repeat(np.arange(len(a)), cnt)
    m = np.repeat(mk_start[a], cnt) + np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    d = sep[rows] + mk_r[m, None] * mk_dir[m]
    hit = np.einsum("ij,ij->i", d, d) < (radius[b[rows]] + width) ** 2
    return m[hit], b[rows[hit]]
