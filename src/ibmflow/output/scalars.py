"""Scalar diagnostics a run records as time series (``output.diagnostics``, ``output.rerun``).

Each function takes the simulation and returns a float, or None where the quantity does not
apply (no walls, no particles). SI units; the table ``UNITS`` names them.
"""

from __future__ import annotations

import weakref
from typing import Callable

import numpy as np

from ibmflow.output.particles import particle_state

UNITS = {"kinetic_energy": "m^2/s^2", "max_divergence": "1/s", "cfl": "1", "dt": "s",
         "mean_pressure_gradient": "Pa/m", "bulk_velocity": "m/s", "wall_shear_stress": "Pa",
         "lift_force": "N", "particle_kinetic_energy": "J", "potential_energy": "J",
         "max_particle_speed": "m/s", "contacts": "1", "wall_contacts": "1",
         "coordination_number": "1", "packing_fraction": "1", "bed_height": "m",
         **{f"hydro_force_{ax}": "N" for ax in "xyz"}, **{f"hydro_torque_{ax}": "N m" for ax in "xyz"}}


def _flow_axis(sim) -> int:
    d = sim.scene.driving
    return "xyz".index(d.axis) if d.kind != "none" else 0


def bulk_velocity(sim) -> float:
    """Mean velocity along the driving axis (x without driving)."""
    a = _flow_axis(sim)
    return float(np.mean(sim.grid.interior(sim.fluid.velocity[a])))


def wall_shear_stress(sim) -> float | None:
    """Mean magnitude of the wall shear stress over every wall, tau = mu |du_t/dn|.

    With the reflected ghost u_g = 2 u_w - u_1 the wall gradient is (u_1 - u_g) / h = 2 (u_1 - u_w) / h.
    """
    g = sim.grid
    mu = sim.scene.fluid.viscosity
    total, count = 0.0, 0
    for a in range(3):
        if g.periodic[a]:
            continue
        h = g.spacing[a]
        for side, first in ((0, 1), (1, g.cells[a])):
            t2 = 0.0
            for c in range(3):
                if c == a:
                    continue
                comp = sim.fluid.velocity[c]
                sl = [slice(1, -1)] * 3
                sl[a] = first
                lo = list(sl)  # average face values to the cell centres of the wall layer
                lo[c] = slice(0, -2)
                inner = 0.5 * (comp[tuple(sl)] + comp[tuple(lo)])
                t2 = t2 + (2.0 * (inner - g.wall_velocity[a, side, c]) / h) ** 2
            total += float(np.sum(mu * np.sqrt(t2)))
            count += int(np.size(t2))
    return total / count if count else None


def _hydro(name: str, axis: int) -> Callable:
    """The step's hydrodynamic force or torque on all particles together along ``axis``."""
    def value(sim) -> float | None:
        forcing = getattr(sim, "forcing", None)
        if forcing is None:
            return None
        return float(np.sum(np.asarray(getattr(forcing, name))[:, axis]))
    return value


def lift_force(sim) -> float | None:
    """Hydrodynamic force on all particles along the first wall-normal axis (else y), N."""
    walls = [a for a in range(3) if not sim.grid.periodic[a]]
    return _hydro("hydro_force", walls[0] if walls else 1)(sim)


def particle_kinetic_energy(sim) -> float | None:
    p = particle_state(sim)
    if p is None:
        return None
    return float(0.5 * np.sum(p.mass * np.sum(p.velocity**2, axis=1))
                 + 0.5 * np.sum(p.inertia * np.sum(p.angular_velocity**2, axis=1)))


def max_particle_speed(sim) -> float | None:
    p = particle_state(sim)
    return None if p is None else float(np.sqrt(np.max(np.sum(p.velocity**2, axis=1))))


_PACKING: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def _packing(sim) -> dict:
    """The DEM's packing summary (energies, contacts, packing), computed once per step."""
    dem = sim.dem
    key = (sim.step_count, sim.time)
    hit = _PACKING.get(dem)
    if hit is None or hit[0] != key:
        from ibmflow.dem.packing import packing_summary

        hit = _PACKING[dem] = (key, packing_summary(dem))
    return hit[1]


def _dem(key: str) -> Callable:
    """Item ``key`` of the DEM's packing summary, or None (no DEM, or not defined: bed_height
    without a floor)."""
    def value(sim) -> float | None:
        if getattr(sim, "dem", None) is None:
            return None
        if key == "potential_energy":
            return sim.dem.energy()["potential"]
        return _packing(sim).get(key)
    return value


def default_quantities(section, name: str, sim) -> list[str]:
    """``section.<name>`` as given, else the default for the scene: the fluid's, or the DEM's
    for a scene without fluid."""
    from ibmflow.config.output import DRY_DEFAULT_SCALARS

    if name in section.model_fields_set or sim.fluid is not None:
        return list(getattr(section, name))
    return list(DRY_DEFAULT_SCALARS)


def label(name: str) -> str:
    """``name (unit)``, the series name a viewer shows."""
    unit = UNITS.get(name)
    return f"{name} ({unit})" if unit else name


def _fluid(fn: Callable) -> Callable:
    """``fn(sim)``, or None for a scene without fluid (a dry DEM run)."""
    return lambda sim: None if sim.fluid is None else fn(sim)


SCALARS: dict[str, Callable] = {
    "kinetic_energy": _fluid(lambda sim: sim.fluid.kinetic_energy()),
    "max_divergence": _fluid(lambda sim: sim.fluid.max_divergence()),
    "cfl": _fluid(lambda sim: sim.last_cfl if sim.step_count else None),  # none before a step
    "dt": lambda sim: sim.dt if sim.step_count else None,
    "mean_pressure_gradient": _fluid(lambda sim: sim.mean_pressure_gradient),
    "bulk_velocity": _fluid(bulk_velocity),
    "wall_shear_stress": _fluid(wall_shear_stress),
    "lift_force": lift_force,
    **{f"hydro_force_{ax}": _hydro("hydro_force", a) for a, ax in enumerate("xyz")},
    **{f"hydro_torque_{ax}": _hydro("hydro_torque", a) for a, ax in enumerate("xyz")},
    "particle_kinetic_energy": particle_kinetic_energy,
    "max_particle_speed": max_particle_speed,
    **{k: _dem(k) for k in ("potential_energy", "contacts", "wall_contacts",
                            "coordination_number", "packing_fraction", "bed_height")},
}


class ScalarCache:
    """Computes each requested scalar once per step, shared by the writers that want it."""

    def __init__(self):
        self._step = -1
        self._values: dict[str, float | None] = {}

    def get(self, sim, names) -> dict[str, float | None]:
        if sim.step_count != self._step:
            self._step, self._values = sim.step_count, {}
        for n in names:
            if n not in self._values:
                v = SCALARS[n](sim)
                self._values[n] = None if v is None else float(v)
        return {n: self._values[n] for n in names}
