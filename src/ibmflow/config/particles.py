"""The ``particles`` section of a scene: groups of spheres, each discriminated on ``kind``.

- ``list``: explicit items (position, velocity, angular_velocity, radius, density, constraint);
- ``lattice``: simple cubic, ``n`` per axis, centred in cells of the box (or of ``region``);
- ``random``: ``count`` non-overlapping spheres by random sequential addition, seeded;
- ``aggregate``: spheres cut from a dry packing (a scene's run, a checkpoint, a particle series or
  an HDF5 file) to an outer diameter, optionally hollowed, placed at a position
  (``ibmflow.particles.aggregate``).

``ibmflow.config.placement.build_particles(cfg, lengths, periodic)`` turns the section into a
ParticleState. Spheres stay
inside the box on non-periodic axes and must not overlap, across groups too, nor overlap their own
periodic image; spheres that touch (each other or a wall) are accepted within ``TOUCH_TOLERANCE``,
a fraction of the distance at contact. Spheres of one aggregate may overlap by up to its
``overlap_tolerance``, an absolute length (the adhesion of a settled packing leaves overlaps of
tenths of a nanometre).
"""

from __future__ import annotations

import functools
from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from ibmflow.config.base import AngularVelocity, Density, Length, Model, Velocity

__all__ = ["ParticlesConfig", "ParticleItem", "ListGroup", "LatticeGroup", "RandomGroup",
           "AggregateGroup", "ParticleGroup", "particle_count",
           "aggregate_report", "describe_aggregates", "TOUCH_TOLERANCE", "AGGREGATE_OVERLAP"]

TOUCH_TOLERANCE = 1e-9  # overlap accepted as touching, relative to r_i + r_j (or r at a wall)
AGGREGATE_OVERLAP = 0.5e-9  # m: default overlap accepted inside an aggregate (adhesion: ~0.3 nm)

Radius = Annotated[Length, Field(gt=0, description="sphere radius")]
PositiveDensity = Annotated[Density, Field(gt=0, description="sphere density")]
Constraint = Literal["free", "fixed", "lateral_fixed", "prescribed"]
Vec = tuple[Length, Length, Length]
VelVec = tuple[Velocity, Velocity, Velocity]
OmegaVec = tuple[AngularVelocity, AngularVelocity, AngularVelocity]
_CONSTRAINT_DOC = ("free; fixed (held in place, its given velocities imposed); lateral_fixed (moves "
                   "only along flow_axis, rotates); prescribed (moves with its given velocity "
                   "and angular velocity)")


class ParticleItem(Model):
    position: Vec
    velocity: VelVec = (0.0, 0.0, 0.0)
    angular_velocity: OmegaVec = (0.0, 0.0, 0.0)
    radius: Radius
    density: PositiveDensity
    constraint: Constraint = Field("free", description=_CONSTRAINT_DOC)


class Region(Model):
    """An axis-aligned sub-box [lower, upper]; default the whole box."""

    lower: Vec
    upper: Vec

    @model_validator(mode="after")
    def _order(self):
        for ax, lo, hi in zip("xyz", self.lower, self.upper):
            if hi <= lo:
                raise ValueError(f"region upper {ax} ({hi:g}) must exceed lower {ax} ({lo:g})")
        return self


class ListGroup(Model):
    kind: Literal["list"] = "list"
    items: list[ParticleItem] = Field(..., min_length=1)


class LatticeGroup(Model):
    kind: Literal["lattice"] = "lattice"
    n: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]]
    radius: Radius
    density: PositiveDensity
    velocity: VelVec = (0.0, 0.0, 0.0)
    constraint: Constraint = Field("free", description=_CONSTRAINT_DOC)
    region: Region | None = None


class RandomGroup(Model):
    kind: Literal["random"] = "random"
    count: Annotated[int, Field(ge=1)]
    radius: Radius
    density: PositiveDensity
    seed: int = 0
    constraint: Constraint = Field("free", description=_CONSTRAINT_DOC)
    region: Region | None = None
    max_attempts: Annotated[int, Field(ge=1, le=100_000, description="tries per sphere")] = 2000


