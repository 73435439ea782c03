"""Fluid–particle coupling: one forcing scheme, its geometry per step, impulses and rigid motion.

Per step (``ibmflow.step.advance`` calls each part in its order): boxes and volume fractions at the
particle positions (the step's start, or the middle of each RK stage: ``stage_times``), the
scheme's forcing in every stage, and the impulses of the step give the hydrodynamic force and
torque (see ibmflow.forcing.base for the formula). Without
contact models the rigid bodies then move here (Newton–Euler, trapezoidal position update);
with contact models the DEM solver moves them, holding that force over its sub-steps (past the
explicit viscous limit with the drag linearised about the step's start, ``DemSolver.advance``).

Light and neutrally buoyant particles: both sides of Newton's law get a virtual-mass term
C_V rho_f V du_p/dt, implicit on the left, extrapolated from the previous step on the right
(Schwarz, Kempe & Froehlich 2015, JCP 281, 591, eq. 13), and likewise C_V (rho_f/rho_p) I dw/dt
for rotation. It changes nothing at steady state and keeps the coupling stable at density ratio
1.0, where the lagged inside-fluid term alone still oscillates at coarse resolution.
"""

from __future__ import annotations

import numpy as np

from ibmflow.box import minimum_image, wrap
from ibmflow.forcing import bodies
from ibmflow.forcing import geometry as geo
from ibmflow.forcing import solid
from ibmflow.forcing.stage_geometry import MIDPOINT_CROSSING, BuiltAt, crossing, stage_times
from ibmflow.particles.motion import mobility, newton_euler
from ibmflow.particles.state import FIXED, ParticleState
from ibmflow.workspace import Workspace


