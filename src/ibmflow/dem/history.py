"""Contact history carried across neighbour-list rebuilds, matched by pair key i * N + j."""

import numpy as np
from numba import njit


@njit(cache=True)
def remap_history(old_pairs, old_hist, new_pairs, n):
    """History rows of new_pairs taken from old_pairs where the pair persists, else zero.

    Both pair lists are sorted by key (as ``candidate_pairs`` returns them).
    """
    new_hist = np.zeros((new_pairs.shape[0], old_hist.shape[1]))
    if old_hist.shape[1] == 0:
        return new_hist
    p = 0
    for m in range(new_pairs.shape[0]):
        key = new_pairs[m, 0] * n + new_pairs[m, 1]
        while p < old_pairs.shape[0] and old_pairs[p, 0] * n + old_pairs[p, 1] < key:
            p += 1
        if p < old_pairs.shape[0] and old_pairs[p, 0] * n + old_pairs[p, 1] == key:
            new_hist[m, :] = old_hist[p, :]
    return new_hist


@njit(cache=True)
def carry_history(old_pairs, old_hist, rel, new_pairs, n):
    """``remap_history`` across a renumbering: particle i of old_pairs is rel[i] in new_pairs.

    The old pairs, renumbered, are put in key order (counting sort by the first index, then
    insertion sort of each row's few partners) and merged with new_pairs.
    """
    m_old = old_pairs.shape[0]
    nh = old_hist.shape[1]
    if nh == 0 or m_old == 0:
        return np.zeros((new_pairs.shape[0], nh))
    a = np.empty(m_old, np.int64)
    b = np.empty(m_old, np.int64)
    rows = np.zeros(n + 1, np.int64)
    for q in range(m_old):
        i, j = rel[old_pairs[q, 0]], rel[old_pairs[q, 1]]
        if i > j:
            i, j = j, i
        a[q] = i
        b[q] = j
        rows[i + 1] += 1
    for i in range(n):
        rows[i + 1] += rows[i]
    pairs = np.empty((m_old, 2), np.int64)
    src = np.empty(m_old, np.int64)
    fill = rows[:-1].copy()
    for q in range(m_old):
        k = fill[a[q]]
        pairs[k, 0] = a[q]
        pairs[k, 1] = b[q]
        src[k] = q
        fill[a[q]] += 1
    for i in range(n):
        for q in range(rows[i] + 1, rows[i + 1]):
            j, s = pairs[q, 1], src[q]
            p = q - 1
            while p >= rows[i] and pairs[p, 1] > j:
                pairs[p + 1, 1] = pairs[p, 1]
                src[p + 1] = src[p]
                p -= 1
            pairs[p + 1, 1] = j
            src[p + 1] = s
    hist = np.empty((m_old, nh))
    for q in range(m_old):
        hist[q, :] = old_hist[src[q], :]
    return remap_history(pairs, hist, new_pairs, n)
