"""When the coupling builds its geometry: the stage positions of moving particles, and the
geometry kept between steps while no particle has moved past ``geometry_tolerance``."""

from __future__ import annotations

import numpy as np

from ibmflow.box import minimum_image

# Cells per step past which an unset ``stage_positions`` takes the midpoints: at the start, the
# lift on a crossing sphere is off by about 1 % per 0.01 cells per step (docs/forcing.md)
MIDPOINT_CROSSING = 1e-3


def crossing(velocity: np.ndarray, dt: float, h: float) -> float:
    """The most cells any particle moves in a step of dt."""
    return float(np.sqrt(np.max(np.sum(velocity**2, axis=1), initial=0.0))) * dt / h


def stage_times(scheme, fluid) -> list[float] | None:
    """The fractions of the step at which each RK stage's forcing places moving particles, the
    middle of each stage (c_(k-1) + c_k) / 2, or None where they stay at the step's start
    (``stage_positions``; unset: the scheme's default with explicit diffusion, else start)."""
    kind = getattr(scheme.params, "stage_positions", None)
    if kind is None:
        kind = scheme.default_stage_positions if fluid.viscous == "explicit" else "start"
    if kind != "midpoint":
        return None
    ends = np.cumsum([g + z for g, z in fluid.stages])
    return [float(c) for c in 0.5 * (np.concatenate(([0.0], ends[:-1])) + ends)]


class BuiltAt:
    """The positions and radii the geometry was last built at. It is stale once a particle has
    moved more than ``tolerance`` grid spacings from there (minimum image across periodic
    sides), or a radius or the particle count changed; tolerance 0 rebuilds every step. A kept
    geometry lags its particle by at most that distance, as the step's start positions lag by
    up to a step's motion below MIDPOINT_CROSSING."""

    def __init__(self, tolerance: float, grid):
        self.tolerance = float(tolerance)
        self.grid = grid
        self.position: np.ndarray | None = None
        self.radius: np.ndarray | None = None

    def mark(self, state) -> None:
        self.position = state.position.copy()
        self.radius = state.radius.copy()

    def stale(self, state) -> bool:
        if self.tolerance == 0.0 or self.position is None or \
                self.position.shape != state.position.shape or \
                not np.array_equal(self.radius, state.radius):
            return True
        g = self.grid
        d = minimum_image(state.position - self.position, g.lengths, g.periodic)
        limit = self.tolerance * min(g.spacing)
        return bool(np.max(np.sum(d * d, axis=1), initial=0.0) > limit * limit)
