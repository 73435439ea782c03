"""van der Waals attraction between spheres and between a sphere and a wall (Derjaguin).

F = -A R1 R2 / (6 h^2 (R1 + R2)) (Israelachvili; seed eq. (95) for equal spheres of diameter a:
-A a / (24 h^2)), sphere-wall -A R / (6 h^2); h is replaced by the cutoff h0 when h < h0
(contact included), and the force is zero beyond the optional outer range.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numba import njit

from ibmflow.interactions.base import allowed_stiffness, bound_text, stiffness_dt
from ibmflow.interactions.colloidal import Colloidal, ColloidalParams


@njit(cache=True)
def van_der_waals_force(hamaker, cutoff, outer, reff, h):
    """Signed normal force (> 0 repulsive) -A reff / (6 max(h, h0)^2), zero for h > outer."""
    if h > outer:
        return 0.0
    he = max(h, cutoff)
    return -hamaker * reff / (6.0 * he * he)


# the packed parameters by name (``pack``)
HAMAKER, CUTOFF, OUTER = range(3)


@njit(cache=True)
def van_der_waals_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    f = van_der_waals_force(p[HAMAKER], p[CUTOFF], p[OUTER], reff, h)
    return f * nx, f * ny, f * nz


class VanDerWaals(Colloidal):
    """Sphere-sphere and sphere-wall van der Waals force with a cutoff, seed eq. (95) (equal
    spheres; unequal ones and a wall as in the seed's fig. 1-18)."""

    class Params(ColloidalParams):
        kind: Literal["van_der_waals"] = "van_der_waals"

    pair = van_der_waals_pair

    # parameters the contract tests use (tests/test_interactions_models.py)
    example = dict(hamaker=1e-22, cutoff=4e-10, outer_range=50e-9)

    @staticmethod
    def pack(params) -> np.ndarray:
        p = np.empty(3)
        p[HAMAKER], p[CUTOFF], p[OUTER] = params.hamaker, params.cutoff, Colloidal.outer(params)
        return p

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
