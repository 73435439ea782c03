"""Structure-of-arrays particle state: one array per quantity, particle index first."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["ParticleState", "FREE", "FIXED", "LATERAL_FIXED", "PRESCRIBED", "CONSTRAINTS"]

FREE, FIXED, LATERAL_FIXED, PRESCRIBED = 0, 1, 2, 3
# 0: free; 1: held in place (its given velocities are imposed on the fluid, it does not move);
# 2: translates only along flow_axis, rotates freely; 3: moves with its given velocity and
# angular velocity, which never change
CONSTRAINTS = {"free": FREE, "fixed": FIXED, "lateral_fixed": LATERAL_FIXED,
               "prescribed": PRESCRIBED}


@dataclass
class ParticleState:
    """Spheres: position (N, 3), velocity (N, 3), angular_velocity (N, 3), radius (N), density (N).

    ``mass`` = 4/3 pi r^3 rho and ``inertia`` = 2/5 m r^2 follow from radius and density.
    ``force`` and ``torque`` hold the total of the last evaluation. ``constraint`` holds one code
    per particle (FREE, FIXED, LATERAL_FIXED, PRESCRIBED); ``flow_axis`` is the axis lateral-fixed particles
    translate along.
    """

    position: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray
    radius: np.ndarray
    density: np.ndarray
    constraint: np.ndarray
    flow_axis: int = 0
    force: np.ndarray = field(default=None)  # type: ignore[assignment]
    torque: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.radius)
        self.position = _vec(self.position, n, "position")
        self.velocity = _vec(self.velocity, n, "velocity")
        self.angular_velocity = _vec(self.angular_velocity, n, "angular_velocity")
        self.radius = np.ascontiguousarray(self.radius, dtype=np.float64).reshape(n)
        self.density = np.ascontiguousarray(self.density, dtype=np.float64).reshape(n)
        self.constraint = np.ascontiguousarray(self.constraint, dtype=np.int64).reshape(n)
        self.force = np.zeros((n, 3)) if self.force is None else _vec(self.force, n, "force")
        self.torque = np.zeros((n, 3)) if self.torque is None else _vec(self.torque, n, "torque")
        if np.any(self.radius <= 0):
            raise ValueError("radius must be > 0 for every particle")
        if np.any(self.density <= 0):
            raise ValueError("density must be > 0 for every particle")
        if not set(np.unique(self.constraint)) <= set(CONSTRAINTS.values()):
            raise ValueError("constraint codes must be 0 (free), 1 (fixed), 2 (lateral_fixed) or "
                             "3 (prescribed)")
        if self.flow_axis not in (0, 1, 2):
            raise ValueError("flow_axis must be 0, 1 or 2")

    @classmethod
    def empty(cls, flow_axis: int = 0) -> "ParticleState":
        z = np.zeros((0, 3))
        return cls(z, z, z, np.zeros(0), np.zeros(0), np.zeros(0, np.int64), flow_axis)

    def __len__(self) -> int:
        return len(self.radius)

    @property
    def mass(self) -> np.ndarray:
        return 4.0 / 3.0 * np.pi * self.radius**3 * self.density

    @property
    def inertia(self) -> np.ndarray:
        return 0.4 * self.mass * self.radius**2

    @property
    def volume(self) -> np.ndarray:
        return 4.0 / 3.0 * np.pi * self.radius**3

    ARRAYS = ("position", "velocity", "angular_velocity", "radius", "density", "constraint",
              "force", "torque")

    def state_dict(self) -> dict[str, np.ndarray]:
        d = {k: getattr(self, k).copy() for k in self.ARRAYS}
        d["flow_axis"] = np.array(self.flow_axis)
        return d

    @classmethod
    def from_state_dict(cls, d) -> "ParticleState":
        return cls(**{k: np.array(d[k]) for k in cls.ARRAYS}, flow_axis=int(d["flow_axis"]))

    def copy(self) -> "ParticleState":
        return ParticleState.from_state_dict(self.state_dict())

    def concatenate(self, other: "ParticleState") -> "ParticleState":
        return ParticleState(**{k: np.concatenate([getattr(self, k), getattr(other, k)])
                                for k in self.ARRAYS}, flow_axis=self.flow_axis)


def _vec(a, n: int, name: str) -> np.ndarray:
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3), got {a.shape}")
    return a
