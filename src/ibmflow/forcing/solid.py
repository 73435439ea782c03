"""The nodes a particle covers, as runs along the last axis, with their solid volume fractions.

Per particle and velocity component, the staggered nodes within half a cell diagonal of the sphere
(the only ones whose control volume can be partly solid) are listed row by row: a run is one (i, j)
row of consecutive interior nodes, kept as its first index and length, so the kernels over it walk
memory in order and store one fraction per node. Each node's fraction is the level-set formula of
Kempe & Fröhlich (2012, JCP 231, eq. 32), alpha = sum_m -phi_m H(-phi_m) / sum_m |phi_m| over the 8
corners of its control volume (phi the signed distance to the sphere, negative inside), with the
corners of a row shared between neighbouring nodes. Nodes, order and arithmetic are those of the
particle's box of B^3 nodes (``geometry.box_origins``), so every sum over them is the same.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.geometry import node_offset, rigid_velocity, wrap_index
from ibmflow.prefetch import AHEAD, prefetch
from ibmflow.workspace import Workspace

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")

# columns of a run: local box indices i, j, k of its first node, ghosted grid indices I, J, K of
# it, its length and the offset of its first node in the per-node arrays
RI, RJ, RK, GI, GJ, GK, LEN, NODE = range(8)
RUN_COLUMNS = 8


@nb.njit(cache=True, nogil=True, inline="always")
def _upper(c, a, cells, periodic):
    return cells[a] - (1 if (c == a and not periodic[a]) else 0)


@nb.njit(cache=True, nogil=True, inline="always")
def _corner(ox, oy, oz, hx, hy, hz, i, j, k, r):
    """Signed distance at corner lattice point (i, j, k) of a box (node i sits between corner
    points i and i + 1)."""
    x = ox + (i - 0.5) * hx
    y = oy + (j - 0.5) * hy
    z = oz + (k - 0.5) * hz
    return np.sqrt(x * x + y * y + z * z) - r


@nb.njit(cache=True, nogil=True, inline="always")
def _fraction(x, y, z, r, reach, i, j, k, kp, plane, ox, oy, oz, hx, hy, hz):
    """alpha of node (i, j, k) at (x, y, z) from the centre; ``plane`` holds the corners of
    lattice planes kp - 1 and kp (reused when kp == k). Returns alpha and the plane now held."""
    d = np.sqrt(x * x + y * y + z * z) - r
    if d > reach:
        return 0.0, kp
    if d < -reach:
        return 1.0, kp
    for di in range(2):
        for dj in range(2):
            plane[di, dj, 0] = plane[di, dj, 1] if kp == k else \
                _corner(ox, oy, oz, hx, hy, hz, i + di, j + dj, k, r)
    for di in range(2):
        for dj in range(2):
            plane[di, dj, 1] = _corner(ox, oy, oz, hx, hy, hz, i + di, j + dj, k + 1, r)
    neg = 0.0
    tot = 0.0
    for di in range(2):
        for dj in range(2):
            for dk in range(2):  # without branches: the corners' signs are mixed here
                f = plane[di, dj, dk]
                neg -= min(f, 0.0)
                tot += abs(f)
    return (neg / tot if tot > 0.0 else 1.0), k + 1


@nb.njit(cache=True, nogil=True, inline="always")
def _near(rho2, oz, k, hz, near2):
    z = oz + k * hz
    return rho2 + z * z <= near2


@nb.njit(cache=True, nogil=True)
def _span(rho2, oz, hz, near2, lo, hi):
    """First and last k in [lo, hi] with rho2 + (oz + k hz)^2 <= near2 (-1, -1 if none): from
    the roots, then corrected node by node against that test, so it is the scan's answer."""
    t = near2 - rho2
    if t < 0.0:
        return -1, -1
    s = np.sqrt(t)
    kf = max(lo, int(np.ceil((-s - oz) / hz)))
    while kf > lo and _near(rho2, oz, kf - 1, hz, near2):
        kf -= 1
    while kf <= hi and not _near(rho2, oz, kf, hz, near2):
        kf += 1
    if kf > hi:
        return -1, -1
    kl = max(kf, min(hi, int(np.floor((s - oz) / hz))))
    while kl < hi and _near(rho2, oz, kl + 1, hz, near2):
        kl += 1
    while not _near(rho2, oz, kl, hz, near2):
        kl -= 1
    return kf, kl