class ParticleCoupling:
    def __init__(self, scheme, state: ParticleState, fluid, rho_f: float,
                 gravity=(0.0, 0.0, 0.0), virtual_mass: float = 1.0):
        self.scheme = scheme
        self.state = state
        self.fluid = fluid
        self.grid = fluid.grid
        self.rho_f = rho_f
        self.gravity = np.asarray(gravity, float)
        n = len(state)
        self.hydro_force = np.zeros((n, 3))
        self.hydro_torque = np.zeros((n, 3))
        self.virtual_mass = float(virtual_mass)
        # the force and torque that move the particles (hydrodynamic, virtual-mass stabilised)
        self.motion_force = np.zeros((n, 3))
        self.motion_torque = np.zeros((n, 3))
        self._accel = np.zeros((n, 3))  # du/dt and dw/dt of the last step (the extrapolation)
        self._alpha = np.zeros((n, 3))
        self._stage_force = np.zeros((n, 3))
        self._stage_torque = np.zeros((n, 3))
        # rho_f int u dV and int r x u dV over each particle at the end of the last step
        self._inside_prev: tuple[np.ndarray, np.ndarray] | None = None
        self.inside_change = (np.zeros((n, 3)), np.zeros((n, 3)))
        h = min(self.grid.spacing)
        self.B = geo.box_size(float(np.max(state.radius)) if n else h, h, scheme.margin)
        self._groups = None
        self._grouped_at = None
        self.solid = None  # the covered nodes and their fractions (ibmflow.forcing.solid)
        self._work = Workspace()  # buffers of the per-step geometry
        # the scheme forces the predicted velocity (before the projection), or the projected one
        self.before_projection = scheme.stage == "pre_projection"
        # forcing before the projection sees the last pressure gradient (``FluidSolver.predict``)
        self.incremental = self.before_projection and scheme.incremental_pressure
        scheme.set_fluid(fluid.nu)
        scheme.fluid_solver = fluid  # a scheme whose forces enter the viscous solve uses it
        # past the explicit viscous limit (Crank–Nicolson, forces inside its solve) dt may be
        # many particle relaxation times: the drag's dependence on the particle's own velocity
        # is then taken implicitly, linearised with Stokes' coefficients 3 pi mu d and pi mu d^3
        # (a backward-Euler relaxation that changes no steady state: F + W = 0 there)
        large = fluid.viscous != "explicit" and not scheme.large_dt_refusal(scheme.params)
        mu = rho_f * fluid.nu
        d = 2.0 * state.radius
        self.drag_coefficient = 3.0 * np.pi * mu * d if large else np.zeros(n)
        self.rotation_coefficient = np.pi * mu * d**3 if large else np.zeros(n)
        self.drag_in_dem = False  # the DEM's sub-steps take the implicit drag (set by the owner)
        # a scheme that solves the particles' motion with its marker system (direct forcing
        # inside the Crank–Nicolson solve): each stage gets the particles' velocities before
        # its impulse and their mobilities (``_stage_motion``)
        self.implicit_motion = large and hasattr(scheme, "stage_motion")
        self.contact_force = None  # callable: the DEM's last contact force and torque
        # touching free particles move as one rigid body in the marker solve below this gap
        # (a fraction of the smaller radius; ``ibmflow.forcing.bodies``): the scheme's
        # ``contact_bodies``, with ``near_pairs`` (callable: candidate pairs) set by the owner
        self.body_gap = getattr(scheme.params, "contact_bodies", None)
        # bodies from the k-core of the touching pairs and the particles touching it
        self.body_core = getattr(scheme.params, "body_core", 1)
        self.near_pairs = None
        self.bodies = None
        self._dt_prev = 0.0
        self._v_start = self._w_start = None  # the velocities the step started from
        self.stage_times = stage_times(scheme, fluid)
        self._auto_stages = getattr(scheme.params, "stage_positions", None) is None  # unset
        self._p_start = None  # the positions the step started from, while stages move them
        self._dt = 0.0
        # the geometry kept while no particle moved past the tolerance (``stage_geometry``)
        self.built = BuiltAt(getattr(scheme.params, "geometry_tolerance", 0.0), self.grid)
        self._restore_at = None  # from a checkpoint: the positions its geometry was built at

    # --- per step --------------------------------------------------------------------------------
    @property
    def moving(self) -> bool:
        """Whether any particle moves (a scene of fixed particles has no rigid-body update)."""
        return bool(np.any(self.state.constraint != FIXED))

    @property
    def last_acceleration(self) -> np.ndarray:
        """du/dt of each particle over the last step."""
        return self._accel

    def begin_step(self, dt: float | None = None) -> None:
        """Geometry at the step's start positions; with ``stage_times`` and a step ``dt``, each
        stage's forcing takes its own (``force``), and the start's is built only where the
        first step's inside-fluid integral needs it."""
        st = self.state
        staged = self.stage_times is not None and dt is not None and self.moving
        if staged and self._auto_stages:
            staged = crossing(st.velocity, dt, min(self.grid.spacing)) > MIDPOINT_CROSSING
        self._dt = dt if staged else 0.0
        restart, self._restore_at = self._restore_at, None
        if self.moving or self._grouped_at is None:  # fixed particles: geometry once
            if not staged or self._inside_prev is None:
                if restart is not None:  # where the run's geometry was built
                    self.built.position, self.built.radius = restart, st.radius.copy()
                if self.built.stale(st):
                    self._geometry()
                elif restart is not None:  # kept there: built there again
                    with self.built.at_centres(st):
                        self._geometry()
                    self.built.seen = self.built.builds  # kept, as in the run
        self.built.begin(st, self.rho_f)
        self.scheme.refresh_walls()
        self._stage_force[:] = 0.0
        self._stage_torque[:] = 0.0
        self._stage_time = 0.0
        self._v_start = st.velocity.copy()
        self._w_start = st.angular_velocity.copy()
        if self.implicit_motion:
            self._begin_motion()
        if self._inside_prev is None:  # the first step: the fluid in the particle as it starts
            self._inside_prev = self.inside_momentum()

    def _geometry(self, covered: bool = True) -> None:
        """Boxes, covered nodes and the scheme's stencils at the particles' present positions;
        ``covered`` False keeps the last covered nodes (a scheme that does not read them, in a
        stage before the last, whose nodes the inside-fluid integral takes)."""
        st, g = self.state, self.grid
        self.origin = geo.box_origins(st.position, np.array(g.spacing), self.B)
        if covered or self.solid is None:
            self.solid = solid.SolidRuns(st, self.origin, g, self.B, self._work)
        self.scheme.update_geometry(st, self.origin, self.solid, self.B)
        self.built.mark(st)
        self._regroup()

    def _stage_geometry(self, stage: int) -> None:
        """The particles at the middle of RK stage ``stage``, x_n + c dt u_n (the stages'
        forcing then sums to a second-order quadrature in time, sum_k adt_k c_k = dt / 2), and
        the geometry there; ``restore_positions`` puts them back at x_n."""
        if not self._dt:
            return
        st, g = self.state, self.grid
        if self._p_start is None:
            self._p_start = st.position.copy()
        st.position[...] = self._p_start + self.stage_times[stage] * self._dt * self._v_start
        wrap(st.position, g.lengths, g.periodic)
        self._geometry(self.scheme.reads_covered or stage == len(self.stage_times) - 1)

    def _regroup(self) -> None:
        """Colour groups of non-overlapping boxes, rebuilt when particles moved over half a cell."""
        st, g = self.state, self.grid
        h = min(g.spacing)
        if self._grouped_at is not None:
            d = minimum_image(st.position - self._grouped_at, g.lengths, g.periodic)
            if np.max(np.abs(d), initial=0.0) < 0.5 * h:
                return
        reach = 0.5 * self.B * max(g.spacing) + h
        self._groups = geo.colour_groups(st.position, reach, g.lengths, g.periodic)
        self._grouped_at = st.position.copy()

    def _loads(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Gravity less buoyancy per particle, and the virtual masses of translation and
        rotation, C_V rho_f V and C_V (rho_f / rho_p) I."""
        st = self.state
        weight = (st.mass - self.rho_f * st.volume)[:, None] * self.gravity[None, :]
        mv = self.virtual_mass * self.rho_f * st.volume
        return weight, mv, self.virtual_mass * self.rho_f / st.density * st.inertia

    def _lagged(self) -> tuple[np.ndarray, np.ndarray]:
        """The DEM's contact force and torque of its last evaluation (zero without a DEM)."""
        n = len(self.state)
        if self.contact_force is None:
            return np.zeros((n, 3)), np.zeros((n, 3))
        return self.contact_force()

    def _begin_motion(self) -> None:
        """The known forces of the step for the stages' implicit particle motion: gravity less
        buoyancy, the virtual-mass term, the inside-fluid rate of the last step and the DEM's
        last contact force, with the masses (mass + virtual mass) and the mobility masks."""
        st = self.state
        weight, mv, iv = self._loads()
        fc, tc = self._lagged()
        lin = ang = 0.0
        if self._dt_prev > 0.0:
            lin = self.inside_change[0] / self._dt_prev
            ang = self.inside_change[1] / self._dt_prev
        m, inertia = st.mass + mv, st.inertia + iv
        moves, free = mobility(st)
        pairs = np.zeros((0, 2), np.int64)
        if self.body_gap is not None and self.near_pairs is not None:
            pairs = self.near_pairs()
        joinable = (moves.min(axis=1) > 0.0) & (free > 0.0)
        b = bodies.find_bodies(st.position, st.radius, joinable, pairs, self.body_gap or 0.0,
                               self.grid.lengths, self.grid.periodic, m, inertia,
                               self.body_core)
        self.bodies = b
        # a body of one keeps its particle's held directions; a larger one is free
        alone = ~b.shared
        mb = np.ones((b.count, 3))
        fb = np.ones(b.count)
        mb[b.label[alone]] = moves[alone]
        fb[b.label[alone]] = free[alone]
        iinv = np.linalg.inv(b.inertia)
        C = np.zeros((b.count, 6, 6))
        K = np.zeros((b.count, 6, 6))
        idx = np.arange(3)
        C[:, idx, idx] = mb * (self.rho_f / b.mass)[:, None]
        K[:, idx, idx] = mb * (b.mass / self.rho_f)[:, None]
        C[:, 3:, 3:] = fb[:, None, None] * self.rho_f * iinv
        K[:, 3:, 3:] = fb[:, None, None] * b.inertia / self.rho_f
        self._mobile = (mb, fb, iinv, C, K, np.concatenate([mb, fb[:, None] * np.ones(3)],
                                                            axis=1) > 0.0)
        self._ext = bodies.body_sums(b, weight + mv[:, None] * self._accel + lin + fc,
                                     iv[:, None] * self._alpha + ang + tc)
        self._body_start = bodies.body_velocities(b, m, inertia, self._v_start, self._w_start)

    def _stage_motion(self) -> bodies.StageMotion:
        """Each body's velocity and spin before this stage's impulse (the stages so far, the
        known forces over the step's time so far) and its mobilities rho_f / (m + m_V),
        rho_f (I + I_V)^-1, zero for velocities that are held."""
        b = self.bodies
        mb, fb, iinv, C, K, free6 = self._mobile
        ef, et = self._ext
        sf, st_ = bodies.body_sums(b, self._stage_force, self._stage_torque)
        t = self._stage_time
        V0, W0 = self._body_start
        V = V0 + mb * (ef * t - sf) / b.mass[:, None]
        W = W0 + fb[:, None] * np.einsum("bij,bj->bi", iinv, et * t - st_)
        return bodies.StageMotion(V, W, V0, W0, C, K, free6, b.label, b.offset)

    def _end_motion(self):
        """The particles' velocities and spins in their bodies' motion at the step's end."""
        sm = self._stage_motion()
        return bodies.member_velocities(self.bodies, sm.V, sm.W)

    def prepare_stage(self, fields, stage: int) -> None:
        """Before RK stage ``stage`` predicts: the stage's geometry, and the velocity ``fields``
        at its start for a scheme that integrates from there (volume fraction)."""
        self._stage_geometry(stage)
        self.scheme.before_stage(fields)

    def force(self, fields, stage: int, adt: float) -> None:
        """The scheme's forcing of RK stage ``stage`` on ``fields`` (ghosts filled after it); its
        impulse on the particles is summed over the step."""
        self.scheme.begin_stage(stage, adt)
        if self.implicit_motion:
            self._stage_time += adt
            self.scheme.stage_motion = self._stage_motion()
        with self.built.at_centres(self.state):  # where the geometry was built
            f, t = self.scheme.apply(fields, self.state, adt, self._groups)
        self.grid.fill_velocity(fields)
        self._stage_force += adt * f
        self._stage_torque += adt * t

    def inside_momentum(self) -> tuple[np.ndarray, np.ndarray]:
        """rho_f times the alpha-weighted integrals of u and r x u over each particle."""
        st, g = self.state, self.grid
        n = len(st)
        lin, ang = np.zeros((n, 3)), np.zeros((n, 3))
        views, shape = solid.flat(self.fluid.velocity)
        sr = self.solid
        solid.inside_momentum(*views, shape, self.built.centres(st), self.origin,
                              np.array(g.spacing), sr.rstart, sr.runs, sr.frac, lin, ang)
        return self.rho_f * lin, self.rho_f * ang

    def impulses(self, dt: float) -> None:
        """Hydrodynamic force and torque of the step from its impulses.

        The inside-fluid term is the change of rho_f int u dV over the moving particle: the
        integral at the end of this step over this step's (last stage's) volume minus the one at
        the end of the last step over the last step's volume. Each field is taken where its own
        step's forcing acted, so once the flow around a moving sphere has its form, a rigid
        motion contributes exactly d(m_f u_p)/dt. The same region at both ends of a step would
        add -rho_f V omega x u_p every step (with it the seed's ch. 5 lift had the wrong sign).
        """
        lin, ang = self.inside_momentum()
        self.inside_change = (self.built.correct(lin - self._inside_prev[0]),
                              ang - self._inside_prev[1])
        self._inside_prev = (lin, ang)
        self.hydro_force = (self.inside_change[0] - self._stage_force) / dt
        self.hydro_torque = (self.inside_change[1] - self._stage_torque) / dt
        st = self.state
        weight, mv, iv = self._loads()
        # Schwarz et al. (2015) eq. 13: (m + C rho_f V) a = F + W + C rho_f V a_prev, with the
        # implicit drag (m + C rho_f V + c dt) a on the left when dt may exceed the relaxation time
        # the implicit drag where neither the stages nor the DEM take the particles' motion
        here = 0.0 if (self.drag_in_dem or self.implicit_motion) else dt
        fc, tc = self._lagged() if self.implicit_motion else (0.0, 0.0)
        if self.implicit_motion:
            # the motion the marker solve gave the fluid at the step's end: its inertial terms
            # (virtual mass, inside-fluid rate) are weighed there by 1 / (m + m_V); re-derived
            # here from the impulses and scaled by the DEM's gamma dt below they would feed
            # c (m_f / m) times the last velocity change back, unstable at dt >> tau_p
            v_end, w_end = self._end_motion()
            acc = (v_end - self._v_start) / dt
            alp = (w_end - self._w_start) / dt
        else:
            acc = (self.hydro_force + weight + mv[:, None] * self._accel + fc) / \
                (st.mass + mv + self.drag_coefficient * here)[:, None]
            alp = (self.hydro_torque + iv[:, None] * self._alpha + tc) / \
                (st.inertia + iv + self.rotation_coefficient * here)[:, None]
        if self.drag_in_dem and self.implicit_motion:
            # the DEM relaxes from v_n with the linearised drag c: the held acceleration that
            # takes it to v_n + acc dt in the step without contacts, a gamma dt / (1 - e^-gamma dt)
            # (gamma = c/m); the contact force it adds itself, so the lagged one comes off
            for a, c, mass in ((acc, self.drag_coefficient, st.mass),
                               (alp, self.rotation_coefficient, st.inertia)):
                x = c * dt / mass
                a *= np.where(x > 0, x / -np.expm1(-np.where(x > 0, x, 1.0)), 1.0)[:, None]
        self.motion_force = st.mass[:, None] * acc - weight - fc
        self.motion_torque = st.inertia[:, None] * alp - tc
        if self.implicit_motion and self.drag_in_dem and self.bodies is not None:
            # a body's member: the hydrodynamic force its own markers took, with the DEM's
            # drag about v_n moved to the body's motion v_end (F - c (v - v_end)); its contacts
            # then carry the body's internal stress, which the solve's loads never held
            mem = self.bodies.shared
            self.motion_force[mem] = (self.hydro_force + self.drag_coefficient[:, None]
                                      * (v_end - self._v_start))[mem]
            self.motion_torque[mem] = (self.hydro_torque + self.rotation_coefficient[:, None]
                                       * (w_end - self._w_start))[mem]
        self._dt_prev = dt

    def restore_positions(self) -> None:
        """The particles back at the step's start positions after the stages moved them."""
        if self._p_start is not None:
            self.state.position[...] = self._p_start
            self._p_start = None

    def dem_load(self) -> tuple:
        """What the DEM's sub-steps hold: the motion force and torque, and the linearised drag
        coefficients where the step is past the explicit viscous limit (else None)."""
        large = bool(np.any(self.drag_coefficient))
        return (self.motion_force, self.motion_torque,
                self.drag_coefficient if large else None,
                self.rotation_coefficient if large else None)

    def move(self, dt: float) -> None:
        """Newton–Euler with the step's hydrodynamic impulse and buoyancy-corrected gravity
        (seed ch. 5: a lateral-fixed sphere's cross-section velocity is zero every step)."""
        st, g = self.state, self.grid
        weight = (st.mass - self.rho_f * st.volume)[:, None] * self.gravity[None, :]
        newton_euler(st, self.motion_force + weight, self.motion_torque, dt, g.lengths,
                     g.periodic)

    def end_motion(self, dt: float) -> None:
        """The accelerations the particles actually had this step (constraints and contacts
        included), for the next step's virtual-mass term."""
        self._accel = (self.state.velocity - self._v_start) / dt
        self._alpha = (self.state.angular_velocity - self._w_start) / dt

    def state_dict(self) -> dict:
        d = {"hydro_force": self.hydro_force.copy(), "hydro_torque": self.hydro_torque.copy(),
             "motion_force": self.motion_force.copy(), "motion_torque": self.motion_torque.copy(),
             "accel": self._accel.copy(), "alpha": self._alpha.copy(),
             "dt_prev": np.array(self._dt_prev), "inside_change_lin": self.inside_change[0].copy(),
             "inside_change_ang": self.inside_change[1].copy()}
        if self._inside_prev is not None:
            d["inside_lin"], d["inside_ang"] = (a.copy() for a in self._inside_prev)
        d.update(self.built.state_dict())
        d.update({f"scheme_{k}": v.copy() for k, v in self.scheme.state_dict().items()})
        return d

    def load_state_dict(self, d) -> None:
        self.hydro_force = np.array(d["hydro_force"])
        self.hydro_torque = np.array(d["hydro_torque"])
        for key, attr in (("motion_force", "motion_force"), ("motion_torque", "motion_torque"),
                          ("accel", "_accel"), ("alpha", "_alpha")):
            if key in d:
                setattr(self, attr, np.array(d[key]))
        self._dt_prev = float(d.get("dt_prev", 0.0))
        if "inside_change_lin" in d:
            self.inside_change = (np.array(d["inside_change_lin"]), np.array(d["inside_change_ang"]))
        self._inside_prev = ((np.array(d["inside_lin"]), np.array(d["inside_ang"]))
                             if "inside_lin" in d else None)
        self._restore_at = self.built.load_state_dict(d, len(self.state))
        self.scheme.load_state_dict({k[len("scheme_"):]: np.array(v) for k, v in d.items()
                                     if k.startswith("scheme_")})

