"""DEM sub-stepping of a ParticleState under the registered interaction models.

``advance(dt_outer)`` takes as many equal sub-steps as the stiffest model needs: a contact of
duration t_c = pi sqrt(m*/k_n) gets ``steps_per_contact`` of them, so the fluid step
never shrinks for a stiff contact. With ``max_substeps`` an outer step that needs more sub-steps
is refused (``SubstepLimitError``), never clamped (``limits.py``). The sub-steps are velocity
Verlet (kick-drift-kick) with the forces evaluated at velocities predicted to the end of the step
(see ``loop.py``), the hydrodynamic force and torque held constant over them, or, past the
particle relaxation time, linearised about the step's start (``advance``'s drag).
"""

from __future__ import annotations

import contextlib
import math
import time as _time
from typing import Any, Sequence

import numba
import numpy as np

from ibmflow.dem.codegen import dem_module
from ibmflow.dem.records import Box, Loads, Numbered, Spheres, Tracking
from ibmflow.dem.limits import (SubstepLimitError, model_steps, pair_scales, substep_errors,
                                substeps_needed)
from ibmflow.particles.motion import hold
from ibmflow.particles.state import FIXED, ParticleState
from ibmflow.registry import REGISTRIES, PluginError, plugin_call

__all__ = ["DemSolver"]


