"""Fluid–particle coupling: one forcing scheme, its geometry per step, impulses and rigid motion.

Per step: boxes and volume fractions at the particle positions (held over the three RK stages), the
scheme forces the fluid in every stage through the fluid solver's hooks, and the impulses of the
step give the hydrodynamic force and torque (see ibmflow.forcing.base for the formula). Without
contact models the rigid bodies then move here (Newton–Euler, trapezoidal position update);
with contact models the DEM solver moves them, holding that force over its sub-steps.
"""

from __future__ import annotations

import numpy as np

from ibmflow.forcing import geometry as geo
from ibmflow.particles.state import FIXED, LATERAL_FIXED, ParticleState


class ParticleCoupling:
    def __init__(self, scheme, state: ParticleState, fluid, rho_f: float,
                 gravity=(0.0, 0.0, 0.0)):
        self.scheme = scheme
        self.state = state
        self.fluid = fluid
        self.grid = fluid.grid
        self.rho_f = rho_f
        self.gravity = np.asarray(gravity, float)
        n = len(state)
        self.hydro_force = np.zeros((n, 3))
        self.hydro_torque = np.zeros((n, 3))
        self.fluid_force_last = np.zeros((n, 3))  # force the scheme put into the fluid, last stage
        self._stage_force = np.zeros((n, 3))
        self._stage_torque = np.zeros((n, 3))
        h = min(self.grid.spacing)
        self.B = geo.box_size(float(np.max(state.radius)) if n else h, h, scheme.margin)
        self._groups = None
        self._grouped_at = None
        self.alpha = np.zeros((n, 3, self.B, self.B, self.B))
        hooks = (fluid.pre_projection_hooks if scheme.stage == "pre_projection"
                 else fluid.post_projection_hooks)
        hooks.append(self._hook)

    # --- per step --------------------------------------------------------------------------------
    def begin_step(self) -> None:
        st, g = self.state, self.grid
        sp = np.array(g.spacing)
        self.origin = geo.box_origins(st.position, sp, self.B)
        geo.volume_fractions(st.position, st.radius, self.origin, sp, self.B, self.alpha)
        self.scheme.update_geometry(st, self.origin, self.alpha, self.B)
        self._regroup()
        self._stage_force[:] = 0.0
        self._stage_torque[:] = 0.0
        if self.scheme.inside_fluid:
            self._inside_start = self.inside_momentum()

    def _regroup(self) -> None:
        """Colour groups of non-overlapping boxes, rebuilt when particles moved over half a cell."""
        st, g = self.state, self.grid
        h = min(g.spacing)
        if self._grouped_at is not None:
            d = st.position - self._grouped_at
            for a in range(3):
                if g.periodic[a]:
                    d[:, a] -= g.lengths[a] * np.round(d[:, a] / g.lengths[a])
            if np.max(np.abs(d), initial=0.0) < 0.5 * h:
                return
        reach = 0.5 * self.B * max(g.spacing) + h
        self._groups = geo.colour_groups(st.position, reach, g.lengths, g.periodic)
        self._grouped_at = st.position.copy()

    def _hook(self, fields, stage: int, adt: float) -> None:
        f, t = self.scheme.apply(fields, self.state, adt, self._groups)
        self.fluid_force_last = f
        self._stage_force += adt * f
        self._stage_torque += adt * t

    def inside_momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """rho_f times the alpha-weighted integrals of u and r x u over each particle."""
        st, g = self.state, self.grid
        n = len(st)
        lin, ang = np.zeros((n, 3)), np.zeros((n, 3))
        u, v, w = self.fluid.velocity
        geo.inside_momentum(u, v, w, st.position, self.origin, np.array(g.spacing),
                            np.array(g.periodic), np.array(g.cells), self.B, self.alpha, lin, ang)
        return self.rho_f * lin, self.rho_f * ang

    def end_step(self, dt: float) -> None:
        """Hydrodynamic force and torque of the step from its impulses."""
        jf = -self._stage_force
        jt = -self._stage_torque
        if self.scheme.inside_fluid:
            lin, ang = self.inside_momentum()
            jf = jf + lin - self._inside_start[0]
            jt = jt + ang - self._inside_start[1]
        self.hydro_force = jf / dt
        self.hydro_torque = jt / dt

    def move(self, dt: float) -> None:
        """Newton–Euler with the step's hydrodynamic impulse and buoyancy-corrected gravity."""
        st, g = self.state, self.grid
        m, inertia = st.mass, st.inertia
        weight = (m - self.rho_f * st.volume)[:, None] * self.gravity[None, :]
        v_old = st.velocity.copy()
        moving = st.constraint != FIXED
        dv = dt * (self.hydro_force + weight) / m[:, None]
        st.velocity[moving] += dv[moving]
        st.angular_velocity[moving] += (dt * self.hydro_torque / inertia[:, None])[moving]
        lateral = st.constraint == LATERAL_FIXED
        if np.any(lateral):
            # seed ch. 5: the cross-section velocity components are set to zero every step
            keep = np.zeros(3, bool)
            keep[st.flow_axis] = True
            st.velocity[np.ix_(lateral, ~keep)] = 0.0
        step = 0.5 * dt * (v_old + st.velocity)
        step[~moving] = 0.0
        st.position += step
        for a in range(3):
            if g.periodic[a]:
                st.position[:, a] %= g.lengths[a]

    def state_dict(self) -> dict:
        return {"hydro_force": self.hydro_force.copy(), "hydro_torque": self.hydro_torque.copy()}

    def load_state_dict(self, d) -> None:
        self.hydro_force = np.array(d["hydro_force"])
        self.hydro_torque = np.array(d["hydro_torque"])
