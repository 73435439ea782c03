"""Planes of cell-centred fields, for images (Rerun) without building the whole 3-D field."""

from __future__ import annotations

import numpy as np

_COMP = {"u": 0, "v": 1, "w": 2}


def _centred_component_plane(sim, c: int, axis: int, k: int) -> np.ndarray:
    """Velocity component ``c`` at the cell centres of layer ``k`` (0-based) normal to ``axis``."""
    f = sim.fluid.velocity[c]
    inner = [slice(1, -1)] * 3
    lo = list(inner)
    lo[c] = slice(0, -2)
    inner[axis] = k + 1
    if c == axis:
        lo[axis] = k
    else:
        lo[axis] = k + 1
    return 0.5 * (f[tuple(inner)] + f[tuple(lo)])


def field_plane(sim, field: str, axis: int, position: float) -> np.ndarray | None:
    """2-D array of ``field`` on the cell layer normal to ``axis`` nearest ``position`` (a
    fraction of the box); axes in xyz order without ``axis``. None when the field is unavailable."""
    n = sim.grid.cells[axis]
    k = min(int(position * n), n - 1)
    if field in _COMP:
        return _centred_component_plane(sim, _COMP[field], axis, k)
    if field == "speed":
        return np.sqrt(sum(_centred_component_plane(sim, c, axis, k) ** 2 for c in range(3)))
    if field == "pressure":
        return np.take(sim.fluid.phi, k, axis=axis) * sim.rho
    if field == "solid_fraction":
        fn = getattr(getattr(sim, "forcing", None), "solid_fraction", None)
        if fn is None:
            return None
        return np.take(np.asarray(fn()), k, axis=axis)
    raise ValueError(f"unknown field {field!r}")


def plane_image(plane: np.ndarray) -> np.ndarray:
    """(rows, cols) for display: the first remaining axis horizontal, the second pointing up."""
    return plane.T[::-1]
