"""van der Waals attraction between spheres and between a sphere and a wall (Derjaguin).

F = -A R1 R2 / (6 h^2 (R1 + R2)) (Israelachvili; seed eq. (95) for equal spheres of diameter a:
-A a / (24 h^2)), sphere-wall -A R / (6 h^2); h is replaced by the cutoff h0 when h < h0
(contact included), and the force is zero beyond the optional outer range.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from ibmflow.config.base import Energy, Length, Model
from ibmflow.interactions.base import Interaction, allowed_stiffness, bound_text, stiffness_dt


@njit(cache=True)
def van_der_waals_force(hamaker, cutoff, outer, reff, h):
    """Signed normal force (> 0 repulsive) -A reff / (6 max(h, h0)^2), zero for h > outer."""
    if h > outer:
        return 0.0
    he = max(h, cutoff)
    return -hamaker * reff / (6.0 * he * he)


@njit(cache=True)
def van_der_waals_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    f = van_der_waals_force(p[0], p[1], p[2], reff, h)
    return f * nx, f * ny, f * nz


def check_ranges(params, inner_name: str, outer_name: str):
    inner, outer = getattr(params, inner_name), getattr(params, outer_name)
    if outer is not None and inner >= outer:
        raise ValueError(f"{inner_name} ({inner:g} m) must be smaller than {outer_name} ({outer:g} m)")
    return params


class VanDerWaals(Interaction):
    """Sphere-sphere and sphere-wall van der Waals force with a cutoff, seed eq. (95)."""

    class Params(Model):
        kind: Literal["van_der_waals"] = "van_der_waals"
        hamaker: Annotated[Energy, Field(gt=0, description="Hamaker constant A")]
        cutoff: Annotated[Length, Field(gt=0, description="h0: gaps below it count as h0")]
        outer_range: Annotated[Length, Field(gt=0)] | None = Field(
            None, description="gap beyond which the force is zero; default: the largest radius")

        @model_validator(mode="after")
        def _ranges(self):
            return check_ranges(self, "cutoff", "outer_range")

    pair = van_der_waals_pair
    contact_repulsion = False
    attractive = True

    @staticmethod
    def pack(params) -> np.ndarray:
        outer = math.inf if params.outer_range is None else params.outer_range
        return np.array([params.hamaker, params.cutoff, outer], dtype=np.float64)

    @staticmethod
    def reach(params, rmax):
        return rmax if params.outer_range is None else params.outer_range

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        # stiffness dF/dh at the cutoff: A R / (3 h0^3)
        return stiffness_dt(params.hamaker * reff / (3.0 * params.cutoff**3), meff, steps_per_contact)

    @staticmethod
    def step_advice(params, meff, reff, steps_per_contact, dt):
        k = allowed_stiffness(meff, steps_per_contact, dt)
        h0 = (params.hamaker * reff / (3.0 * k)) ** (1.0 / 3.0)
        return "cutoff", (f"the stiffness A R/(3 h0^3) at the cutoff is "
                          f"{params.hamaker * reff / (3.0 * params.cutoff**3):.3g} N/m "
                          f"(R = {reff:.3g} m, m* = {meff:.3g} kg); use cutoff >= {bound_text(h0, False)} m")
