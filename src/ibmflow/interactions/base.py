"""The contract every interaction model (built-in or plugin) fulfils.

A model is a class registered in ``REGISTRIES["interactions"]`` with

- ``Params``: a pydantic model whose ``kind`` is ``Literal[name]``;
- ``pair``: a numba ``@njit`` function with the fixed signature

  ``pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c) -> (fx, fy, fz)``

  p        float64[:] from ``pack(params)``
  h        surface gap (m), negative when the surfaces overlap
  n        unit normal pointing from the partner (sphere 2 or the wall) to sphere 1
  v        velocity of sphere 1's surface point relative to the partner's at the contact,
           v1 - v2 - (r1 w1 + r2 w2) x n (the tangential part is the sliding velocity)
  reff     R1 R2 / (R1 + R2); for a wall, R1
  meff     m1 m2 / (m1 + m2) (fixed partners count as infinite mass); for a wall, m1
  dt       the DEM step
  hist, k, c   this contact's history is ``hist[k, c:c + history_size]`` (read and write)

  it returns the force on sphere 1; the partner gets the opposite force and the loop adds the
  torques -r_i n x F (the contact point lies at -r1 n from sphere 1, seed eq. 87). Sphere-wall
  forms follow from the same function with R2, m2 -> infinity (Derjaguin), so one function
  serves both;
- ``pack(params) -> float64 array``; ``reach(params, rmax)``: the largest surface gap with a
  non-zero force (neighbour-search range); ``max_dt(params, meff, reff, steps_per_contact)``: the
  largest stable DEM step this model allows; ``history_size``: floats of history per contact;
  optionally ``step_advice(params, meff, reff, steps_per_contact, dt)``: the field that makes
  ``max_dt`` short and what it must become for a step of ``dt`` (for the message of a scene that
  needs more than ``dem.max_substeps``);
- optionally ``contact_repulsion`` (a force that grows with overlap and pushes spheres apart) and
  ``attractive`` (pulls spheres together): a set of models that attracts with no contact
  repulsion warns at validation. A plugin that leaves them ``None`` is judged by its pair force at
  1 % and 2 % overlap.

The DEM loop is generated per combination of models and compiled with the pair functions inlined
(``ibmflow.dem.codegen``), so a plugin runs in the same compiled loop as the built-ins.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

__all__ = ["Interaction"]


class Interaction:
    """Base class with the defaults: no history, no range beyond contact, no step limit."""

    Params: ClassVar[type]
    pair: ClassVar[Any]
    history_size: ClassVar[int] = 0
    contact_repulsion: ClassVar[bool | None] = None  # None: judged from the pair force
    attractive: ClassVar[bool | None] = None

    @staticmethod
    def pack(params: Any) -> np.ndarray:
        raise NotImplementedError

    @staticmethod
    def reach(params: Any, rmax: float) -> float:
        return 0.0

    @staticmethod
    def max_dt(params: Any, meff: float, reff: float, steps_per_contact: int) -> float:
        return math.inf

    @staticmethod
    def step_advice(params: Any, meff: float, reff: float, steps_per_contact: int,
                    dt: float) -> tuple[str, str]:
        """(field, advice) for ``max_dt >= dt``; ('', '') gives a generic message."""
        return "", ""


def allowed_stiffness(meff: float, steps_per_contact: int, dt: float) -> float:
    """The largest stiffness k with ``stiffness_dt(k, meff, steps_per_contact) >= dt``."""
    return meff * (math.pi / (steps_per_contact * dt)) ** 2


def bound_text(x: float, upper: bool) -> str:
    """x to 3 digits, rounded to the side that keeps the bound it states (<= x or >= x)."""
    if not math.isfinite(x) or x == 0.0:
        return f"{x:g}"
    e = math.floor(math.log10(abs(x))) - 2
    q = x / 10.0**e
    q = math.floor(q * (1 + 1e-12)) if upper else math.ceil(q * (1 - 1e-12))
    return f"{q * 10.0**e:.3g}"


def stiffness_dt(stiffness: float, meff: float, steps_per_contact: int) -> float:
    """A step resolving the oscillation period pi sqrt(m*/k) of a stiffness with the given steps."""
    if stiffness <= 0.0:
        return math.inf
    return math.pi * math.sqrt(meff / stiffness) / steps_per_contact
