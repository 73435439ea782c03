"""Cell-list neighbour search: candidate pairs whose surfaces are closer than a cutoff.

Particles are binned into cells no smaller than 2 r_max + cutoff and counting-sorted by cell, so
that each cell, and each run of consecutive cells along the last axis, is a contiguous range of
the sorted copy of the positions. Each particle is compared with the later particles (in that
order) of its own and the adjacent cells (minimum image on periodic axes), which finds every pair
once and keeps the cost linear in N. Pairs come out sorted by (i, j) with i < j, with the offsets
of each i's run (compressed rows), which the DEM uses for its force loop and to carry contact
history across rebuilds.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ibmflow.box import near

__all__ = ["candidate_pairs", "neighbour_rows", "sorted_neighbours", "rows_of"]


@njit(cache=True)
def _axis_cells(length, size):
    return max(1, int(length / size))


@njit(cache=True)
def _offsets(nc, periodic):
    """Distinct neighbour cells along one axis: row c holds count[c] cell indices."""
    out = np.empty((nc, 3), np.int64)
    count = np.zeros(nc, np.int64)
    for c in range(nc):
        for o in (-1, 0, 1):
            a = c + o
            if periodic:
                a %= nc
            elif a < 0 or a >= nc:
                continue
            dup = False
            for q in range(count[c]):
                if out[c, q] == a:
                    dup = True
            if not dup:
                out[c, count[c]] = a
                count[c] += 1
    return out, count


@njit(cache=True)
def _segments(nc, periodic):
    """Neighbour cells along the last axis as at most two runs [lo, hi) of cell indices per cell."""
    seg = np.empty((nc, 2, 2), np.int64)
    count = np.ones(nc, np.int64)
    for c in range(nc):
        lo, hi = c - 1, c + 2
        if nc <= 3 and periodic:  # every cell of the row is a neighbour
            seg[c, 0, 0], seg[c, 0, 1] = 0, nc
        elif not periodic:
            seg[c, 0, 0], seg[c, 0, 1] = max(lo, 0), min(hi, nc)
        elif lo < 0:
            seg[c, 0, 0], seg[c, 0, 1] = 0, hi
            seg[c, 1, 0], seg[c, 1, 1] = nc - 1, nc
            count[c] = 2
        elif hi > nc:
            seg[c, 0, 0], seg[c, 0, 1] = lo, nc
            seg[c, 1, 0], seg[c, 1, 1] = 0, 1
            count[c] = 2
        else:
            seg[c, 0, 0], seg[c, 0, 1] = lo, hi
    return seg, count


@njit(cache=True)
def neighbour_rows(pos, radius, lengths, periodic, cutoff):
    """Pairs i < j with |x_i - x_j| < r_i + r_j + cutoff, sorted by (i, j), as (pairs, rows):
    pairs (M, 2) int64 and rows (N + 1) int64, i's pairs being pairs[rows[i]:rows[i + 1]]."""
    pairs, rows, order = _search(pos, radius, lengths, periodic, cutoff, False)
    return pairs, rows


@njit(cache=True)
def sorted_neighbours(pos, radius, lengths, periodic, cutoff):
    """The cell order and the pairs numbered in it: (pairs, rows, order), particle order[s]
    being number s; pairs and rows as ``neighbour_rows`` gives them for pos[order]."""
    return _search(pos, radius, lengths, periodic, cutoff, True)


@njit(cache=True)
def _search(pos, radius, lengths, periodic, cutoff, renumber):
    n = pos.shape[0]
    rows = np.zeros(n + 1, np.int64)
    if n < 2:
        return np.empty((0, 2), np.int64), rows, np.arange(n)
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
    xs = np.empty((n, 3))
    rs = np.empty(n)
    for s in range(n):  # sorted copy, wrapped into the box on periodic axes
        for a in range(3):
            x = pos[order[s], a]
            if periodic[a] and (x < 0.0 or x >= lengths[a]):
                x -= lengths[a] * np.floor(x / lengths[a])
            xs[s, a] = x
        rs[s] = radius[order[s]]
    lx, ly, lz = lengths[0], lengths[1], lengths[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    cap = 4 * n + 16
    found = np.empty((cap, 2), np.int64)
    m = 0
    o0, n0 = _offsets(nc[0], px)
    o1, n1 = _offsets(nc[1], py)
    seg, n2 = _segments(nc[2], pz)
    for c0 in range(nc[0]):
        for c1 in range(nc[1]):
            own = (c0 * nc[1] + c1) * nc[2]
            for c2 in range(nc[2]):
                s0, s1 = start[own + c2], start[own + c2 + 1]
                if s0 == s1:
                    continue
                for q0 in range(n0[c0]):
                    for q1 in range(n1[c1]):
                        base = (o0[c0, q0] * nc[1] + o1[c1, q1]) * nc[2]
                        if base < own:  # a row entirely before this cell: found from its side
                            continue
                        for q in range(n2[c2]):
                            b0 = start[base + seg[c2, q, 0]]
                            b1 = start[base + seg[c2, q, 1]]
                            if b1 <= s0:
                                continue
                            for s in range(s0, s1):
                                xi, yi, zi, ri = xs[s, 0], xs[s, 1], xs[s, 2], rs[s]
                                for t in range(max(b0, s + 1), b1):
                                    dx = xi - xs[t, 0]
                                    dy = yi - xs[t, 1]
                                    dz = zi - xs[t, 2]
                                    dx = near(dx, lx, px)
                                    dy = near(dy, ly, py)
                                    dz = near(dz, lz, pz)
                                    rc = ri + rs[t] + cutoff
                                    if dx * dx + dy * dy + dz * dz < rc * rc:
                                        if m == cap:
                                            cap *= 2
                                            bigger = np.empty((cap, 2), np.int64)
                                            bigger[:m] = found[:m]
                                            found = bigger
                                        i, j = (s, t) if renumber else (order[s], order[t])
                                        if i > j:
                                            i, j = j, i
                                        found[m, 0] = i
                                        found[m, 1] = j
                                        m += 1
    # compressed rows by i, each row's partners sorted (insertion sort: a few per row)
    for q in range(m):
        rows[found[q, 0] + 1] += 1
    for i in range(n):
        rows[i + 1] += rows[i]
    out = np.empty((m, 2), np.int64)
    fill = rows[:-1].copy()
    for q in range(m):
        i = found[q, 0]
        out[fill[i], 0] = i
        out[fill[i], 1] = found[q, 1]
        fill[i] += 1
    for i in range(n):
        for q in range(rows[i] + 1, rows[i + 1]):
            j = out[q, 1]
            p = q - 1
            while p >= rows[i] and out[p, 1] > j:
                out[p + 1, 1] = out[p, 1]
                p -= 1
            out[p + 1, 1] = j
    return out, rows, order


@njit(cache=True)
def candidate_pairs(pos, radius, lengths, periodic, cutoff):
    """(M, 2) int64 pairs i < j with |x_i - x_j| < r_i + r_j + cutoff, sorted by (i, j)."""
    return neighbour_rows(pos, radius, lengths, periodic, cutoff)[0]


@njit(cache=True)
def rows_of(pairs, n):
    """The row offsets of pairs sorted by i (as ``neighbour_rows`` returns them)."""
    rows = np.zeros(n + 1, np.int64)
    for q in range(pairs.shape[0]):
        rows[pairs[q, 0] + 1] += 1
    for i in range(n):
        rows[i + 1] += rows[i]
    return rows
