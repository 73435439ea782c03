"""When the coupling builds its geometry: the stage positions of moving particles, and the
geometry kept between steps while no particle has moved past ``geometry_tolerance``."""

from __future__ import annotations

import contextlib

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
    moved more than ``tolerance`` grid spacings from there, or has wrapped across a periodic
    side (the boxes' origins are not wrapped), or a radius or the particle count changed;
    tolerance 0 rebuilds every step. While kept, the forcing, its moments and the inside-fluid
    integrals take each particle at its build position (``centres``), moving with its present
    velocity and spin: a rigid body displaced by at most the tolerance, as the step's start
    positions are by up to a step's motion below MIDPOINT_CROSSING. Taken about the present
    centre instead, the kept region would move at u_p - omega x delta (delta its offset), a
    slip as large as omega times the tolerance.

    A kept region does not sweep through the flow, so each kept step lacks the moving volume's
    rate rho_f V omega x u_p (Kempe & Froehlich 2012; docs/forcing.md, "Geometry kept between
    steps"), and the step that builds again gets their sum back at once: ``correct`` adds
    rho_f V omega x delta_step to each kept step's inside-fluid change and takes the sum off the
    building step's, which sums to the same."""

    def __init__(self, tolerance: float, grid):
        self.tolerance = float(tolerance)
        self.grid = grid
        self.position: np.ndarray | None = None
        self.radius: np.ndarray | None = None
        self.builds = 0  # geometries built so far
        self.seen = 0  # builds counted by the last ``correct``
        self.last: np.ndarray | None = None  # the positions the last step started from
        self.flux = self.flux_sum = np.zeros((0, 3))

    def mark(self, state) -> None:
        self.position = state.position.copy()
        self.radius = state.radius.copy()
        self.builds += 1

    def stale(self, state) -> bool:
        if self.tolerance == 0.0 or self.position is None or \
                self.position.shape != state.position.shape or \
                not np.array_equal(self.radius, state.radius):
            return True
        d = state.position - self.position  # a wrap counts as a move across the box
        limit = self.tolerance * min(self.grid.spacing)
        return bool(np.max(np.sum(d * d, axis=1), initial=0.0) > limit * limit)

    @contextlib.contextmanager
    def at_centres(self, state):
        """The particles at their centres (below) inside the block, back after it."""
        if self.centres(state) is state.position:
            yield
            return
        now = state.position.copy()
        state.position[...] = self.centres(state)
        try:
            yield
        finally:
            state.position[...] = now

    def centres(self, state) -> np.ndarray:
        """Where the forcing takes each particle: where its geometry was built (with tolerance
        0, where it is: the geometry is built there in every step or stage)."""
        return state.position if self.position is None or not self.tolerance else self.position

    def begin(self, state, rho_f: float) -> None:
        """At the step's start: rho_f V omega x (the displacement over the last step)."""
        if not self.tolerance:  # nothing is kept
            return
        n = len(state.radius)
        if self.flux_sum.shape != (n, 3):
            self.flux_sum = np.zeros((n, 3))
        self.flux = np.zeros((n, 3))
        if self.last is not None and self.last.shape == state.position.shape:
            g = self.grid
            d = minimum_image(state.position - self.last, g.lengths, g.periodic)
            self.flux = rho_f * state.volume[:, None] * np.cross(state.angular_velocity, d)
        self.last = state.position.copy()

    def correct(self, change: np.ndarray) -> np.ndarray:
        """The step's inside-fluid momentum change with the kept steps' swept rate."""
        if not self.tolerance:
            return change
        if self.builds == self.seen:  # kept
            self.flux_sum += self.flux
            return change + self.flux
        self.seen = self.builds
        out = change - self.flux_sum
        self.flux_sum = np.zeros_like(out)
        return out

    def state_dict(self) -> dict:
        d = {} if self.position is None else {"geometry_at": self.position.copy()}
        if self.last is not None:
            d.update(geometry_step_start=self.last.copy(), geometry_flux=self.flux_sum.copy())
        return d

    def load_state_dict(self, d, n: int) -> np.ndarray | None:
        """The positions to build at on restart (None: where the particles are)."""
        self.position, self.last, self.flux_sum = None, None, np.zeros((n, 3))
        if "geometry_step_start" in d and np.shape(d["geometry_step_start"]) == (n, 3):
            self.last = np.array(d["geometry_step_start"])
            self.flux_sum = np.array(d["geometry_flux"])
        if "geometry_at" in d and np.shape(d["geometry_at"]) == (n, 3):
            return np.array(d["geometry_at"])
        return None
