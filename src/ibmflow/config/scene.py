"""The scene: domain, fluid, driving, time, initial state, reference, output.

Sections that plugins can extend (initial conditions, references, forcing, interactions) are
discriminated unions on ``kind`` built from the registries when the scene model is built, so a
plugin's parameters are validated and appear in the JSON Schema.
"""

from __future__ import annotations

import functools
from typing import Annotated, Any, Literal, Union

from pydantic import BeforeValidator, Field, create_model, field_validator, model_validator

from ibmflow.config.base import (Acceleration, Density, Length, Model, PressureGradient, Time,
                                 Velocity, Viscosity)
from ibmflow.config.particles import ParticlesConfig
from ibmflow.config.stages import Stage
from ibmflow.config.output import Output
from ibmflow.registry import REGISTRIES

Axis = Literal["x", "y", "z"]
PositiveLength = Annotated[Length, Field(gt=0)]
MAX_CELLS_PER_AXIS = 10**9
CellCount = Annotated[int, Field(ge=1, le=MAX_CELLS_PER_AXIS)]


def _kind_shorthand(v: Any) -> Any:
    return {"kind": v} if isinstance(v, str) else v


class Periodic(Model):
    """Periodic axis."""

    kind: Literal["periodic"] = "periodic"


class WallSide(Model):
    velocity: tuple[Velocity, Velocity, Velocity] = Field(
        (0.0, 0.0, 0.0), description="velocity of the wall (its normal component must be 0)")


class Walls(Model):
    """No-slip walls at both ends of the axis, each with a prescribed tangential velocity."""

    kind: Literal["wall"] = "wall"
    low: WallSide = WallSide()
    high: WallSide = WallSide()


Boundary = Annotated[Union[Periodic, Walls], Field(discriminator="kind"),
                     BeforeValidator(_kind_shorthand)]


class Boundaries(Model):
    x: Boundary = Periodic()
    y: Boundary = Periodic()
    z: Boundary = Periodic()


class Domain(Model):
    """A box [0, Lx] x [0, Ly] x [0, Lz] on a uniform staggered grid."""

    lengths: tuple[PositiveLength, PositiveLength, PositiveLength]
    cells: tuple[CellCount, CellCount, CellCount] | None = Field(
        None, description="cells per axis; one number means the same on every axis")
    spacing: PositiveLength | None = Field(None, description="grid spacing, the same on every axis")
    boundaries: Boundaries = Boundaries()

    @field_validator("cells", mode="before")
    @classmethod
    def _broadcast_cells(cls, v):
        return (v, v, v) if isinstance(v, int) and not isinstance(v, bool) else v

    @model_validator(mode="after")
    def _grid(self) -> "Domain":
        if self.cells is None and self.spacing is None:
            raise ValueError("give cells (per axis) or spacing")
        if self.cells is not None:
            if self.spacing is not None:
                for ax, n, L in zip("xyz", self.cells, self.lengths):
                    if abs(n * self.spacing - L) > 1e-9 * L:
                        raise ValueError(f"lengths and cells do not match spacing along {ax}: "
                                         f"{n} x {self.spacing:g} != {L:g}")
        else:
            for ax, L in zip("xyz", self.lengths):
                n = L / self.spacing
                if n > MAX_CELLS_PER_AXIS:
                    raise ValueError(f"spacing {self.spacing:g} gives {n:.4g} cells along {ax}, "
                                     f"more than {MAX_CELLS_PER_AXIS:.0e}")
                if abs(n - round(n)) > 1e-9 * n or round(n) < 1:
                    raise ValueError(f"length {L:g} along {ax} is not a whole number of cells "
                                     f"of spacing {self.spacing:g} ({n:.6g})")
        for a, ax in enumerate("xyz"):
            b = getattr(self.boundaries, ax)
            if isinstance(b, Walls):
                if self.n[a] < 2:
                    raise ValueError(f"a wall-bounded axis needs at least 2 cells ({ax} has {self.n[a]})")
                for side in ("low", "high"):
                    if getattr(b, side).velocity[a] != 0.0:
                        raise ValueError(f"boundaries.{ax}.{side}.velocity: the wall-normal "
                                         f"component must be 0 (walls do not move through the fluid)")
        return self

    @property
    def n(self) -> tuple[int, int, int]:
        if self.cells is not None:
            return self.cells
        return tuple(int(round(L / self.spacing)) for L in self.lengths)  # type: ignore[return-value]

    @property
    def periodic(self) -> tuple[bool, bool, bool]:
        return tuple(isinstance(getattr(self.boundaries, ax), Periodic) for ax in "xyz")  # type: ignore[return-value]


class Fluid(Model):
    density: Annotated[Density, Field(gt=0)]
    viscosity: Annotated[Viscosity, Field(gt=0, description="dynamic viscosity")]

    @property
    def nu(self) -> float:
        return self.viscosity / self.density


class NoDriving(Model):
    kind: Literal["none"] = "none"


class PressureGradientDriving(Model):
    """Constant mean pressure gradient -dp/dx along a periodic axis (positive drives +axis)."""

    kind: Literal["pressure_gradient"] = "pressure_gradient"
    axis: Axis = "x"
    value: PressureGradient


class BulkVelocityDriving(Model):
    """Constant flow rate: the mean velocity along a periodic axis is held at ``value``."""

    kind: Literal["bulk_velocity"] = "bulk_velocity"
    axis: Axis = "x"
    value: Velocity


