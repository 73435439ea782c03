"""DEM without fluid: particles fall under gravity and settle into a packing (seed ch. 6)."""

from __future__ import annotations

from typing import Any, Sequence

from ibmflow.dem.solver import DemSolver
from ibmflow.particles.state import ParticleState

__all__ = ["run_dry"]


def run_dry(state: ParticleState, interactions: Sequence[Any], lengths, periodic, gravity,
            t_end: float, dt: float | None = None, settle_velocity: float | None = None,
            steps_per_contact: int = 32, callback=None,
            max_substeps: int | None = None) -> DemSolver:
    """Integrate to t_end (or until every speed is below ``settle_velocity``) without fluid.

    ``dt`` is the outer step between checks and callbacks (default 50 contact times, or
    ``max_substeps`` sub-steps if fewer); ``callback(solver)`` runs after each. A given ``dt``
    that needs more than ``max_substeps`` sub-steps is refused (``SubstepLimitError``). The
    sub-step is the models' ``max_dt`` either way, so the run costs t_end / max_dt sub-steps.
    Returns the solver, its state settled in place.
    """
    dem = DemSolver(state, interactions, lengths, periodic, gravity=gravity,
                    steps_per_contact=steps_per_contact, max_substeps=max_substeps)
    if dt is None:
        tc = dem.contact_time()
        dt = 50.0 * tc if tc < float("inf") else t_end / 100.0
        if max_substeps is not None and tc < float("inf"):
            dt = min(dt, max_substeps * tc / steps_per_contact)
    while dem.time < t_end * (1.0 - 1e-12):
        dem.advance(min(dt, t_end - dem.time))
        if callback is not None:
            callback(dem)
        if settle_velocity is not None and len(state) and \
                float((state.velocity**2).sum(axis=1).max()) < settle_velocity**2:
            break
    return dem
