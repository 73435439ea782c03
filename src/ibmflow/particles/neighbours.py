"""Cell-list neighbour search: candidate pairs whose surfaces are closer than a cutoff.

Particles are binned into cells no smaller than 2 r_max + cutoff; each particle is compared with
the particles of its own and the adjacent cells (minimum image on periodic axes), so the cost is
linear in N. Pairs come out sorted by (i, j) with i < j, which the DEM uses to carry contact
history across rebuilds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["candidate_pairs", "min_image"]


@njit(cache=True)
def min_image(d, length, periodic):
    if periodic:
        d -= length * np.floor(d / length + 0.5)
    return d


@njit(cache=True)
def _axis_cells(length, size):
    return max(1, int(length / size))


@njit(cache=True)
def candidate_pairs(pos, radius, lengths, periodic, cutoff):
    """(M, 2) int64 pairs i < j with |x_i - x_j| < r_i + r_j + cutoff, sorted by (i, j)."""
    n = pos.shape[0]
    if n < 2:
        return np.empty((0, 2), np.int64)
    rmax = radius.max()
    size = 2.0 * rmax + cutoff
    nc = np.empty(3, np.int64)
    lo = np.empty(3)
    width = np.empty(3)
    for a in range(3):
        if periodic[a]:
            lo[a] = 0.0
            span = lengths[a]
        else:  # particles may sit slightly outside the box: bin over their extent
            lo[a] = min(0.0, pos[:, a].min())
            span = max(lengths[a], pos[:, a].max()) - lo[a]
        nc[a] = _axis_cells(span, size)
        width[a] = span / nc[a]
    cell = np.empty(n, np.int64)
    for i in range(n):
        c = 0
        for a in range(3):
            ia = int(np.floor((pos[i, a] - lo[a]) / width[a]))
            if periodic[a]:
                ia %= nc[a]
            ia = min(max(ia, 0), nc[a] - 1)
            c = c * nc[a] + ia
        cell[i] = c
    ncell = nc[0] * nc[1] * nc[2]
    start = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        start[cell[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    order = np.empty(n, np.int64)
    fill = start[:-1].copy()
    for i in range(n):
        order[fill[cell[i]]] = i
        fill[cell[i]] += 1
    # distinct neighbour offsets per axis (fewer than three cells: no double visits)
    offs = np.zeros((3, 3), np.int64)
    noff = np.zeros(3, np.int64)
    for a in range(3):
        if nc[a] == 1:
            noff[a] = 1
        elif nc[a] == 2 and periodic[a]:
            offs[a, 1] = 1
            noff[a] = 2
        else:
            offs[a, 0], offs[a, 1], offs[a, 2] = -1, 0, 1
            noff[a] = 3
    cap = 8 * n + 16
    out = np.empty((cap, 2), np.int64)
    m = 0
    for i in range(n):
        m0 = m
        ci = cell[i]
        c2 = ci % nc[2]
        c1 = (ci // nc[2]) % nc[1]
        c0 = ci // (nc[1] * nc[2])
        for o0 in range(noff[0]):
            a0 = c0 + offs[0, o0]
            if periodic[0]:
                a0 %= nc[0]
            elif a0 < 0 or a0 >= nc[0]:
                continue
            for o1 in range(noff[1]):
                a1 = c1 + offs[1, o1]
                if periodic[1]:
                    a1 %= nc[1]
                elif a1 < 0 or a1 >= nc[1]:
                    continue
                for o2 in range(noff[2]):
                    a2 = c2 + offs[2, o2]
                    if periodic[2]:
                        a2 %= nc[2]
                    elif a2 < 0 or a2 >= nc[2]:
                        continue
                    cc = (a0 * nc[1] + a1) * nc[2] + a2
                    for s in range(start[cc], start[cc + 1]):
                        j = order[s]
                        if j <= i:
                            continue
                        r2 = 0.0
                        for a in range(3):
                            d = min_image(pos[i, a] - pos[j, a], lengths[a], periodic[a])
                            r2 += d * d
                        rc = radius[i] + radius[j] + cutoff
                        if r2 < rc * rc:
                            if m == cap:
                                cap *= 2
                                bigger = np.empty((cap, 2), np.int64)
                                bigger[:m] = out[:m]
                                out = bigger
                            out[m, 0] = i
                            out[m, 1] = j
                            m += 1
        for q in range(m0 + 1, m):  # insertion sort of i's few partners: output sorted by (i, j)
            j = out[q, 1]
            p = q - 1
            while p >= m0 and out[p, 1] > j:
                out[p + 1, 1] = out[p, 1]
                p -= 1
            out[p + 1, 1] = j
    return out[:m].copy()
