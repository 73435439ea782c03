"""Place the spheres of a ``particles`` section: a ParticleState, checked against the box, against
their own periodic images and against each other (``ibmflow.config.particles`` describes the
section and the tolerances). ``scene_particles`` builds a scene's spheres once: the checks, the
forcing scheme's checks and the assembly get copies of the same state."""

from __future__ import annotations

import numpy as np

from ibmflow.box import minimum_image
from ibmflow.config.particles import (TOUCH_TOLERANCE, AggregateGroup, LatticeGroup, ListGroup,
                                      ParticlesConfig, RandomGroup, Region)
from ibmflow.particles.state import CONSTRAINTS, ParticleState

__all__ = ["build_particles", "scene_particles"]

_BUILT: dict[tuple, ParticleState] = {}  # by the section's JSON and the box
_KEEP = 8


def scene_particles(scene) -> ParticleState:
    """A copy of the spheres of ``scene.particles`` in its domain (built once per content; a
    section with aggregates is built every time: its packing is a file that may change)."""
    dom = scene.domain
    if any(isinstance(g, AggregateGroup) for g in scene.particles.groups):
        return build_particles(scene.particles, dom.lengths, dom.periodic)
    key = (scene.particles.model_dump_json(), tuple(dom.lengths), tuple(dom.periodic))
    state = _BUILT.get(key)
    if state is None:
        state = build_particles(scene.particles, dom.lengths, dom.periodic)
        if len(_BUILT) >= _KEEP:
            _BUILT.pop(next(iter(_BUILT)))
        _BUILT[key] = state
    return state.copy()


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
    d = minimum_image(pos - p, lengths, periodic)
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


def _place_aggregate(g: AggregateGroup, where: str, lengths, periodic):
    """Centres and radii of an aggregate group in the box; errors name the field and numbers."""
    from ibmflow.particles.aggregate import PackingError, random_rotation

    try:
        cut = g.spheres()
    except PackingError as exc:
        raise ValueError(f"{where}.{exc.field}: {exc}") from None
    if cut.over_tolerance:
        a, b = cut.worst
        raise ValueError(
            f"{where}.overlap_tolerance: {cut.over_tolerance} pair(s) of spheres of the aggregate "
            f"overlap by more than {g.overlap_tolerance:.4g} m; the largest, "
            f"{cut.max_overlap:.4g} m, "
            f"between rows {int(cut.index[a])} and {int(cut.index[b])} of the packing (radii "
            f"{cut.radius[a]:.4g} and {cut.radius[b]:.4g} m, {cut.packing.source}); raise "
            f"overlap_tolerance to at least {cut.max_overlap:.4g} m or settle the packing further")
    rot = random_rotation(g.seed) if g.rotation == "random" else np.eye(3)
    c = np.asarray(lengths, float) / 2 if g.position is None else np.asarray(g.position, float)
    pos = c + cut.offset @ rot.T
    rad = cut.radius
    lo, hi = pos - rad[:, None], pos + rad[:, None]
    slack = TOUCH_TOLERANCE * float(rad.min())
    for a, ax in enumerate("xyz"):
        span_lo, span_hi = float(lo[:, a].min()), float(hi[:, a].max())
        if periodic[a]:
            if span_hi - span_lo > lengths[a] * (1 - TOUCH_TOLERANCE):
                raise ValueError(
                    f"{where}.outer_diameter: the aggregate spans {span_hi - span_lo:.4g} m along "
                    f"{ax}, more than the periodic box ({lengths[a]:g} m): it would overlap its "
                    f"own periodic image")
        elif span_lo < -slack or span_hi > lengths[a] + slack:
            raise ValueError(
                f"{where}.position: the aggregate does not fit in the box along {ax}: about "
                f"{c[a]:.4g} m its spheres span {span_lo:.4g} to {span_hi:.4g} m (outer diameter "
                f"{g.outer_diameter:.4g} m), the box 0 to {lengths[a]:g} m; move position or "
                f"lower outer_diameter")
    return pos, rad


def build_particles(cfg: ParticlesConfig, lengths, periodic=(False, False, False)) -> ParticleState:
    """A ParticleState from the section; errors name the group and item at fault."""
    lengths = np.asarray(lengths, float)
    periodic = np.asarray(periodic, bool)
    cols = {k: [] for k in ("position", "velocity", "angular_velocity", "radius", "density",
                            "constraint")}
    origin: list[str] = []
    group: list[int] = []  # group index of each sphere
    tolerance: dict[int, float] = {}  # aggregate groups: overlap accepted inside them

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
        elif isinstance(g, AggregateGroup):
            for k, (p, r) in enumerate(zip(*_place_aggregate(g, where, lengths, periodic))):
                add(f"{where}[{k}]", p, g.velocity, (0.0, 0.0, 0.0), r, g.density, g.constraint)
            tolerance[gi] = g.overlap_tolerance
        else:
            placed = _random(g, where, lengths, periodic, np.array(cols["position"]).reshape(-1, 3),
                             np.array(cols["radius"]))
            for k, p in enumerate(placed):
                add(f"{where}[{k}]", p, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), g.radius, g.density,
                    g.constraint)
        group.extend([gi] * (len(origin) - len(group)))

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
        if len(pairs) and tolerance:  # inside an aggregate, overlaps up to its tolerance pass
            gp = np.asarray(group)[pairs]
            d = minimum_image(pos[pairs[:, 1]] - pos[pairs[:, 0]], lengths, periodic)
            over = rad[pairs[:, 0]] + rad[pairs[:, 1]] - np.sqrt((d * d).sum(axis=1))
            tol = np.array([tolerance.get(int(k), -1.0) for k in gp[:, 0]])
            pairs = pairs[(gp[:, 0] != gp[:, 1]) | (over > tol)]
        if len(pairs):
            i, j = pairs[0]
            d = minimum_image(pos[j] - pos[i], lengths, periodic)
            gap = float(np.sqrt(d @ d)) - rad[i] - rad[j]
            hint = ("" if group[i] not in tolerance and group[j] not in tolerance else
                    "; an aggregate's overlap_tolerance applies between its own spheres only")
            raise ValueError(f"{origin[i]} and {origin[j]} overlap by {-gap:.4g} m (radii "
                             f"{rad[i]:g} and {rad[j]:g} m); spheres may touch, not overlap{hint}")
    return ParticleState(pos, np.array(cols["velocity"], float).reshape(-1, 3),
                         np.array(cols["angular_velocity"], float).reshape(-1, 3), rad,
                         np.array(cols["density"], float), np.array(cols["constraint"], np.int64),
                         flow_axis="xyz".index(cfg.flow_axis))
