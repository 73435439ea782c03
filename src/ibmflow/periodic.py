"""Periodic boxes: the minimum image of a separation, positions wrapped into the box; ``near``
for kernels, the others for arrays."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def near(d, length, periodic):
    """Minimum image of a difference of two wrapped coordinates (|d| < length), in a kernel."""
    if periodic:
        if d > 0.5 * length:
            d -= length
        elif d < -0.5 * length:
            d += length
    return d


def image(d, length: float):
    """One separation component (or an array of them) along a periodic axis, in [-L/2, L/2)."""
    return d - length * np.floor(d / length + 0.5)


def minimum_image(d: np.ndarray, lengths, periodic) -> np.ndarray:
    """Separations ``d`` (..., 3) with each periodic component in [-L/2, L/2), as a new array."""
    d = np.array(d, dtype=np.float64)
    for a in range(3):
        if periodic[a]:
            d[..., a] = image(d[..., a], lengths[a])
    return d


def wrap(position: np.ndarray, lengths, periodic) -> None:
    """Positions (n, 3) into [0, L) along the periodic axes, in place."""
    for a in range(3):
        if periodic[a]:
            position[:, a] %= lengths[a]
