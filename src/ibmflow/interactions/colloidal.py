"""What van der Waals and DLVO share: the Hamaker constant, the cutoff h0 below which a gap
counts as h0, the outer range beyond which the force is zero, and the reach that follows."""

from __future__ import annotations

import math
from typing import Annotated

from pydantic import Field, model_validator

from ibmflow.config.base import Energy, Length, Model
from ibmflow.interactions.base import Interaction


def check_ranges(params, inner_name: str, outer_name: str):
    inner, outer = getattr(params, inner_name), getattr(params, outer_name)
    if outer is not None and inner >= outer:
        raise ValueError(f"{inner_name} ({inner:g} m) must be smaller than {outer_name} ({outer:g} m)")
    return params


class ColloidalParams(Model):
    kind: str  # each model's Literal (declared first, so it stays the first field)
    hamaker: Annotated[Energy, Field(gt=0, description="Hamaker constant A")]
    cutoff: Annotated[Length, Field(gt=0, description="h0: gaps below it count as h0")]
    outer_range: Annotated[Length, Field(gt=0)] | None = Field(
        None, description="gap beyond which the force is zero; default: the largest radius")

    @model_validator(mode="after")
    def _ranges(self):
        return check_ranges(self, "cutoff", "outer_range")


class Colloidal(Interaction):
    """Base of the surface-force models: attractive, no contact repulsion of their own."""

    contact_repulsion = False
    attractive = True

    @staticmethod
    def outer(params) -> float:
        return math.inf if params.outer_range is None else params.outer_range

    @staticmethod
    def reach(params, rmax):
        return rmax if params.outer_range is None else params.outer_range
