"""Where a simulation keeps its particles, for writers that show them (none: no particles)."""

from __future__ import annotations


def particle_state(sim):
    """The ParticleState of ``sim`` (``sim.particles``, else ``sim.dem.state``), or None if empty."""
    p = getattr(sim, "particles", None)
    if p is not None and not hasattr(p, "position"):
        p = getattr(p, "state", None)
    if p is None:
        dem = getattr(sim, "dem", None)
        p = getattr(dem, "state", None)
    if p is None or not hasattr(p, "position") or len(p.radius) == 0:
        return None
    return p
