"""The ``particles`` section of a scene: groups of spheres, each discriminated on ``kind``.

- ``list``: explicit items (position, velocity, angular_velocity, radius, density, constraint);
- ``lattice``: simple cubic, ``n`` per axis, centred in cells of the box (or of ``region``);
- ``random``: ``count`` non-overlapping spheres by random sequential addition, seeded.

``build_particles(cfg, lengths, periodic)`` turns the section into a ParticleState. Spheres stay
inside the box on non-periodic axes and must not overlap, across groups too, nor overlap their own
periodic image; spheres that touch (each other or a wall) are accepted within ``TOUCH_TOLERANCE``,
a fraction of the distance at contact.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

import numpy as np
from pydantic import Field, model_validator

from ibmflow.config.base import AngularVelocity, Density, Length, Model, Velocity
from ibmflow.particles.state import CONSTRAINTS, ParticleState

__all__ = ["ParticlesConfig", "ParticleItem", "ListGroup", "LatticeGroup", "RandomGroup",
           "ParticleGroup", "build_particles", "particle_count", "TOUCH_TOLERANCE"]

TOUCH_TOLERANCE = 1e-9  # overlap accepted as touching, relative to r_i + r_j (or r at a wall)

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


ParticleGroup = Annotated[Union[ListGroup, LatticeGroup, RandomGroup], Field(discriminator="kind")]


class ParticlesConfig(Model):
    """Spheres of the scene, as a list of groups."""

    groups: list[ParticleGroup] = Field(..., min_length=1)
    flow_axis: Literal["x", "y", "z"] = Field(
        "x", description="the axis lateral_fixed particles translate along")


def _bounds(region: Region | None, lengths, periodic, r: float):
    lo = np.zeros(3) if region is None else np.array(region.lower, float)
    hi = np.array(lengths, float) if region is None else np.array(region.upper, float)
    inner = region is not None
    for a in range(3):
        if not periodic[a] or inner:  # keep the whole sphere inside walls and regions
            lo[a] += r
            hi[a] -= r
    return lo, hi


def _overlaps(p, r, pos, rad, lengths, periodic) -> int:
    """Index of the first sphere in (pos, rad) that overlaps sphere (p, r), or -1."""
    if len(pos) == 0:
        return -1
    d = pos - p
    for a in range(3):
        if periodic[a]:
            d[:, a] -= lengths[a] * np.round(d[:, a] / lengths[a])
    hit = np.nonzero(np.sum(d * d, axis=1) < ((rad + r) * (1 - TOUCH_TOLERANCE)) ** 2)[0]
    return int(hit[0]) if len(hit) else -1


def _random(g: RandomGroup, where: str, lengths, periodic, pos, rad):
    lo, hi = _bounds(g.region, lengths, periodic, g.radius)
    if np.any(hi < lo):
        raise ValueError(f"{where}: a sphere of radius {g.radius:g} m does not fit in the region")
    rng = np.random.default_rng(g.seed)
    # hash grid over the placed spheres keeps each test local (at most 2^20 cells per axis)
    cell = max(2.0 * max(g.radius, max(rad, default=g.radius)), float(np.max(lengths)) / 2**20)
    grid: dict[tuple, list[int]] = {}
    pos, rad = list(pos), list(rad)
    nc = np.maximum(1, (np.asarray(lengths) / cell).astype(int))

    def key(p):
        return tuple(int(p[a] // cell) % nc[a] if periodic[a] else int(p[a] // cell) for a in range(3))

    for q, p in enumerate(pos):
        grid.setdefault(key(p), []).append(q)
    placed = 0
    for _ in range(g.count):
        for _ in range(g.max_attempts):
            p = lo + (hi - lo) * rng.random(3)
            c = key(p)
            near = [q for o0 in (-1, 0, 1) for o1 in (-1, 0, 1) for o2 in (-1, 0, 1)
                    for q in grid.get(tuple((c[a] + o) % nc[a] if periodic[a] else c[a] + o
                                            for a, o in enumerate((o0, o1, o2))), ())]
            near = sorted(set(near))
            if _overlaps(p, g.radius, np.array([pos[q] for q in near]).reshape(-1, 3),
                         np.array([rad[q] for q in near]), lengths, periodic) < 0:
                grid.setdefault(c, []).append(len(pos))
                pos.append(p)
                rad.append(g.radius)
                placed += 1
                break
        else:
            vol = np.prod(hi - lo + 2 * g.radius)
            phi = placed * 4 / 3 * np.pi * g.radius**3 / vol
            raise ValueError(
                f"{where}: placed only {placed} of {g.count} non-overlapping spheres of radius "
                f"{g.radius:g} m after {g.max_attempts} attempts for the next one (volume fraction "
                f"so far {phi:.3f}; random sequential addition jams near 0.38): lower count or "
                "radius, or enlarge the region")
    return np.array(pos[len(pos) - placed:]).reshape(-1, 3)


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


def build_particles(cfg: ParticlesConfig, lengths, periodic=(False, False, False)) -> ParticleState:
    """A ParticleState from the section; errors name the group and item at fault."""
    lengths = np.asarray(lengths, float)
    periodic = np.asarray(periodic, bool)
    cols = {k: [] for k in ("position", "velocity", "angular_velocity", "radius", "density",
                            "constraint")}
    origin: list[str] = []

    def add(where, p, v, w, r, rho, con):
        cols["position"].append(p)
        cols["velocity"].append(v)
        cols["angular_velocity"].append(w)
        cols["radius"].append(r)
        cols["density"].append(rho)
        cols["constraint"].append(CONSTRAINTS[con])
        origin.append(where)

    for gi, g in enumerate(cfg.groups):
        where = f"particles.groups[{gi}]"
        region = getattr(g, "region", None)
        if region is not None:
            for a, ax in enumerate("xyz"):
                lo, hi = region.lower[a], region.upper[a]
                if lo < 0 or hi > lengths[a] * (1 + TOUCH_TOLERANCE):
                    raise ValueError(f"{where}.region: {ax} from {lo:g} to {hi:g} m lies outside "
                                     f"the box (0 to {lengths[a]:g} m)")
        if isinstance(g, ListGroup):
            for ii, it in enumerate(g.items):
                add(f"{where}.items[{ii}]", it.position, it.velocity, it.angular_velocity,
                    it.radius, it.density, it.constraint)
        elif isinstance(g, LatticeGroup):
            lo = np.zeros(3) if g.region is None else np.array(g.region.lower, float)
            hi = lengths if g.region is None else np.array(g.region.upper, float)
            n = np.array(g.n)
            spacing = (hi - lo) / n
            for a, ax in enumerate("xyz"):
                if n[a] > 1 and spacing[a] < 2 * g.radius * (1 - TOUCH_TOLERANCE):
                    raise ValueError(f"{where}.n: lattice spacing along {ax} ({spacing[a]:g} m) is "
                                     f"smaller than the diameter ({2 * g.radius:g} m)")
            for idx in np.ndindex(*g.n):
                p = lo + (np.array(idx) + 0.5) * spacing
                add(f"{where}[{idx}]", p, g.velocity, (0.0, 0.0, 0.0), g.radius, g.density,
                    g.constraint)
        else:
            placed = _random(g, where, lengths, periodic, np.array(cols["position"]).reshape(-1, 3),
                             np.array(cols["radius"]))
            for k, p in enumerate(placed):
                add(f"{where}[{k}]", p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), g.radius, g.density,
                    g.constraint)

    pos = np.array(cols["position"], float).reshape(-1, 3)
    rad = np.array(cols["radius"], float)
    for q in range(len(pos)):
        slack = TOUCH_TOLERANCE * rad[q]
        for a, ax in enumerate("xyz"):
            if not periodic[a] and (pos[q, a] - rad[q] < -slack
                                    or pos[q, a] + rad[q] > lengths[a] + slack):
                raise ValueError(f"{origin[q]}: sphere sticks out of the box along {ax} "
                                 f"(position {pos[q, a]:g} m, radius {rad[q]:g} m, box {lengths[a]:g} m)")
            if periodic[a]:
                if 2 * rad[q] * (1 - TOUCH_TOLERANCE) > lengths[a]:
                    raise ValueError(f"{origin[q]}: a sphere of radius {rad[q]:g} m overlaps its own "
                                     f"periodic image along {ax} (diameter {2 * rad[q]:g} m, "
                                     f"periodic box length {lengths[a]:g} m)")
                pos[q, a] %= lengths[a]
    if len(pos) > 1:
        from ibmflow.particles.neighbours import candidate_pairs
        pairs = candidate_pairs(pos, rad, lengths, periodic,
                                -2 * TOUCH_TOLERANCE * float(rad.min()))
        if len(pairs):
            i, j = pairs[0]
            d = pos[j] - pos[i]
            for a in range(3):
                if periodic[a]:
                    d[a] -= lengths[a] * np.round(d[a] / lengths[a])
            gap = float(np.sqrt(d @ d)) - rad[i] - rad[j]
            raise ValueError(f"{origin[i]} and {origin[j]} overlap by {-gap:.4g} m (radii "
                             f"{rad[i]:g} and {rad[j]:g} m); spheres may touch, not overlap")
    return ParticleState(pos, np.array(cols["velocity"], float).reshape(-1, 3),
                         np.array(cols["angular_velocity"], float).reshape(-1, 3), rad,
                         np.array(cols["density"], float), np.array(cols["constraint"], np.int64),
                         flow_axis="xyz".index(cfg.flow_axis))
