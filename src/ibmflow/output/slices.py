"""Planes of cell-centred fields, for images (Rerun) without building the whole 3-D field."""

from __future__ import annotations

import numpy as np

from ibmflow.box import image
from ibmflow.output.particles import particle_state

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
    if sim.fluid is None:
        return None
    n = sim.grid.cells[axis]
    k = min(int(position * n), n - 1)
    if field in _COMP:
        return _centred_component_plane(sim, _COMP[field], axis, k)
    if field == "speed":
        return np.sqrt(sum(_centred_component_plane(sim, c, axis, k) ** 2 for c in range(3)))
    if field == "pressure":
        return np.take(sim.fluid.phi, k, axis=axis) * sim.rho
    if field == "solid_fraction":
        return solid_fraction_plane(sim, axis, k)
    raise ValueError(f"unknown field {field!r}")


def solid_fraction_plane(sim, axis: int, k: int) -> np.ndarray:
    """Solid volume fraction of the cells of layer ``k``, from each cell centre's distance d to
    the sphere surfaces: clip((r - d) / h + 1/2, 0, 1), the linear smoothing of the indicator
    (h the smallest spacing); overlapping spheres take the largest value."""
    g = sim.grid
    others = [b for b in range(3) if b != axis]
    out = np.zeros((g.cells[others[0]], g.cells[others[1]]))
    p = particle_state(sim)
    if p is None:
        return out
    h = min(g.spacing)
    ca, cb = (g.centres(b)[1:-1] for b in others)
    cz = g.centres(axis)[k + 1]
    for x, r in zip(p.position, p.radius):
        d = [ca - x[others[0]], cb - x[others[1]], np.array(cz - x[axis])]
        for i, b in enumerate(others + [axis]):
            if g.periodic[b]:
                d[i] = image(d[i], g.lengths[b])
        dist = np.sqrt(d[0][:, None] ** 2 + d[1][None, :] ** 2 + d[2] ** 2)
        np.maximum(out, np.clip((r - dist) / h + 0.5, 0.0, 1.0), out=out)
    return out


def plane_image(plane: np.ndarray) -> np.ndarray:
    """(rows, cols) for display: the first remaining axis horizontal, the second pointing up."""
    return plane.T[::-1]
