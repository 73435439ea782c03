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