class AggregateGroup(Model):
    """Spheres cut from a dry packing: those whose centres lie within outer_diameter/2 of centre
    (cut: whole, those wholly inside), less those of the hollow core of inner_diameter, moved so
    that centre lands on position, optionally turned by a seeded random rotation about it."""

    kind: Literal["aggregate"] = "aggregate"
    packing: str = Field(..., min_length=1, description=(
        "where the packing is, relative to the current directory: a scene file (its run folder "
        "runs/<name>: newest checkpoint, else particle series), a run or checkpoint folder, a "
        "checkpoint, a particle series (last record) or an HDF5 file with datasets position "
        "(N, 3) and radius (N,) in m"))
    outer_diameter: Annotated[Length, Field(gt=0, description="diameter of the cut sphere")]
    inner_diameter: Annotated[Length, Field(gt=0, description=(
        "diameter of the hollow core removed from it (default: none, a dense aggregate)"))] \
        | None = None
    centre: Vec | None = Field(None, description=(
        "centre of the cut in the packing's frame (default: the packing's centre of mass at "
        "uniform density)"))
    position: Vec | None = Field(None, description=(
        "where the centre goes (default: the box centre)"))
    cut: Literal["centre", "whole"] = Field("centre", description=(
        "centre: keep the spheres whose centres lie in the shell (the packing's solid fraction "
        "carries over); whole: only those wholly inside it"))
    rotation: Literal["none", "random"] = Field("none", description=(
        "random: turn the aggregate about its centre by a rotation drawn uniformly, from seed"))
    seed: int = 0
    density: PositiveDensity
    velocity: VelVec = (0.0, 0.0, 0.0)
    constraint: Constraint = Field("free", description=_CONSTRAINT_DOC)
    overlap_tolerance: Annotated[Length, Field(ge=0, description=(
        "largest overlap accepted between two spheres of the aggregate, in m (default 0.5 nm: "
        "van der Waals adhesion leaves overlaps up to about 0.3 nm in a settled packing)"))] \
        = AGGREGATE_OVERLAP

    @model_validator(mode="after")
    def _core(self):
        if self.inner_diameter is not None and self.inner_diameter >= self.outer_diameter:
            raise ValueError(f"inner_diameter ({self.inner_diameter:g} m) must be smaller than "
                             f"outer_diameter ({self.outer_diameter:g} m): the hollow core would "
                             f"take the whole aggregate")
        return self

    def spheres(self):
        """The cut (``ibmflow.particles.aggregate.Cut``), before placement; raises PackingError."""
        from ibmflow.particles.aggregate import read_packing

        return _cut(read_packing(self.packing), self.outer_diameter, self.inner_diameter,
                    self.centre, self.cut, self.overlap_tolerance)

    @property
    def count(self) -> int:
        """Spheres in the aggregate; 0 when the packing cannot be read (building says why)."""
        try:
            return len(self.spheres().radius)
        except (ValueError, OSError):
            return 0

    @property
    def radius(self) -> float:
        """The largest radius in the aggregate; 0 when the packing cannot be read."""
        try:
            return float(self.spheres().radius.max())
        except (ValueError, OSError):
            return 0.0


@functools.lru_cache(maxsize=32)
def _cut(packing, outer, inner, centre, mode, tolerance):
    from ibmflow.particles.aggregate import cut_packing

    return cut_packing(packing, outer, inner, centre, mode, tolerance)


ParticleGroup = Annotated[Union[ListGroup, LatticeGroup, RandomGroup, AggregateGroup],
                          Field(discriminator="kind")]


class ParticlesConfig(Model):
    """Spheres of the scene, as a list of groups."""

    groups: list[ParticleGroup] = Field(..., min_length=1)
    flow_axis: Literal["x", "y", "z"] = Field(
        "x", description="the axis lateral_fixed particles translate along")


def aggregate_report(cfg: ParticlesConfig) -> list[dict]:
    """Per aggregate group: its packing, sphere count, solid fraction (sphere volumes over the
    outer sphere's), contacts (surface gap within overlap_tolerance), coordination number and
    largest overlap; built from the cut, so it holds for any placement."""
    out = []
    for gi, g in enumerate(cfg.groups):
        if not isinstance(g, AggregateGroup):
            continue
        cut = g.spheres()
        d = {"group": f"particles.groups[{gi}]", "packing": cut.packing.source,
             "packing_count": len(cut.packing), "count": len(cut.radius),
             "outer_diameter": g.outer_diameter, "inner_diameter": g.inner_diameter,
             "centre": [float(v) for v in cut.centre], "solid_fraction": cut.solid_fraction,
             "contacts": cut.contacts, "coordination_number": cut.coordination_number,
             "max_overlap": cut.max_overlap}
        if g.inner_diameter is not None:
            shell = np.pi / 6 * (g.outer_diameter**3 - g.inner_diameter**3)
            d["shell_solid_fraction"] = float(np.sum(4 / 3 * np.pi * cut.radius**3) / shell)
        out.append(d)
    return out


def describe_aggregates(cfg: ParticlesConfig) -> list[str]:
    """One line per aggregate group, for ``ibmflow validate`` and run logs."""
    out = []
    for a in aggregate_report(cfg):
        hollow = (f", hollow to {a['inner_diameter']:.4g} m (shell solid fraction "
                  f"{a['shell_solid_fraction']:.3f})" if a["inner_diameter"] is not None else "")
        out.append(f"{a['group']}: aggregate of {a['count']} spheres cut from {a['packing']} "
                   f"({a['packing_count']} spheres), outer diameter {a['outer_diameter']:.4g} m"
                   f"{hollow}, solid fraction {a['solid_fraction']:.3f}, coordination number "
                   f"{a['coordination_number']:.2f}, largest overlap {a['max_overlap']:.3g} m")
    return out


def particle_count(cfg: ParticlesConfig) -> int:
    """Number of spheres the section asks for, without placing them."""
    total = 0
    for g in cfg.groups:
        if isinstance(g, ListGroup):
            total += len(g.items)
        elif isinstance(g, LatticeGroup):
            total += int(np.prod(g.n, dtype=object))
        else:
            total += g.count
    return total