@nb.njit(cache=True, nogil=True)
def _task(p, c, position, radius, origin, spacing, periodic, cells, B, fill, r0, n0, runs,
          frac):
    """Runs of particle p, component c: counted (fill False) or written from run r0, node n0.
    Returns (runs, nodes)."""
    hx, hy, hz = spacing[0], spacing[1], spacing[2]
    r = radius[p]
    ox = (origin[p, c, 0] + node_offset(c, 0)) * hx - position[p, 0]
    oy = (origin[p, c, 1] + node_offset(c, 1)) * hy - position[p, 1]
    oz = (origin[p, c, 2] + node_offset(c, 2)) * hz - position[p, 2]
    reach = 0.5 * np.sqrt(hx * hx + hy * hy + hz * hz)
    # a node within reach of the surface: a superset of the exact test (alpha 0 beyond it)
    near2 = (r + reach) * (r + reach) * (1.0 + 1e-9)
    outer = r + reach + hz
    nz, pz, top = cells[2], periodic[2], _upper(c, 2, cells, periodic)
    nr, nn = 0, 0
    plane = np.empty((2, 2, 2))  # corners (di, dj) of two neighbouring lattice planes
    for i in range(B):
        I = wrap_index(origin[p, c, 0] + i, cells[0], periodic[0], _upper(c, 0, cells, periodic))
        if I < 0:
            continue
        x = ox + i * hx
        for j in range(B):
            J = wrap_index(origin[p, c, 1] + j, cells[1], periodic[1],
                           _upper(c, 1, cells, periodic))
            if J < 0:
                continue
            y = oy + j * hy
            rho2 = x * x + y * y
            s2 = outer * outer - rho2
            if s2 <= 0.0:
                continue
            s = np.sqrt(s2)
            lo = max(0, int(np.floor((-s - oz) / hz)) - 1)
            hi = min(B - 1, int(np.ceil((s - oz) / hz)) + 1)
            first, last = _span(rho2, oz, hz, near2, lo, hi)
            if first < 0:
                continue
            if not fill:  # the row's nodes and runs, without visiting them
                U = origin[p, c, 2] + first
                L = last - first + 1
                if pz:
                    nn += L
                    nr += 1 + (wrap_index(U, nz, pz, top) - 1 + L - 1) // nz  # seam crossings
                else:
                    m = min(U + L - 1, top) - max(U, 1) + 1
                    if m > 0:
                        nn += m
                        nr += 1
                continue
            kp = -2  # the lattice plane held in plane[:, :, 1]
            K = wrap_index(origin[p, c, 2] + first, nz, pz, top)
            U = origin[p, c, 2] + first
            prev = -2
            length = 0
            for k in range(first, last + 1):
                if k > first:  # the next node's ghosted index, without a division
                    U += 1
                    if pz:
                        K = K + 1 if K < nz else 1
                    else:
                        K = U if 1 <= U <= top else -1
                if K < 0:
                    prev = -2
                    continue
                if K != prev + 1:  # a new run: the row starts, wraps or re-enters
                    if fill:
                        if nr > 0 and length > 0:
                            runs[r0 + nr - 1, LEN] = length
                        row = runs[r0 + nr]
                        row[RI], row[RJ], row[RK] = i, j, k
                        row[GI], row[GJ], row[GK] = I, J, K
                        row[NODE] = n0 + nn
                    nr += 1
                    length = 0
                prev = K
                length += 1
                if fill:
                    a, kp = _fraction(x, y, oz + k * hz, r, reach, i, j, k, kp, plane,
                                      ox, oy, oz, hx, hy, hz)
                    frac[n0 + nn] = a
                nn += 1
            if fill and length > 0:
                runs[r0 + nr - 1, LEN] = length
    return nr, nn


@nb.njit(**_JIT)
def count_runs(position, radius, origin, spacing, periodic, cells, B, nruns, nnodes):
    e2 = np.zeros((0, RUN_COLUMNS), np.int64)
    e1 = np.zeros(0)
    for task in prange(position.shape[0] * 3):
        nruns[task], nnodes[task] = _task(task // 3, task % 3, position, radius, origin, spacing,
                                          periodic, cells, B, False, 0, 0, e2, e1)


@nb.njit(**_JIT)
def fill_runs(position, radius, origin, spacing, periodic, cells, B, rstart, nstart, runs, frac):
    for task in prange(position.shape[0] * 3):
        _task(task // 3, task % 3, position, radius, origin, spacing, periodic, cells, B, True,
              rstart[task], nstart[task], runs, frac)