Driving = Annotated[Union[NoDriving, PressureGradientDriving, BulkVelocityDriving],
                    Field(discriminator="kind"), BeforeValidator(_kind_shorthand)]


class TimeConfig(Model):
    end: Annotated[Time, Field(gt=0)] | None = Field(None, description="simulated end time")
    steps: Annotated[int, Field(ge=1)] | None = Field(None, description="number of steps")
    dt: Annotated[Time, Field(gt=0)] | Literal["auto"] = "auto"
    cfl: Annotated[float, Field(gt=0, le=1.0)] = Field(
        0.5, description="with dt: auto, the fraction of the RK3 stability bound used")
    dt_max: Annotated[Time, Field(gt=0)] | None = None
    viscous: Literal["explicit", "crank_nicolson", "backward_euler"] = Field(
        "explicit", description="the viscous term: explicit (RK3), or implicit in each RK stage, "
                                "crank_nicolson (second order; its stiffest modes decay slowly, "
                                "alternating, past the explicit limit) or backward_euler (first "
                                "order, L-stable: they decay at once; the same steady states)")
    scheme: Literal["rk3", "euler"] = Field(
        "rk3", description="rk3: three Runge–Kutta stages per step; euler: one stage, advection "
                           "forward Euler and the viscous term implicit over the step (needs "
                           "viscous crank_nicolson or backward_euler): a third of the implicit "
                           "solves, for Stokes-regime scenes far past the explicit viscous limit")
    advection: Literal["central", "galilean"] = Field(
        "central", description="central: the second-order energy-conserving divergence form; "
                               "galilean: plus advection by each periodic line's mean velocity "
                               "to fourth order (conservative), so a uniform shift of the flow "
                               "moves the scheme's error only at fourth order; needs at least 5 "
                               "cells along each periodic axis (ibmflow.fluid.galilean)")
    steady_tolerance: Annotated[float, Field(gt=0)] | None = Field(
        None, description="stop when max|du/dt| * T_visc / max|u| falls below this "
                          "(T_visc = l^2/nu, l the smallest distance between walls, else the smallest box length)")



class DemConfig(Model):
    steps_per_contact: Annotated[int, Field(ge=8)] = Field(
        32, description="DEM sub-steps per contact duration t_c = pi sqrt(m*/k_n)")
    skin: Annotated[Length, Field(gt=0)] | None = Field(
        None, description="neighbour-list skin (default: a tenth of the smallest diameter)")
    max_substeps: Annotated[int, Field(ge=1)] = Field(
        1000, description="DEM sub-steps allowed per fluid (outer) step; a scene whose largest "
                          "step needs more is refused at validation, naming the stiff parameter")


class Averaging(Model):
    """The window of every windowed mean: from simulated time ``start``, or over the last
    ``fraction`` of the run (the default, half of it)."""

    start: Annotated[Time, Field(ge=0)] | None = Field(
        None, description="simulated time the window starts at (s)")
    fraction: Annotated[float, Field(gt=0, le=1)] = Field(
        0.5, description="without start: the window is the last fraction of the run's time")

    @model_validator(mode="before")
    @classmethod
    def _one(cls, v):
        if isinstance(v, dict) and v.get("start") is not None and "fraction" in v:
            raise ValueError("give start (a time) or fraction (of the run), not both")
        return v


class BaseScene(Model):
    name: str = "scene"
    description: str = ""
    domain: Domain
    fluid: Fluid | None = None
    driving: Driving = NoDriving()
    time: TimeConfig
    gravity: tuple[Acceleration, Acceleration, Acceleration] = (0.0, 0.0, 0.0)
    dem: DemConfig = DemConfig()
    averaging: Averaging = Field(Averaging(), description="the window of the windowed means "
                                 "(particle force, torque and motion; the references); with "
                                 "stages, a fraction is of the last stage")
    stages: list[Stage] = Field([], description=(
        "a protocol: stages run in order, each with its own walls, gravity and end; the run "
        "ends after the last (time.end and time.steps, if given, bound the whole run)"))


def _union(registry: str, default: Any = ...) -> Any:
    models = REGISTRIES[registry].params_models()
    if not models:
        return None
    if len(models) == 1:
        return Annotated[models[0], BeforeValidator(_kind_shorthand)]
    return Annotated[Union[tuple(models)], Field(discriminator="kind"),
                     BeforeValidator(_kind_shorthand)]


@functools.lru_cache(maxsize=None)
def _scene_model(key: tuple) -> type[BaseScene]:
    fields: dict[str, Any] = {}
    initial = _union("initial")
    fields["initial"] = (initial, {"kind": "rest"})
    reference = _union("reference")
    fields["reference"] = (reference | None, None)
    fields["output"] = (Output, Output())
    fields["particles"] = (ParticlesConfig | None, None)
    forcing = _union("forcing")
    if forcing is not None:
        fields["forcing"] = (forcing | None, Field(None, description="immersed-boundary scheme"))
    interaction = _union("interactions")
    if interaction is not None:
        fields["interactions"] = (list[interaction], Field(
            [], description="particle interaction models (contacts, adhesion, lubrication)"))
    return create_model("Scene", __base__=BaseScene, **fields)


def scene_model() -> type[BaseScene]:
    """The Scene model for the registries as they are now (cached on their contents)."""
    key = tuple((name, tuple(reg.names())) for name, reg in sorted(REGISTRIES.items()))
    return _scene_model(key)
