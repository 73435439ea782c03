"""Rigid-body motion of the spheres under their constraints: one Newton–Euler update and one
definition of what each constraint holds, for the coupling (``ParticleCoupling.move``) and the
DEM (its kernels call ``constrained``).

FREE moves by its forces; FIXED holds its velocities (zero, or given ones imposed on the fluid)
and does not move; LATERAL_FIXED translates only along ``flow_axis`` and rotates freely (the seed's
ch. 5 lift measurement); PRESCRIBED moves with velocities that never change.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ibmflow.box import wrap
from ibmflow.particles.state import FIXED, FREE, LATERAL_FIXED, PRESCRIBED, ParticleState

__all__ = ["FREE", "FIXED", "LATERAL_FIXED", "PRESCRIBED", "constrained", "driven",
           "mobility", "hold", "newton_euler"]


@njit(cache=True, inline="always")
def constrained(v, con, a, flow_axis):
    """Velocity component ``a`` of a sphere with constraint ``con`` (in a kernel)."""
    if con == LATERAL_FIXED and a != flow_axis:
        return 0.0
    return v


def driven(st: ParticleState) -> np.ndarray:
    """The spheres whose velocities their forces change (free and lateral-fixed)."""
    return np.isin(st.constraint, (FREE, LATERAL_FIXED))


def mobility(st: ParticleState) -> tuple[np.ndarray, np.ndarray]:
    """Masks of the velocities that move: (n, 3) for translation, (n,) for rotation."""
    free = driven(st).astype(float)
    moves = np.repeat(free[:, None], 3, axis=1)
    lateral = st.constraint == LATERAL_FIXED
    for a in range(3):
        if a != st.flow_axis:
            moves[lateral, a] = 0.0
    return moves, free


def hold(st: ParticleState) -> None:
    """Fixed spheres at rest; lateral-fixed ones without cross-flow velocity (in place)."""
    fixed = st.constraint == FIXED
    st.velocity[fixed] = 0.0
    st.angular_velocity[fixed] = 0.0
    lateral = st.constraint == LATERAL_FIXED
    for a in range(3):
        if a != st.flow_axis:
            st.velocity[lateral, a] = 0.0


def newton_euler(st: ParticleState, force: np.ndarray, torque: np.ndarray, dt: float,
                 lengths, periodic) -> None:
    """m dv/dt = F, I dw/dt = T over dt (explicit), the constraints held, then the positions by
    the trapezoidal rule, wrapped into a periodic box."""
    v_old = st.velocity.copy()
    moving = driven(st)
    st.velocity[moving] += (dt * force / st.mass[:, None])[moving]
    st.angular_velocity[moving] += (dt * torque / st.inertia[:, None])[moving]
    lateral = st.constraint == LATERAL_FIXED
    if np.any(lateral):
        keep = np.zeros(3, bool)
        keep[st.flow_axis] = True
        st.velocity[np.ix_(lateral, ~keep)] = 0.0
    step = 0.5 * dt * (v_old + st.velocity)
    step[st.constraint == FIXED] = 0.0
    st.position += step
    wrap(st.position, lengths, periodic)
