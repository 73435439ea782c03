"""Normal squeeze-film lubrication for gaps the grid cannot resolve.

F = -6 pi mu R^2 v_n (1/h - 1/h_out) for h_in <= h <= h_out, h -> h_in below h_in (contact
included), zero beyond h_out; R = R1 R2 / (R1 + R2), sphere-wall R = R1 (Brenner 1961 leading
term; the 1/h_out shift removes the part the resolved flow already carries, as in Kempe &
Froehlich 2012 and Breugem 2012). v_n = (v1 - v2) . n, negative on approach.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from numba import njit
from pydantic import Field, model_validator

from ibmflow.config.base import Length, Model, Viscosity
from ibmflow.interactions.base import Interaction, bound_text
from ibmflow.interactions.colloidal import check_ranges


@njit(cache=True)
def lubrication_force(viscosity, inner, outer, reff, h, vn):
    if h > outer:
        return 0.0
    he = max(h, inner)
    return -6.0 * math.pi * viscosity * reff * reff * vn * (1.0 / he - 1.0 / outer)


# the packed parameters by name (``pack``)
VISCOSITY, INNER, OUTER = range(3)


@njit(cache=True)
def lubrication_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    f = lubrication_force(p[VISCOSITY], p[INNER], p[OUTER], reff, h, vx * nx + vy * ny + vz * nz)
    return f * nx, f * ny, f * nz


class Lubrication(Interaction):
    """Squeeze-film correction -6 pi mu R^2 v_n (1/h - 1/h_out), h_in <= h <= h_out."""

    class Params(Model):
        kind: Literal["lubrication"] = "lubrication"
        viscosity: Annotated[Viscosity, Field(gt=0, description="fluid dynamic viscosity mu")]
        inner_cutoff: Annotated[Length, Field(gt=0, description="h_in: smaller gaps count as h_in")]
        outer_range: Annotated[Length, Field(gt=0, description="h_out, about one to two cells")]

        @model_validator(mode="after")
        def _ranges(self):
            return check_ranges(self, "inner_cutoff", "outer_range")

    pair = lubrication_pair
    contact_repulsion = False
    attractive = False

    # parameters the contract tests use (tests/test_interactions_models.py)
    example = dict(viscosity=8.5e-3, inner_cutoff=5e-9, outer_range=50e-9)

    @staticmethod
    def pack(params) -> np.ndarray:
        p = np.empty(3)
        p[VISCOSITY], p[INNER], p[OUTER] = params.viscosity, params.inner_cutoff, params.outer_range
        return p

    @staticmethod
    def reach(params, rmax):
        return params.outer_range

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        # explicit damping is stable for dt < 2 m*/c; keep dt <= m*/c
        c = 6.0 * math.pi * params.viscosity * reff**2 * (1.0 / params.inner_cutoff - 1.0 / params.outer_range)
        return meff / c

    @staticmethod
    def step_advice(params, meff, reff, steps_per_contact, dt):
        # m*/c >= dt with c = 6 pi mu R^2 (1/h_in - 1/h_out)
        b = 6.0 * math.pi * params.viscosity * reff**2
        hin = 1.0 / (meff / (dt * b) + 1.0 / params.outer_range)
        return "inner_cutoff", (f"the damping 6 pi mu R^2 (1/h_in - 1/h_out) of m* = {meff:.3g} kg, "
                                f"R = {reff:.3g} m; use inner_cutoff >= {bound_text(hin, False)} m")