class DemSolver:
    """Owns the particles, the interaction models, the box and the contact history.

    On more than one numba thread, and from ``parallel_from`` spheres on, the pair sweep runs in
    parallel with the serial loop's trajectories to the bit (``dem/pairs.py``); below that the
    threads gained nothing (benchmarks/dem.py: 0.8-1.2x at 400 spheres, 1.3-1.5x at 10 000).

    Parameters: ``state`` (ParticleState, updated in place), ``interactions`` (list of the
    models' Params), ``lengths`` (box, m), ``periodic`` (three flags; the other axes end in
    walls at 0 and L), ``gravity`` (m/s^2), ``steps_per_contact`` (sub-steps per contact
    duration), ``fluid_density`` (adds buoyancy -rho_f V g), ``wall_velocity`` ((3, 2, 3):
    axis, low/high, velocity), ``skin`` (Verlet-list skin, default a tenth of the smallest
    diameter), ``max_substeps`` (sub-steps allowed per ``advance``; None: no bound).
    """

    parallel_from = 2000

    def __init__(self, state: ParticleState, interactions: Sequence[Any], lengths, periodic,
                 gravity=(0.0, 0.0, 0.0), steps_per_contact: int = 32,
                 fluid_density: float | None = None, wall_velocity=None,
                 skin: float | None = None, max_substeps: int | None = None):
        if steps_per_contact < 1:
            raise ValueError(f"steps_per_contact must be >= 1, got {steps_per_contact}")
        self.state = state
        self.params = list(interactions)
        reg = REGISTRIES["interactions"]
        self.models = [reg.get(p.kind) for p in self.params]
        self.lengths = np.asarray(lengths, dtype=np.float64).reshape(3)
        self.periodic = np.asarray(periodic, dtype=np.bool_).reshape(3)
        self.gravity = np.asarray(gravity, dtype=np.float64).reshape(3)
        self.steps_per_contact = int(steps_per_contact)
        self.max_substeps = None if max_substeps is None else int(max_substeps)
        self.fluid_density = fluid_density
        self.walls = np.array([2 * a + s for a in range(3) if not self.periodic[a] for s in (0, 1)],
                              dtype=np.int64)
        wv = np.zeros((3, 2, 3)) if wall_velocity is None else np.asarray(wall_velocity, float)
        self.wall_velocity = np.ascontiguousarray(wv.reshape(6, 3))
        self._mod = dem_module(self.models)
        self._P = tuple(np.ascontiguousarray(
            plugin_call("interactions", p.kind, "pack()", m.pack, p), dtype=np.float64)
            for m, p in zip(self.models, self.params)) or (np.zeros(1),)
        n = len(state)
        rmax = float(state.radius.max()) if n else 0.0
        rmin = float(state.radius.min()) if n else 0.0
        self.cut = max([plugin_call("interactions", p.kind, "reach()", m.reach, p, rmax)
                        for m, p in zip(self.models, self.params)] + [0.0])
        self.skin = 0.2 * rmin if skin is None else float(skin)
        self.history_size = int(self._mod.HISTORY_SIZE)
        mass = state.mass
        self._invm = np.where(state.constraint == FIXED, 0.0, 1.0 / np.where(mass > 0, mass, 1.0))
        self._invi = np.where(state.constraint == FIXED, 0.0, 1.0 / np.where(mass > 0, state.inertia, 1.0))
        self._fc = np.zeros((n, 3))  # contact force and torque per particle
        self._tc = np.zeros((n, 3))
        for a in range(3):  # wrapped coordinates on periodic axes (the loop's minimum image)
            if self.periodic[a] and n:
                x = state.position[:, a]
                out = (x < 0.0) | (x >= self.lengths[a])
                x[out] -= self.lengths[a] * np.floor(x[out] / self.lengths[a])
        # The loop works on copies numbered in cell order (renumbered at each rebuild): particle
        # perm[k] is number k. Pairs, rows, hist, wall_hist and ref_pos use these numbers.
        self.perm = np.arange(n, dtype=np.int64)
        self._x = state.position.copy()
        self._v = state.velocity.copy()
        self._w = state.angular_velocity.copy()
        self._fci = np.zeros((n, 3))
        self._tci = np.zeros((n, 3))
        self._vp = np.zeros((n, 3))
        self._wp = np.zeros((n, 3))
        # contact work of the current advance, and the kicks' impulse where keep_mean is set
        self._work = np.zeros((n, 2))
        self.keep_mean = False  # set by a fluid coupling that lags the mean contact force
        self._fc_mean = np.zeros((n, 3))  # their means over the last advance's sub-steps
        self._tc_mean = np.zeros((n, 3))
        self._has_mean = False
        self._dxp = np.zeros((n, 6))
        self.step_work = {"contacts": 0.0, "walls": 0.0}  # the last advance's, J
        self._gather_constants()
        self._pairs = np.zeros((0, 2), np.int64)
        self.rows = np.zeros(n + 1, np.int64)  # number k's pairs: _pairs[rows[k]:rows[k + 1]]
        self.hist = np.zeros((0, self.history_size))
        self.wall_hist = np.zeros((n * len(self.walls), self.history_size))  # k * walls + w
        self.ref_pos = self._x.copy()
        self._counters = np.zeros(2, np.int64)  # rebuilds inside advance, and since renumbering
        self._track = np.zeros(1)  # bound on the largest displacement since the last rebuild
        self.time = 0.0
        self.substeps = 0  # sub-steps taken by the last advance
        self.substeps_total = 0  # and by all advances, with their wall time (after the first)
        self.advance_seconds = 0.0
        self._advanced = False
        self._dt_max = self._max_dt()
        self._hold_constraints()
        if self.models and n:
            self._rebuild()
            # forces of the initial state, history left untouched
            self._evaluate(self.hist.copy(), self.wall_hist.copy(), min(self._dt_max, 1.0))

    def _gather_constants(self) -> None:
        s, p = self.state, self.perm
        self._ri = s.radius[p].copy()
        self._invmi = self._invm[p].copy()
        self._invii = self._invi[p].copy()
        self._coni = s.constraint[p].copy()

    @property
    def pairs(self) -> np.ndarray:
        """The Verlet list as particle indices (i < j), row m's history being hist[m]."""
        q = self.perm[self._pairs]
        return np.sort(q, axis=1) if len(q) else q.reshape(-1, 2)

    # ---- sub-step size ----------------------------------------------------------------------
    def _scales(self) -> list[tuple[float, float]]:
        s = self.state
        return pair_scales(s.mass, s.radius, s.constraint, len(self.walls) > 0)

    def _max_dt(self) -> float:
        return min([dt for dt, _, _ in model_steps(self.params, self._scales(),
                                                   self.steps_per_contact)] + [math.inf])

    def substep_errors(self, dt_outer: float, max_substeps: int, step: str = "",
                       outer: str = "outer step") -> list[tuple[str, str]]:
        """(field path, message) for each model needing more than max_substeps per dt_outer."""
        return substep_errors(self.params, self._scales(), self.steps_per_contact, dt_outer,
                              max_substeps, step, outer)

    def contact_time(self) -> float:
        """t_c = pi sqrt(m*/k_n) of the stiffest model for the lightest pair (inf: no contacts)."""
        return self._dt_max * self.steps_per_contact

    @property
    def rebuilds(self) -> int:
        """Neighbour-list rebuilds during the sub-steps so far."""
        return int(self._counters[0])

    def substeps_for(self, dt_outer: float) -> int:
        return substeps_needed(dt_outer, self._dt_max)

    # ---- stepping ---------------------------------------------------------------------------
    def _external(self, hydro_force, hydro_torque) -> tuple[np.ndarray, np.ndarray]:
        s = self.state
        buoyant = s.mass - (0.0 if self.fluid_density is None else self.fluid_density * s.volume)
        fext = buoyant[:, None] * self.gravity[None, :]
        if hydro_force is not None:
            fext = fext + np.asarray(hydro_force, dtype=np.float64).reshape(len(s), 3)
        text = np.zeros((len(s), 3)) if hydro_torque is None else \
            np.array(hydro_torque, dtype=np.float64).reshape(len(s), 3)
        return np.ascontiguousarray(fext), np.ascontiguousarray(text)

    def _accelerations(self, fext, text) -> tuple[np.ndarray, np.ndarray]:
        """fext / m and text / I, as one row when every free sphere has the same."""
        free = self.state.constraint != FIXED
        out = []
        for f, inv in ((fext, self._invm), (text, self._invi)):
            a = f * inv[:, None]
            if not np.any(free):
                a = np.zeros((1, 3))
            elif np.all(a[free] == a[free][0]):
                a = a[free][:1]
            out.append(np.ascontiguousarray(a))
        return out[0], out[1]

    def _relaxation(self, dt: float, drag, rotation_drag, fext, text):
        """The kicks' relaxation factors for a drag linearised about the velocities at the
        start of the outer step: F(v) = F_n - c (v - v_n), T(w) = T_n - c_r (w - w_n). Over a
        sub-step's half kick dv/dt = a + gamma v_n - gamma v (gamma = c/m) is integrated exactly
        (v <- E v + G (a + gamma v_n), E = exp(-gamma dt/2), G = (1 - E)/gamma), so a sphere
        relaxes to its terminal velocity in any number of sub-steps and never overshoots it.
        Returns fext, text with c v_n, c_r w_n added, and the factors (one row per sphere)."""
        s = self.state
        h = 0.5 * dt
        cols = []
        for c, inv, vel in ((drag, self._invm, s.velocity), (rotation_drag, self._invi,
                                                              s.angular_velocity)):
            c = np.zeros(len(s)) if c is None else np.asarray(c, dtype=np.float64).reshape(len(s))
            gam = c * inv
            e = np.exp(-gam * h)
            g = np.where(gam > 0, -np.expm1(-gam * h) / np.where(gam > 0, gam, 1.0), h)
            cols += [e, g]
            if vel is s.velocity:
                fext = fext + (c * (inv > 0))[:, None] * vel
            else:
                text = text + (c * (inv > 0))[:, None] * vel
        return fext, text, np.ascontiguousarray(np.stack(cols, axis=1))

    def advance(self, dt_outer: float, hydro_force=None, hydro_torque=None, drag=None,
                rotation_drag=None) -> None:
        """Advance by dt_outer in equal sub-steps, hydrodynamic force and torque held constant,
        or with ``drag`` and ``rotation_drag`` (per sphere, N s/m and N m s) linearised about
        the velocities the step starts from (``_relaxation``)."""
        s = self.state
        nsub = self.substeps_for(dt_outer)
        if self.max_substeps is not None and nsub > self.max_substeps:
            raise SubstepLimitError(self.substep_errors(dt_outer, self.max_substeps,
                                                        "DemSolver.advance"))
        self.substeps = nsub
        if len(s) == 0:
            self.time += dt_outer
            return
        fext, text = self._external(hydro_force, hydro_torque)
        dt = dt_outer / nsub
        held_f, held_t = fext, text
        if drag is None and rotation_drag is None:
            relax = np.array([[1.0, 0.5 * dt, 1.0, 0.5 * dt]])
        else:
            fext, text, relax = self._relaxation(dt, drag, rotation_drag, fext, text)
            relax = np.ascontiguousarray(relax[self.perm])
        aext, bext = self._accelerations(fext, text)
        if len(aext) > 1:
            aext = aext[self.perm]
        if len(bext) > 1:
            bext = bext[self.perm]
        if self._work.shape[1] != (8 if self.keep_mean else 2):
            self._work = np.zeros((len(s), 8 if self.keep_mean else 2))
        self._work[...] = 0.0
        t0 = _time.perf_counter()
        with self._plugins("the DEM loop (numba compile, with its pair function inlined)"):
            threads = (self.models and numba.get_num_threads() > 1
                       and len(s) >= self.parallel_from)
            run = self._mod.advance_threads if threads else self._mod.advance
            self._pairs, self.rows, self.hist = run(
                nsub, dt, Spheres(s.position, s.velocity, s.angular_velocity, self._fc, self._tc),
                self._numbered(), self._box(), Loads(s.flow_axis, aext, bext, relax),
                Tracking(self.wall_hist, self.ref_pos, self._counters, self._track), self._P,
                self._pairs, self.rows, self.hist, self.skin, self.cut)
        if self._advanced:  # the first call may compile or load the loop
            self.advance_seconds += _time.perf_counter() - t0
            self.substeps_total += nsub
        self._advanced = True
        if self.keep_mean:
            self._fc_mean[self.perm] = self._work[:, 2:5] / nsub
            self._tc_mean[self.perm] = self._work[:, 5:8] / nsub
            self._has_mean = True
        self.step_work = {"contacts": float(np.sum(self._work[:, 0])),
                          "walls": float(np.sum(self._work[:, 1]))}
        s.force[:] = self._fc + held_f
        s.torque[:] = self._tc + held_t
        self.time += dt_outer

    @contextlib.contextmanager
    def _plugins(self, what: str):
        """A numba compile error of the loop that holds plugin pair functions names the plugins
        (the first as the PluginError's entry). Other exceptions pass through: raised in the
        compiled loop, they may come from the loop itself as well as from a pair function."""
        from numba.core.errors import NumbaError

        try:
            yield
        except NumbaError as exc:
            entries = REGISTRIES["interactions"].entries()
            plugins = [entries[p.kind] for p in self.params if entries[p.kind].is_plugin]
            if not plugins:
                raise
            others = [e.name for e in plugins[1:]]
            where = what + (f", with plugin(s) {', '.join(others)}" if others else "")
            raise PluginError(plugins[0], where, exc) from exc

    def _rebuild(self) -> None:
        s = self.state
        self._x[...] = s.position[self.perm]
        self._v[...] = s.velocity[self.perm]
        self._w[...] = s.angular_velocity[self.perm]
        z = np.zeros((1, 3))
        self._pairs, self.rows, self.hist = self._mod.rebuild(
            True, self._numbered(), Loads(s.flow_axis, z, z, np.ones((1, 4))), self._box(),
            self.wall_hist, self.ref_pos, self._pairs, self.hist, self.cut + self.skin)

    def _numbered(self) -> Numbered:
        return Numbered(self.perm, self._x, self._v, self._w, self._ri, self._invmi, self._invii,
                        self._coni, self._fci, self._tci, self._vp, self._wp, self._work,
                        self._dxp)

    def _box(self) -> Box:
        return Box(self.lengths, self.periodic, self.walls, self.wall_velocity)

    def _evaluate(self, hist, wall_hist, dt) -> None:
        """Forces of the state as it is (numbered copies current) into fc, tc."""
        with self._plugins("the DEM force evaluation (numba compile, with its pair function "
                           "inlined)"):
            self._mod.evaluate(self._numbered(), self._box(), self._P, self._pairs, self.rows,
                               hist, wall_hist, self.cut, dt)
        self._fc[self.perm] = self._fci
        self._tc[self.perm] = self._tci

    def _hold_constraints(self) -> None:
        hold(self.state)

    # ---- diagnostics and checkpoints --------------------------------------------------------
    def contact_force(self) -> tuple[np.ndarray, np.ndarray]:
        """Interaction force and torque on each particle from the last evaluation."""
        return self._fc.copy(), self._tc.copy()

    def mean_contact_force(self) -> tuple[np.ndarray, np.ndarray]:
        """Interaction force and torque on each particle, means over the last advance's
        sub-steps (the impulse over its time; before the first, or without ``keep_mean``, the
        last evaluation): what the fluid step lags. The last sub-step's alone carries the
        contacts' vibration."""
        if not self._has_mean:
            return self._fc.copy(), self._tc.copy()
        return self._fc_mean.copy(), self._tc_mean.copy()

    def energy(self) -> dict[str, float]:
        """Kinetic (translation, rotation) and gravitational potential energy, J."""
        s = self.state
        m = s.mass
        kin = 0.5 * float(np.sum(m * np.sum(s.velocity**2, axis=1)))
        rot = 0.5 * float(np.sum(s.inertia * np.sum(s.angular_velocity**2, axis=1)))
        buoyant = m - (0.0 if self.fluid_density is None else self.fluid_density * s.volume)
        pot = -float(np.sum(buoyant * (s.position @ self.gravity)))
        return {"kinetic": kin, "rotational": rot, "potential": pot, "total": kin + rot + pot}

    def summary(self) -> dict:
        """Energies, contacts, coordination number, packing fraction (``dem.packing``)."""
        from ibmflow.dem.packing import packing_summary

        return packing_summary(self)

    def state_dict(self) -> dict[str, np.ndarray]:
        """Everything a restart needs to continue bitwise: particles, the numbering of the
        loop's copies (perm), Verlet list and history in that numbering, forces."""
        d = {f"particles/{k}": v for k, v in self.state.state_dict().items()}
        d.update({"perm": self.perm.copy(), "pairs": self._pairs.copy(), "hist": self.hist.copy(),
                  "wall_hist": self.wall_hist.copy(), "ref_pos": self.ref_pos.copy(),
                  "drift_bound": self._track.copy(), "rebuilds": self._counters.copy(),
                  "contact_force": self._fc.copy(), "contact_torque": self._tc.copy(),
                  "contact_force_mean": self._fc_mean.copy(),
                  "contact_torque_mean": self._tc_mean.copy(),
                  "time": np.array(self.time)})
        return d

    def load_state_dict(self, d) -> None:
        from ibmflow.particles.neighbours import rows_of

        s = ParticleState.from_state_dict({k.split("/", 1)[1]: v for k, v in d.items()
                                           if k.startswith("particles/")})
        n = len(self.state)
        if len(s) != n:
            raise ValueError(f"checkpoint holds {len(s)} particles, this solver {n}")
        for k in ParticleState.ARRAYS:
            getattr(self.state, k)[...] = getattr(s, k)
        perm = np.asarray(d.get("perm", np.arange(n)), dtype=np.int64).reshape(n)
        if not np.array_equal(np.sort(perm), np.arange(n)):
            raise ValueError("checkpoint perm is not a permutation of the particles")
        self.perm[...] = perm
        self._gather_constants()
        self._pairs = np.ascontiguousarray(d["pairs"], dtype=np.int64).reshape(-1, 2)
        self.rows = rows_of(self._pairs, n)
        self.hist = np.ascontiguousarray(d["hist"], dtype=np.float64).reshape(-1, self.history_size)
        self.wall_hist[...] = np.asarray(d["wall_hist"]).reshape(self.wall_hist.shape)
        # without the bound, measure the displacement at the next sub-step
        self._track[...] = d.get("drift_bound", np.inf)
        self._counters[...] = d.get("rebuilds", np.zeros(2, np.int64))
        self.ref_pos[...] = d["ref_pos"]
        self._fc[...] = d["contact_force"]
        self._tc[...] = d["contact_torque"]
        self._has_mean = "contact_force_mean" in d
        if self._has_mean:
            self._fc_mean[...] = d["contact_force_mean"]
            self._tc_mean[...] = d["contact_torque_mean"]
        self._fci[...] = self._fc[self.perm]
        self._tci[...] = self._tc[self.perm]
        self.time = float(d["time"])
