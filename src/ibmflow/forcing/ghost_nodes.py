"""The ghost-cell scheme's geometry (ibmflow.forcing.ghost_cell): per run, its nodes inside the
sphere; the ghost nodes among them and the trilinear stencils of their image points."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.geometry import node_offset, wrap_index
from ibmflow.forcing.solid import GI, GJ, GK, LEN, RI, RJ, RK


@nb.njit(cache=True, nogil=True)
def _upper(c, a, cells, periodic):
    return cells[a] - (1 if (c == a and not periodic[a]) else 0)


@nb.njit(cache=True, nogil=True, inline="always")
def _offsets(p, c, run, t, origin, position, spacing, x):
    """x = a run's node t relative to the particle's centre."""
    x[0] = (origin[p, c, 0] + run[RI] + node_offset(c, 0)) * spacing[0] - position[p, 0]
    x[1] = (origin[p, c, 1] + run[RJ] + node_offset(c, 1)) * spacing[1] - position[p, 1]
    x[2] = (origin[p, c, 2] + run[RK] + t + node_offset(c, 2)) * spacing[2] - position[p, 2]


@nb.njit(cache=True, nogil=True, parallel=True)
def build_ghosts(position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
                 layers, lmin, npts, count_only, gstart, inside, gnode, rel, sten, st, smask):
    """Per run, the interval of its nodes inside the sphere (``inside[q]``: first, one past the
    last); the ghost nodes among them, particles in parallel. With count_only the number of
    ghost nodes per particle and component is returned, else the ghost arrays are filled from
    ``gstart[3 p + c]`` (flat node index, position relative to the centre, and per image point
    k < npts the trilinear stencil in slot k: 8 flat indices, the fractions t per axis, a bit per
    stencil node that lies inside the body or outside the domain)."""
    counts = np.zeros(3 * position.shape[0], dtype=np.int64)
    for p in prange(position.shape[0]):
        for c in range(3):
            counts[3 * p + c] = _ghosts(p, c, position, radius, origin, spacing, periodic, cells,
                                        shape, rstart, runs, layers, lmin, npts, count_only,
                                        0 if count_only else gstart[3 * p + c], inside, gnode,
                                        rel, sten, st, smask)
    return counts


@nb.njit(cache=True, nogil=True, inline="always")
def _is_ghost(x, r, spacing, layers=1):
    """Whether a node at x inside the sphere has a node outside it within ``layers`` nodes along
    an axis: along each axis the node ``layers`` away on the side farther from the centre is the
    farthest of them (rounding keeps that order), so 3 tests."""
    for a in range(3):
        sgn = -1.0 if x[a] < 0.0 else 1.0
        dn = 0.0
        for e in range(3):
            xe = x[e] + (sgn * layers * spacing[a] if e == a else 0.0)
            dn += xe * xe
        if dn >= r * r:
            return True
    return False


@nb.njit(cache=True, nogil=True, inline="always")
def _stencil(p, c, x, d, r, dist, position, spacing, periodic, cells, shape, sten, st, smask, g,
             k, s0, ia, sq):
    """Slot k of ghost g: the trilinear stencil of the point at ``dist`` from the centre along
    x (8 flat indices, the fractions per axis, a bit per node inside the body or outside the
    domain, which takes the boundary value)."""
    for a in range(3):
        xm = position[p, a] + x[a] * dist / d
        sa = xm / spacing[a] - node_offset(c, a)
        s0[a] = int(np.floor(sa))
        st[g, 3 * k + a] = sa - s0[a]
        for o in range(2):
            Ua = s0[a] + o
            xa = (Ua + node_offset(c, a)) * spacing[a] - position[p, a]
            sq[a, o] = xa * xa
            ia[a, o] = wrap_index(Ua, cells[a], periodic[a], _upper(c, a, cells, periodic))
    m = 0
    mask = 0
    for di in range(2):
        for dj in range(2):
            for dk in range(2):
                dd = sq[0, di] + sq[1, dj] + sq[2, dk]
                I, J, K = ia[0, di], ia[1, dj], ia[2, dk]
                valid = I >= 0 and J >= 0 and K >= 0
                sten[g, 8 * k + m] = (max(I, 1) * shape[1] + max(J, 1)) * shape[2] + max(K, 1)
                if np.sqrt(dd) < r or not valid:
                    mask |= 1 << m
                m += 1
    smask[g, k] = mask


@nb.njit(cache=True, nogil=True)
def _ghosts(p, c, position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
            layers, lmin, npts, count_only, g, inside, gnode, rel, sten, st, smask):
    """Counting, each run's inside interval is found and kept; filling visits only that."""
    g0 = g
    x = np.empty(3)
    s0 = np.empty(3, dtype=np.int64)
    ia = np.empty((3, 2), dtype=np.int64)
    sq = np.empty((3, 2))
    r = radius[p]
    # a node closer than r - layers h to the centre has every node within reach inside
    hmax = max(spacing[0], max(spacing[1], spacing[2]))
    shell = r - layers * hmax * (1.0 + 1e-9)
    for q in range(rstart[3 * p + c], rstart[3 * p + c + 1]):
        run = runs[q]
        first = (run[GI] * shape[1] + run[GJ]) * shape[2] + run[GK]
        lo, hi = (0, run[LEN]) if count_only else (inside[q, 0], inside[q, 1])
        nlo, nhi = -1, -1
        for tt in range(lo, hi):
            _offsets(p, c, run, tt, origin, position, spacing, x)
            d = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
            if d >= r:
                continue
            if nlo < 0:
                nlo = tt
            nhi = tt + 1
            if d < shell or d == 0.0 or not _is_ghost(x, r, spacing, layers):
                continue
            if not count_only:
                gnode[g] = first + tt
                for a in range(3):
                    rel[g, a] = x[a]
                # image points M_k = IB + l_k n, l_0 = max(|G - IB|, lmin) (the mirror 2 IB - G,
                # or farther out), l_1 = l_0 + h; their stencils
                ell = max(r - d, lmin)
                for k in range(npts):
                    _stencil(p, c, x, d, r, r + ell + k * hmax, position, spacing, periodic,
                             cells, shape, sten, st, smask, g, k, s0, ia, sq)
            g += 1
        if count_only:
            inside[q, 0], inside[q, 1] = (nlo, nhi) if nlo >= 0 else (0, 0)
    return g - g0
