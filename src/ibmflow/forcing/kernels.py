"""Regularised delta kernels (1-D factors; the 3-D kernel is their product over h^3)."""

from __future__ import annotations

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True, inline="always")
def peskin4(r):
    """Peskin's 4-point kernel (Peskin 2002; seed eq. 43), support |r| < 2."""
    a = abs(r)
    if a < 1.0:
        return (3.0 - 2.0 * a + np.sqrt(1.0 + 4.0 * a - 4.0 * a * a)) / 8.0
    if a < 2.0:
        return (5.0 - 2.0 * a - np.sqrt(-7.0 + 12.0 * a - 4.0 * a * a)) / 8.0
    return 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def roma3(r):
    """Roma, Peskin & Berger (1999) 3-point kernel, support |r| < 1.5."""
    a = abs(r)
    if a < 0.5:
        return (1.0 + np.sqrt(1.0 - 3.0 * a * a)) / 3.0
    if a < 1.5:
        b = 1.0 - a
        return (5.0 - 3.0 * a - np.sqrt(1.0 - 3.0 * b * b)) / 6.0
    return 0.0


KERNELS = {"peskin4": 0, "roma3": 1}
SUPPORT = {"peskin4": 4, "roma3": 3}


@nb.njit(cache=True, nogil=True)
def weights_1d(x, h, offset, kind, idx, w):
    """Nodes and weights along one axis for a point at x; returns how many (3 or 4)."""
    s = x / h - offset  # position in node-index units
    if kind == 0:
        i0 = int(np.floor(s)) - 1
        for m in range(4):
            idx[m] = i0 + m
            w[m] = peskin4(s - (i0 + m))
        return 4
    i0 = int(np.floor(s + 0.5)) - 1
    for m in range(3):
        idx[m] = i0 + m
        w[m] = roma3(s - (i0 + m))
    return 3