class SolidRuns:
    """The covered nodes of every particle at the current positions: ``runs`` (one row per run,
    columns RI..NODE), ``rstart[3 p + c]`` the first run of particle p's component c, ``frac`` the
    solid volume fraction per node. With a ``Workspace``, runs and fractions live in its buffers
    (valid until the next geometry)."""

    def __init__(self, state, origin, grid, B, work: Workspace | None = None):
        work = work or Workspace()
        n = len(state)
        args = (state.position, state.radius, origin, np.array(grid.spacing),
                np.array(grid.periodic), np.array(grid.cells), B)
        nruns = np.zeros(3 * n, np.int64)
        nnodes = np.zeros(3 * n, np.int64)
        count_runs(*args, nruns, nnodes)
        self.rstart = np.concatenate(([0], np.cumsum(nruns))).astype(np.int64)
        self.nstart = np.concatenate(([0], np.cumsum(nnodes))).astype(np.int64)
        self.runs = work.take("runs", (int(self.rstart[-1]), RUN_COLUMNS), np.int64)
        self.frac = work.take("frac", int(self.nstart[-1]))
        fill_runs(*args, self.rstart, self.nstart, self.runs, self.frac)
        self.origin = origin

    @property
    def nodes(self) -> int:
        return self.frac.size


@nb.njit(cache=True, nogil=True, inline="always")
def run_offsets(p, c, run, origin, position, spacing):
    """rx, ry of a run's row and rz of its first node, relative to the particle's centre."""
    rx = (origin[p, c, 0] + run[RI] + node_offset(c, 0)) * spacing[0] - position[p, 0]
    ry = (origin[p, c, 1] + run[RJ] + node_offset(c, 1)) * spacing[1] - position[p, 1]
    rz = (origin[p, c, 2] + run[RK] + node_offset(c, 2)) * spacing[2] - position[p, 2]
    return rx, ry, rz


@nb.njit(cache=True, nogil=True, inline="always")
def run_rigid(p, c, run, origin, position, spacing, velocity, omega):
    """rx, ry, rz0 of ``run_offsets`` and a, b of the rigid velocity along the run, u_s = a + b rz
    (seed eq. 60)."""
    rx, ry, rz0 = run_offsets(p, c, run, origin, position, spacing)
    a = rigid_velocity(c, p, velocity, omega, rx, ry, 0.0)
    b = omega[p, 1] if c == 0 else (-omega[p, 0] if c == 1 else 0.0)
    return rx, ry, rz0, a, b


@nb.njit(cache=True, nogil=True, inline="always")
def _first(run, shape):
    """Flat (C order) index of a run's first node in a ghosted field of ``shape``."""
    return (run[GI] * shape[1] + run[GJ]) * shape[2] + run[GK]


@nb.njit(cache=True, nogil=True, inline="always")
def _prefetch_run(f, aux, runs, q, end, shape):
    """Prefetch the field nodes of run q + AHEAD (when it is one of [.., end)) and its first
    entry of the per-node array ``aux``."""
    qa = q + AHEAD
    if qa < end:
        b = (runs[qa, GI] * shape[1] + runs[qa, GJ]) * shape[2] + runs[qa, GK]
        prefetch(f, b)
        prefetch(f, b + runs[qa, LEN] - 1)
        prefetch(aux, runs[qa, NODE])


def flat(fields):
    """The ghosted fields as flat views (the run kernels index them by ``_first``)."""
    for f in fields:
        if not f.flags.c_contiguous:
            raise ValueError("a velocity field for the run kernels must be C-contiguous")
    return tuple(f.reshape(-1) for f in fields), np.array(fields[0].shape, np.int64)


@nb.njit(cache=True, nogil=True, inline="always")
def _moment(t, c, rx, ry, s0, s1):
    """t += sum over a run of r x (val e_c), given s0 = sum val and s1 = sum rz val."""
    if c == 0:
        t[1] += s1
        t[2] -= ry * s0
    elif c == 1:
        t[2] += rx * s0
        t[0] -= s1
    else:
        t[0] += ry * s0
        t[1] -= rx * s0


@nb.njit(**_JIT)
def inside_momentum(u, v, w, shape, position, origin, spacing, rstart, runs, frac, out_lin, out_ang):
    """Volume-fraction-weighted integrals of u and r x u over each particle, per unit density."""
    dV = spacing[0] * spacing[1] * spacing[2]
    hz = spacing[2]
    for p in prange(position.shape[0]):
        lin = np.zeros(3)
        ang = np.zeros(3)
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            end = rstart[3 * p + c + 1]
            for q in range(rstart[3 * p + c], end):
                _prefetch_run(f, frac, runs, q, end, shape)
                run = runs[q]
                rx, ry, rz0 = run_offsets(p, c, run, origin, position, spacing)
                b = _first(run, shape)
                n0 = run[NODE]
                s0 = 0.0
                s1 = 0.0
                for t in range(run[LEN]):
                    val = frac[n0 + t] * f[b + t]
                    s0 += val
                    s1 += (rz0 + t * hz) * val
                lin[c] += s0 * dV
                _moment(ang, c, rx, ry, s0 * dV, s1 * dV)
        for d in range(3):
            out_lin[p, d] = lin[d]
            out_ang[p, d] = ang[d]
