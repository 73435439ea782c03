"""The fields of a simulation at the cell centres, as numpy arrays or an xarray Dataset.

``fields(sim)`` (also ``sim.fields()``) returns a dict: the cell-centre coordinates ``x``, ``y``,
``z`` (1-D, m) and arrays of shape (nx, ny, nz), indexed ``[i, j, k]`` along x, y, z:

- ``u``, ``v``, ``w`` (m/s): the velocity, each the mean of the two faces of the cell;
- ``pressure`` (Pa): the dynamic pressure of the last step;
- ``solid_fraction`` (1), with particles: from each cell centre's distance d to the sphere
  surfaces, clip((r - d) / h + 1/2, 0, 1) (h the smallest spacing; the largest value where
  spheres overlap), the same as the Rerun slices show. It is geometry, whatever the forcing.

``to_xarray(sim)`` (also ``sim.to_xarray()``) gives the same as an ``xarray.Dataset`` with
dimensions x, y, z, coordinates in m, a scalar ``time`` coordinate (s) and ``units`` attributes
(extra ``xarray``). Arrays are copies: stepping the simulation does not change them.
"""

from __future__ import annotations

import numpy as np

from ibmflow.box import image
from ibmflow.output.particles import particle_state

FIELDS = ("u", "v", "w", "pressure", "solid_fraction")
UNITS = {"x": "m", "y": "m", "z": "m", "time": "s", "u": "m/s", "v": "m/s", "w": "m/s",
         "pressure": "Pa", "solid_fraction": "1"}
LONG_NAMES = {"x": "cell centre x", "y": "cell centre y", "z": "cell centre z",
              "time": "simulated time", "u": "velocity x", "v": "velocity y", "w": "velocity z",
              "pressure": "dynamic pressure", "solid_fraction": "solid volume fraction"}


def coordinates(grid) -> dict[str, np.ndarray]:
    """Cell-centre coordinates (m) along x, y, z, without ghost cells."""
    return {ax: grid.centres(a)[1:-1].copy() for a, ax in enumerate("xyz")}


def available(sim) -> tuple[str, ...]:
    """The fields ``sim`` has: none without a fluid; solid_fraction only with particles."""
    if sim.fluid is None:
        return ()
    return FIELDS if particle_state(sim) is not None else FIELDS[:4]


def solid_fraction(sim) -> np.ndarray:
    """(nx, ny, nz) solid volume fraction of each cell (zero without particles)."""
    g = sim.grid
    out = np.zeros(g.cells)
    p = particle_state(sim)
    if p is None:
        return out
    h = min(g.spacing)
    centres = [g.centres(a)[1:-1] for a in range(3)]
    for x, r in zip(p.position, p.radius):
        d, near = [], []
        for a in range(3):
            da = centres[a] - x[a]
            if g.periodic[a]:
                da = image(da, g.lengths[a])
            idx = np.flatnonzero(np.abs(da) < r + h)
            d.append(da[idx])
            near.append(idx)
        if not all(len(i) for i in near):
            continue
        dist = np.sqrt(d[0][:, None, None] ** 2 + d[1][None, :, None] ** 2
                       + d[2][None, None, :] ** 2)
        box = np.ix_(*near)
        out[box] = np.maximum(out[box], np.clip((r - dist) / h + 0.5, 0.0, 1.0))
    return out


def fields(sim, names=None) -> dict[str, np.ndarray]:
    """Coordinates ``x``, ``y``, ``z`` and the cell-centred fields ``names`` (default: all the
    scene has, see ``available``) as numpy arrays, SI units (``UNITS``)."""
    have = available(sim)
    if not have:
        raise ValueError("the scene has no fluid, so no fields; particles are in "
                         "sim.particles (position, velocity, radius, ...)")
    names = list(have) if names is None else list(names)
    unknown = [n for n in names if n not in have]
    if unknown:
        raise ValueError(f"no field {', '.join(map(repr, unknown))} in this scene; it has "
                         f"{', '.join(have)}")
    out = coordinates(sim.grid)
    if any(n in ("u", "v", "w") for n in names):
        vel = sim.fluid.cell_centred_velocity()
        for c, n in enumerate("uvw"):
            if n in names:
                out[n] = vel[c]
    if "pressure" in names:
        out["pressure"] = sim.fluid.phi * sim.rho
    if "solid_fraction" in names:
        out["solid_fraction"] = solid_fraction(sim)
    return out


def to_xarray(sim, names=None):
    """The fields as an ``xarray.Dataset`` (dims x, y, z; coordinates in m; ``units`` attributes)."""
    try:
        import xarray as xr
    except ImportError as exc:
        raise ImportError(f"to_xarray needs xarray (pip install 'ibmflow[xarray]'): {exc}") from exc

    f = fields(sim, names)

    def attrs(n):
        return {"units": UNITS[n], "long_name": LONG_NAMES[n]}

    coords = {ax: (ax, f.pop(ax), attrs(ax)) for ax in "xyz"}
    coords["time"] = ((), float(sim.time), attrs("time"))
    data = {n: (("x", "y", "z"), a, attrs(n)) for n, a in f.items()}
    return xr.Dataset(data, coords=coords,
                      attrs={"scene": sim.scene.name, "step": int(sim.step_count),
                             "lengths_m": list(sim.grid.lengths)})
