"""Figures of a DEM state: energies, contacts, coordination number, packing fraction.

- coordination number Z = 2 N_c / N, N_c the sphere-sphere contacts (surface gap h < 0);
  sphere-wall contacts are counted apart;
- bed height along gravity (when gravity points at a wall, the floor): H = 2 sum V_i z_i / sum V_i,
  z measured from the floor (a bed of uniform solid fraction on [0, H] has its centroid at H/2);
- packing fraction: solid volume over slab volume in the bulk slab [d, H - d] (d the largest
  diameter, excluding the ordered layer at the floor and the rough top), each sphere cut exactly
  by the slab planes; a bed thinner than 3 d, or no floor, uses the whole bed (or the box).
"""

from __future__ import annotations

import math

import numpy as np

from ibmflow.box import minimum_image

__all__ = ["packing_summary", "slab_volume", "contact_counts", "max_overlap"]


def slab_volume(centre: np.ndarray, radius: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Volume of each sphere between the planes z = lo and z = hi: int pi (r^2 - t^2) dt."""
    t0 = np.clip(lo - centre, -radius, radius)
    t1 = np.clip(hi - centre, -radius, radius)
    prim = lambda t: math.pi * (radius**2 * t - t**3 / 3.0)  # noqa: E731
    return np.maximum(prim(t1) - prim(t0), 0.0)


def _pair_gaps(dem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface gap of every listed pair, and the two radii."""
    s = dem.state
    pairs = dem.pairs.reshape(-1, 2)
    d = minimum_image(s.position[pairs[:, 0]] - s.position[pairs[:, 1]], dem.lengths,
                      dem.periodic)
    ri, rj = s.radius[pairs[:, 0]], s.radius[pairs[:, 1]]
    return np.sqrt((d * d).sum(axis=1)) - ri - rj, ri, rj


def contact_counts(dem) -> tuple[int, int]:
    """(sphere-sphere contacts, sphere-wall contacts) with overlapping surfaces."""
    s = dem.state
    npp = int(np.count_nonzero(_pair_gaps(dem)[0] < 0.0))
    nw = 0
    for a in range(3):
        if not dem.periodic[a]:
            nw += int(np.count_nonzero(s.position[:, a] < s.radius))
            nw += int(np.count_nonzero(s.position[:, a] > dem.lengths[a] - s.radius))
    return npp, nw


def max_overlap(dem) -> float:
    """The largest overlap of two listed spheres, or of a sphere and a wall, over the smaller
    radius (0 when nothing overlaps)."""
    s = dem.state
    gap, ri, rj = _pair_gaps(dem)
    worst = max(0.0, float((-gap / np.minimum(ri, rj)).max(initial=0.0)))
    for a in range(3):
        if not dem.periodic[a] and len(s):
            gap = np.minimum(s.position[:, a], dem.lengths[a] - s.position[:, a])
            worst = max(worst, float(((s.radius - gap) / s.radius).max()))
    return worst


def packing_summary(dem) -> dict:
    s = dem.state
    n = len(s)
    if n == 0:
        return {}
    energy = dem.energy()
    npp, nw = contact_counts(dem)
    vol = s.volume
    out = {"kinetic_energy": energy["kinetic"], "rotational_energy": energy["rotational"],
           "max_speed": float(np.sqrt((s.velocity**2).sum(axis=1)).max()),
           "mean_position": s.position.mean(axis=0),
           "contacts": npp, "wall_contacts": nw, "coordination_number": 2.0 * npp / n}
    g = dem.gravity
    a = int(np.argmax(np.abs(g)))
    if g[a] != 0.0 and not dem.periodic[a]:
        z = s.position[:, a] if g[a] < 0 else dem.lengths[a] - s.position[:, a]
        area = float(np.prod([dem.lengths[b] for b in range(3) if b != a]))
        height = 2.0 * float(np.sum(vol * z) / np.sum(vol))
        d = 2.0 * float(s.radius.max())
        if height > 3.0 * d:
            lo, hi = d, height - d
            solid = float(slab_volume(z, s.radius, lo, hi).sum())
            phi = solid / (area * (hi - lo))
        else:
            phi = float(vol.sum()) / (area * height)
        out.update({"bed_height": height, "packing_fraction": phi})
    else:
        out["packing_fraction"] = float(vol.sum()) / float(np.prod(dem.lengths))
    if getattr(dem, "substeps_total", 0):
        out["us_per_particle_substep"] = dem.advance_seconds / (dem.substeps_total * n) * 1e6
    return out
