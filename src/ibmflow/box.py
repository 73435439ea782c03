"""The box: along a periodic axis the minimum image of a separation and positions wrapped into
the box, along a wall axis the gap between a sphere and a wall; ``near`` and ``wall_gap`` for
kernels, the others for arrays."""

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


@njit(cache=True, inline="always")
def wall_gap(x, r, length, wall):
    """Surface gap of a sphere at coordinate x (radius r) to wall ``wall`` = 2 axis + side (side
    0 at 0, side 1 at ``length``); negative when it overlaps the wall, in a kernel."""
    return (x - r) if wall % 2 == 0 else (length - x - r)


def wall_depth(x: np.ndarray, r: np.ndarray, length: float) -> np.ndarray:
    """How far each sphere reaches into the nearer of the two walls of an axis (> 0: overlap)."""
    return np.maximum(r - x, x - (length - r))
