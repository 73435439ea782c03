"""Protocols: a scene run in stages, each with its own walls and gravity and its own end.

A stage ends after its ``duration`` or ``steps``, or when its ``until`` criterion holds (after
``until.after``; ``duration`` or ``steps`` then bound it, so that a criterion never met cannot
run forever). The state is carried from stage to stage; checkpoints record the stage.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Field, model_validator

from ibmflow.config.base import Acceleration, Model, Time, Velocity

StageQuantity = Literal["max_particle_speed", "particle_kinetic_energy"]


class Until(Model):
    """End the stage when ``quantity`` falls below ``below`` (checked after every step)."""

    quantity: StageQuantity = Field(..., description=(
        "max_particle_speed: the largest particle speed (m/s); particle_kinetic_energy: the "
        "particles' kinetic energy of translation and rotation (J)"))
    below: Annotated[float, Field(gt=0, description="the threshold, in the quantity's SI unit")]
    after: Annotated[Time, Field(ge=0)] = Field(
        0.0, description="not before this much simulated time into the stage (s)")


class StageWallSide(Model):
    velocity: tuple[Velocity, Velocity, Velocity] = Field(
        ..., description="velocity of the wall in this stage (its normal component must be 0)")


class StageWalls(Model):
    low: StageWallSide | None = None
    high: StageWallSide | None = None


class Stage(Model):
    name: str = Field(..., min_length=1)
    duration: Annotated[Time, Field(gt=0)] | None = Field(None, description="simulated time")
    steps: Annotated[int, Field(ge=1)] | None = None
    until: Until | None = None
    walls: dict[Literal["x", "y", "z"], StageWalls] = Field(
        {}, description="wall velocities of this stage (default: the scene's)")
    gravity: tuple[Acceleration, Acceleration, Acceleration] | None = Field(
        None, description="gravity of this stage (default: the scene's)")

    @model_validator(mode="after")
    def _ends(self) -> "Stage":
        if self.duration is None and self.steps is None:
            raise ValueError("give duration or steps (with until, they bound the stage)")
        if self.until is not None and self.duration is not None and \
                self.until.after >= self.duration:
            raise ValueError(f"until.after ({self.until.after:g} s) must be shorter than the "
                             f"stage's duration ({self.duration:g} s)")
        return self
