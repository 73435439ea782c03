"""The run loop: assemble the stages a scene needs, step, run scheduled callbacks.

``Simulation.run()`` is a plain loop (Oceananigans' ``run!``): choose dt, advance every stage, then
call each callback whose schedule is due. Output, progress and guards hang off it as callbacks.
"""

from __future__ import annotations

import math
import sys
import time as _time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ibmflow.config.output import Guard
from ibmflow.config.scene import BaseScene, Walls
from ibmflow.fluid import operators as ops
from ibmflow.fluid.timestepper import (RK3_IMAG_BOUND, Drive, FluidSolver,
                                       viscous_dt_limit)
from ibmflow.grid import Grid
from ibmflow.output.guard import scan as guard_scan
from ibmflow.particles.state import FIXED
from ibmflow.registry import REGISTRIES


# dt: auto with particles inside an implicit viscous solve: at most this many times the explicit
# viscous limit, as far as it is verified (a sheared suspension's viscosity within 0.2 % of the
# explicit-dt one at 1000x and 3000x, 3.3 % above it at 10^4 x; docs/forcing.md)
LARGE_DT_AUTO = 1000.0


class InstabilityError(RuntimeError):
    """The run went unstable; the message names the quantity, where and the step."""


@dataclass
class Callback:
    func: Callable[["Simulation"], None]
    every: int = 1  # steps
    name: str = ""

    def due(self, step: int) -> bool:
        return self.every > 0 and step % self.every == 0


def set_threads(threads: int | None) -> int:
    """Set numba's thread count (and the FFT worker count that follows it); return it."""
    import numba

    import numbers

    if threads is not None and (isinstance(threads, bool)
                                or not isinstance(threads, numbers.Integral) or threads < 1):
        raise ValueError(f"threads must be a whole number >= 1 (or None: all cores), got {threads!r}")
    n = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


def build_grid(scene: BaseScene) -> Grid:
    dom = scene.domain
    wv = np.zeros((3, 2, 3))
    for a, ax in enumerate("xyz"):
        b = getattr(dom.boundaries, ax)
        if isinstance(b, Walls):
            wv[a, 0], wv[a, 1] = b.low.velocity, b.high.velocity
    return Grid(dom.n, dom.lengths, dom.periodic, wv)


@dataclass
class Stopwatch:
    started: float = field(default_factory=_time.perf_counter)
    stepping: float = 0.0  # seconds spent in steps after the first (the first includes JIT load)
    counted_steps: int = 0


class Simulation:
    def __init__(self, scene: BaseScene, threads: int | None = None):
        from ibmflow.config.loader import ConfigError, cross_check

        errors = cross_check(scene)
        if errors:
            raise ConfigError(errors)
        self.scene = scene
        self.threads = set_threads(threads)
        self.grid = build_grid(scene)
        self.fluid = self.particles = self.forcing = self.dem = None
        self.history = None
        self.wall_history = None  # per-step wall stresses, for the references that ask for them
        self.gravity_now = np.array(scene.gravity, float)  # the stage's (ibmflow.stages)
        self.rho = self.nu = 0.0
        if scene.fluid is not None:
            self._build_fluid(scene)
        if scene.particles is not None:
            self._build_particles(scene)
        ref = getattr(scene, "reference", None)
        if ref is not None and self.fluid is not None and \
                getattr(REGISTRIES["reference"].get(ref.kind), "wall_history", False):
            from ibmflow.diagnostics.windowed import WallHistory

            self.wall_history = WallHistory(self.grid, scene.fluid.viscosity)
        self.time = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.callbacks: list[Callback] = []
        self.stop_reason = ""
        self.interrupted: str | None = None  # a signal's name: the run stops after this step
        self.watch = Stopwatch()
        self._steady_prev: np.ndarray | None = None
        self.steady_rate = math.inf
        self._viscous_limit = viscous_dt_limit(self.grid, self.nu) if self.fluid else math.inf
        self._velocity_scale = self._driving_velocity_scale() if self.fluid else 0.0
        out = getattr(scene, "output", None)
        self.guard = out.guard if out is not None else Guard()
        self.failure_checkpoint = None  # path where a guard failure saves the last good state
        self._last_good: dict | None = None
        self.last_cfl = 0.0
        self._start_rate: float | None = None  # sum max|u_i|/h_i of the field a step starts from
        self._held_viscous = scene.time.viscous == "explicit"  # dt: auto within that limit
        from ibmflow.stages import StageController

        self.stages = StageController(self)
        self.dt_limit = ""  # what set the last dt
        self.dt_limits: dict[str, int] = {}  # and how many steps each limit set
        if self.forcing is not None and scene.time.viscous != "explicit":
            from ibmflow.forcing.base import large_dt_refusal

            why = large_dt_refusal(scene)
            self._held_viscous = bool(why)
            if why and scene.time.dt == "auto":
                import warnings

                warnings.warn(f"time.viscous: {scene.time.viscous} with particles: dt is held to the "
                              f"explicit viscous limit ({scene.time.cfl:g} x "
                              f"{self._viscous_limit:.4g} s): {why}", stacklevel=2)

    # --- assembly: only the stages the scene needs ----------------------------------------------
    def _build_fluid(self, scene: BaseScene) -> None:
        fl = scene.fluid
        self.rho, self.nu = fl.density, fl.nu
        drv = scene.driving
        drive = Drive()
        if drv.kind == "pressure_gradient":
            drive = Drive("pressure_gradient", "xyz".index(drv.axis), drv.value / self.rho)
        elif drv.kind == "bulk_velocity":
            drive = Drive("bulk_velocity", "xyz".index(drv.axis), drv.value)
        self.fluid = FluidSolver(self.grid, self.nu, scene.time.viscous, drive, self.threads)
        init = REGISTRIES["initial"].get(scene.initial.kind)
        self.fluid.set_velocity(*init.velocity(scene.initial, self.grid, self.nu, 0.0))

    def _build_particles(self, scene: BaseScene) -> None:
        from ibmflow.config.particles import build_particles

        dom = scene.domain
        self.particles = build_particles(scene.particles, dom.lengths, dom.periodic)
        if scene.interactions:
            from ibmflow.dem import DemSolver

            self.dem = DemSolver(self.particles, list(scene.interactions), dom.lengths, dom.periodic,
                                 gravity=scene.gravity, steps_per_contact=scene.dem.steps_per_contact,
                                 fluid_density=scene.fluid.density if scene.fluid else None,
                                 wall_velocity=self.grid.wall_velocity, skin=scene.dem.skin,
                                 max_substeps=scene.dem.max_substeps)
        if self.fluid is not None:
            from ibmflow.forcing.coupling import ParticleCoupling

            cls = REGISTRIES["forcing"].get(scene.forcing.kind)
            scheme = cls(scene.forcing, self.grid, self.rho)
            self.forcing = ParticleCoupling(scheme, self.particles, self.fluid, self.rho,
                                            scene.gravity, scene.forcing.virtual_mass)
            if self.dem is not None:  # the DEM's sub-steps take the implicit drag
                self.forcing.drag_in_dem = True
                self.forcing.contact_force = self.dem.contact_force
            from ibmflow.diagnostics.windowed import ParticleHistory, group_slices

            self.history = ParticleHistory(len(self.particles), group_slices(scene.particles))

    def _advance(self, dt: float) -> None:
        """One step of every stage the scene has."""
        if self.forcing is not None:
            self.forcing.begin_step()
        if self.fluid is not None:
            self.fluid.step(dt)
        if self.forcing is not None:
            self.forcing.end_step(dt)
            if self.dem is None and self.forcing.moving:
                self.forcing.move(dt)
        if self.dem is not None:
            hf = self.forcing.motion_force if self.forcing is not None else None
            ht = self.forcing.motion_torque if self.forcing is not None else None
            if self.forcing is not None:
                v_old = self.particles.velocity.copy()
                w_old = self.particles.angular_velocity.copy()
            f = self.forcing
            large = f is not None and bool(np.any(f.drag_coefficient))
            self.dem.advance(dt, hf, ht, f.drag_coefficient if large else None,
                             f.rotation_coefficient if large else None)
            if self.forcing is not None:
                self.forcing.record_acceleration(v_old, w_old, dt)

    # --- physics helpers ---------------------------------------------------------------------
    @property
    def mean_pressure_gradient(self) -> float:
        """Mean -dp/dx along the driving axis, dynamic (Pa/m)."""
        return self.fluid.mean_pressure_gradient * self.rho

    def _driving_velocity_scale(self) -> float:
        """A velocity bound known before the flow develops (for dt: auto from rest)."""
        s = self.scene
        scales = [float(np.max(np.abs(self.grid.wall_velocity)))]
        if s.driving.kind == "bulk_velocity":
            scales.append(2.5 * abs(s.driving.value))  # u_max <= 2.1 u_bulk in a square duct
        elif s.driving.kind == "pressure_gradient":
            walls = [L for L, p in zip(self.grid.lengths, self.grid.periodic) if not p]
            if walls:  # plane Poiseuille maximum, an upper bound for any duct of that height
                scales.append(abs(s.driving.value) * min(walls) ** 2 / (8 * s.fluid.viscosity))
        return max(scales)

    def choose_dt(self) -> float:
        t = self.scene.time
        if t.dt != "auto":
            dt, why = float(t.dt), "time.dt"
        elif self.fluid is None:
            # a dry DEM run sub-steps each outer step by the contact time
            dt, why = float(t.dt_max), "time.dt_max"
        else:
            speeds = self.fluid.max_speeds()
            h = self.grid.spacing
            rate = sum(max(s, self._velocity_scale) / hi for s, hi in zip(speeds, h))
            if not math.isfinite(rate):
                self._fail("velocity", "non-finite velocity", where=self._where_nonfinite())
            if not self._held_viscous and self.forcing is not None and self.forcing.moving:
                # past the viscous limit the particles' own motion bounds dt: their surface
                # speed, and the distance their acceleration covers in a step (a sphere
                # settling from rest)
                st = self.particles
                hmin = min(h)
                surface = np.abs(st.velocity).sum(axis=1) + np.abs(st.angular_velocity).sum(axis=1) * st.radius
                rate = max(rate, float(np.max(surface, initial=0.0)) * 3.0 / hmin)
                acc = np.linalg.norm(self.forcing._accel, axis=1)
                free = st.constraint != FIXED
                g = float(np.linalg.norm(self.gravity_now))
                buoy = g * np.abs(1.0 - self.rho / st.density)
                amax = float(np.max(np.maximum(acc, buoy)[free], initial=0.0))
                if amax > 0:
                    rate = max(rate, 1.0 / math.sqrt(hmin / amax))
            dt, why = (t.cfl * RK3_IMAG_BOUND / rate, "advective CFL") if rate > 0 else \
                (math.inf, "")
            if not self._held_viscous and self.forcing is not None and \
                    LARGE_DT_AUTO * self._viscous_limit < dt:
                # particles inside the implicit solve: as far past the explicit limit as verified
                dt, why = LARGE_DT_AUTO * self._viscous_limit, "implicit marker solve limit"
            if self._held_viscous and t.cfl * self._viscous_limit < dt:
                # explicit diffusion, or a forcing that Crank–Nicolson holds to that limit
                dt, why = t.cfl * self._viscous_limit, "explicit viscous limit"
            if t.dt_max is not None and t.dt_max < dt:
                dt, why = t.dt_max, "time.dt_max"
            if not math.isfinite(dt):
                span = t.end or min((s.duration for s in self.scene.stages if s.duration),
                                    default=1.0)
                dt, why = span / 100.0, "time.end / 100 (no velocity scale)"
        ends = [(self.stages.left(), "stage end")]
        if t.end is not None:
            ends.append((t.end - self.time, "time.end"))
        left, what = min(ends)
        if math.isfinite(left):
            if left <= dt * (1 + 1e-12):
                dt, why = left, what
            elif left < 2 * dt and self.history is not None:
                # particles: two equal steps rather than a full one and a sliver, whose impulse
                # would carry the lagged terms of the step before into the windowed means
                dt, why = 0.5 * left, f"{what} (two equal last steps)"
        self.dt_limit = why
        self.dt_limits[why] = self.dt_limits.get(why, 0) + 1
        return dt

    # --- the loop ----------------------------------------------------------------------------
    def add_callback(self, func: Callable[["Simulation"], None], every: int = 1, name: str = "") -> None:
        self.callbacks.append(Callback(func, every, name or getattr(func, "__name__", "")))

    def finished(self) -> bool:
        if self.interrupted is not None:
            self.stop_reason = f"interrupted ({self.interrupted})"
            return True
        t = self.scene.time
        if self.stages.done:
            self.stop_reason = "stages"
            return True
        if t.steps is not None and self.step_count >= t.steps:
            self.stop_reason = "steps"
            return True
        if t.end is not None and self.time >= t.end * (1 - 1e-12):
            self.stop_reason = "end time"
            return True
        if t.steady_tolerance is not None and self.steady_rate < t.steady_tolerance:
            self.stop_reason = "steady"
            return True
        return False

    def step(self) -> None:
        if self._last_good is None and self.guard.keep_last_good:
            bad = [k for k, v in self._state_views().items() if isinstance(v, np.ndarray)
                   and v.dtype.kind == "f" and not np.all(np.isfinite(v))]
            if bad:  # never kept as the state to fall back to
                raise InstabilityError(f"the state at step {self.step_count} holds non-finite "
                                       f"values in {', '.join(bad)}")
            self._keep_last_good()  # the state a failure in this step falls back to
        if self._start_rate is None and self.fluid is not None:
            speeds = guard_scan(self.fluid.velocity, self.grid.spacing)[0]
            self._start_rate = sum(s / hi for s, hi in zip(speeds, self.grid.spacing))
        dt = self.choose_dt()
        t0 = _time.perf_counter()
        self._advance(dt)
        elapsed = _time.perf_counter() - t0
        if self.step_count > 0:
            self.watch.stepping += elapsed
            self.watch.counted_steps += 1
        self.dt = dt
        self.time += dt
        self.step_count += 1
        if self.history is not None:
            self.history.record(self.time, dt, self.particles, self.forcing.hydro_force,
                                self.forcing.hydro_torque)
        if self.wall_history is not None:
            self.wall_history.record(self.time, dt, self.fluid.velocity)
        self._guard()
        self.stages.after_step()

    def run(self) -> dict:
        steady_every = 10
        while not self.finished():
            check_steady = (self.scene.time.steady_tolerance is not None
                            and (self.step_count + 1) % steady_every == 0)
            if check_steady:
                self._steady_prev = np.stack([c.copy() for c in self.fluid.velocity])
            self.step()
            if check_steady:
                self._steady_update()
            for cb in self.callbacks:
                if cb.due(self.step_count):
                    cb.func(self)
        return self.summary()

    def _steady_update(self) -> None:
        cur = np.stack(self.fluid.velocity)
        scale = float(np.max(np.abs(cur)))
        change = float(np.max(np.abs(cur - self._steady_prev))) / self.dt
        walls = [L for L, p in zip(self.grid.lengths, self.grid.periodic) if not p]
        t_visc = min(walls or self.grid.lengths) ** 2 / self.nu
        self.steady_rate = change * t_visc / scale if scale > 0 else 0.0

    # --- state (checkpoints, restart, last good state) -----------------------------------------
    def _state_views(self) -> dict:
        """The state as live arrays where possible: everything a bitwise restart needs (fields,
        time-stepper state, particles, contact history, coupling, stage, step and time)."""
        d = {"step": np.int64(self.step_count), "time": np.float64(self.time),
             "dt": np.float64(self.dt), "steady_rate": np.float64(self.steady_rate),
             "last_cfl": np.float64(self.last_cfl)}
        f = self.fluid
        if f is not None:
            d.update({"fluid/u": f.u, "fluid/v": f.v, "fluid/w": f.w, "fluid/phi": f.phi,
                      "fluid/hold_u": f._hold[0], "fluid/hold_v": f._hold[1],
                      "fluid/hold_w": f._hold[2],
                      "fluid/mean_pressure_gradient": np.float64(f.mean_pressure_gradient)})
        if self.dem is not None:  # the DEM's state includes the particles
            d.update({f"dem/{k}": v for k, v in self.dem.state_dict().items()})
        elif self.particles is not None:
            d.update({f"particles/{k}": v for k, v in self.particles.state_dict().items()})
        if self.forcing is not None:
            d.update({f"forcing/{k}": v for k, v in self.forcing.state_dict().items()})
        if self.history is not None:  # append-only: the last good state keeps only its length
            d["history/rows"] = self.history.rows
        if self.wall_history is not None:
            d["history/wall_rows"] = self.wall_history.rows
        d.update(self.stages.state_dict())
        return d

    def state_dict(self) -> dict:
        """A copy of the full state (``load_state_dict`` restores it bitwise)."""
        return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in self._state_views().items()}

    def load_state_dict(self, d: dict) -> None:
        for k, v in d.items():  # a state that is already broken is no state to continue from
            if isinstance(v, np.ndarray) and v.dtype.kind == "f" and not np.all(np.isfinite(v)):
                raise ValueError(f"checkpoint {k} holds {int(np.sum(~np.isfinite(v)))} non-finite "
                                 f"values")
        parts = {k.partition("/")[0] for k in d if "/" in k} - {"history"}
        mine = {k.partition("/")[0] for k in self._state_views() if "/" in k} - {"history"}
        if parts != mine:
            raise ValueError(f"checkpoint and scene disagree: the checkpoint holds "
                             f"{', '.join(sorted(parts)) or 'no parts'}, this scene "
                             f"{', '.join(sorted(mine)) or 'no parts'}")

        def sub(name):
            return {k[len(name) + 1:]: v for k, v in d.items() if k.startswith(name + "/")}

        f = self.fluid
        if f is not None:
            for key, arr in (("fluid/u", f.u), ("fluid/v", f.v), ("fluid/w", f.w),
                             ("fluid/hold_u", f._hold[0]), ("fluid/hold_v", f._hold[1]),
                             ("fluid/hold_w", f._hold[2])):
                if np.shape(d[key]) != arr.shape:
                    raise ValueError(f"checkpoint {key} has shape {np.shape(d[key])}, this grid "
                                     f"needs {arr.shape}")
                arr[...] = d[key]
            f.phi = np.array(d["fluid/phi"], dtype=np.float64)
            f.mean_pressure_gradient = float(d["fluid/mean_pressure_gradient"])
        if self.dem is not None:
            self.dem.load_state_dict(sub("dem"))
        elif self.particles is not None:
            p = sub("particles")
            n = len(np.atleast_1d(p["radius"]))
            if n != len(self.particles):
                raise ValueError(f"checkpoint holds {n} particles, this scene {len(self.particles)}")
            for k in self.particles.ARRAYS:  # in place: the coupling holds the same arrays
                getattr(self.particles, k)[...] = p[k]
        if self.forcing is not None:
            self.forcing.load_state_dict(sub("forcing"))
        if self.history is not None and "history/rows" in d:
            self.history.load_state_dict(sub("history"))
        if self.wall_history is not None and "history/wall_rows" in d:
            self.wall_history.load_state_dict(sub("history"))
        self.step_count, self.time = int(d["step"]), float(d["time"])
        self.dt, self.steady_rate = float(d["dt"]), float(d["steady_rate"])
        self.last_cfl = float(d.get("last_cfl", 0.0))
        self.stages.load_state_dict(d)
        self._start_rate = None
        self._last_good = None

    def _keep_last_good(self) -> None:
        """Copy the state into reused buffers (one memcpy per array, no allocation).

        The RK3 stage terms (``fluid/hold_*``) are kept as zeros, not copied: the first stage
        weighs the previous step's term by zeta_1 = 0, so a restart from this state continues
        the run all the same."""
        views = self._state_views()
        kept = self._last_good
        if kept is None:
            self._last_good = kept = {}
        for k, v in views.items():
            old = kept.get(k)
            if k.startswith("history/"):
                kept[k] = len(v)  # rows are only appended: the good state is a prefix
            elif k.startswith("fluid/hold_"):
                if old is None:
                    kept[k] = np.zeros_like(v)
            elif isinstance(v, np.ndarray) and isinstance(old, np.ndarray) \
                    and old.shape == v.shape and old.dtype == v.dtype and v.ndim > 0:
                np.copyto(old, v)
            else:
                kept[k] = v.copy() if isinstance(v, np.ndarray) else v

    # --- guards ------------------------------------------------------------------------------
    def _guard(self) -> None:
        """Non-finite values, CFL above the limit, divergence above the threshold: stop now."""
        if self.particles is not None:
            for name in ("position", "velocity", "angular_velocity"):
                bad = np.argwhere(~np.isfinite(getattr(self.particles, name)))
                if bad.size:
                    self._fail(f"particle {name}", f"non-finite particle {name}",
                               where=f"particle {bad[0][0]} ({len(bad)} values)")
            self._guard_walls()
            self._guard_pairs()
        if self.fluid is None:
            if self.guard.keep_last_good:
                self._keep_last_good()
            return
        failed = getattr(self.forcing.scheme, "solve_failure", None) if self.forcing else None
        if failed is not None and failed():
            ratio = self.dt / self._viscous_limit
            self._fail("marker solve", f"{failed()} at dt = {self.dt:.4g} s, {ratio:.3g} x the "
                                       f"explicit viscous limit; lower time.dt or use dt: auto "
                                       f"(at most {LARGE_DT_AUTO:g} x that limit)")
        speeds, div, finite = guard_scan(self.fluid.velocity, self.grid.spacing)
        if not finite:
            self._fail("velocity", "non-finite velocity", where=self._where_nonfinite())
        h = self.grid.spacing
        rate = sum(s / hi for s, hi in zip(speeds, h))
        # the CFL number of the step's start field too: an implicit step at a far too large dt
        # damps the field it leaves, so the end field alone would pass it
        start = self._start_rate if self._start_rate is not None else rate
        self._start_rate = rate  # the end of this step is the start of the next
        cfl = self.dt * max(rate, start)
        limit = self.guard.cfl if self.guard.cfl is not None else RK3_IMAG_BOUND
        if cfl > limit:
            self._fail("CFL", f"advective CFL number {cfl:.3g} exceeds the limit {limit:.3f}",
                       where=self._where_fastest())
        self.last_cfl = cfl
        threshold = self.guard.divergence
        if threshold is not None:
            if threshold == "auto":
                # forcing after the projection (volume fraction, seed eq. 68) leaves the interface
                # cells non-solenoidal by design: the automatic threshold does not apply there
                post = self.forcing is not None and self.forcing.scheme.stage == "post_projection"
                threshold = None if post else 1e-6 * rate
        if threshold is not None:
            if not div <= threshold:
                self._fail("divergence", f"max |div u| {div:.3g} 1/s exceeds the threshold "
                                         f"{threshold:.3g} 1/s", where=self._where_divergence())
        if self.guard.keep_last_good:
            self._keep_last_good()

    def _guard_walls(self) -> None:
        """A sphere more than half its radius into a wall has gone through it: nothing in the
        scene keeps it out (no contact model) or the contact model is far too soft."""
        st, g = self.particles, self.grid
        for a in range(3):
            if g.periodic[a] or not len(st):
                continue
            x, r = st.position[:, a], st.radius
            depth = np.maximum(r - x, x - (g.lengths[a] - r))  # overlap with the nearer wall
            i = int(np.argmax(depth / r))
            if depth[i] > 0.5 * r[i]:
                side = "low" if x[i] < 0.5 * g.lengths[a] else "high"
                hint = self._overlap_hint("out of walls")
                self._fail("particle position",
                           f"particle {i} has gone through the {side} {'xyz'[a]} wall (overlap "
                           f"{depth[i]:.4g} m; its centre is {abs(x[i] - (0 if side == 'low' else g.lengths[a])):.4g} m "
                           f"from it, {'outside' if depth[i] > r[i] else 'inside'} the box, "
                           f"radius {r[i]:.4g} m){hint}",
                           where=f"x = ({', '.join(f'{c:.4g}' for c in st.position[i])}) m")

    def _overlap_hint(self, keeps: str) -> str:
        if not self.scene.interactions:
            return (f"; the scene has no contact model, so nothing keeps spheres {keeps}: add one "
                    f"under interactions")
        return "; the contact model is too soft for this impact"

    def _guard_pairs(self) -> None:
        """Two spheres overlapping by more than half the smaller radius have gone through each
        other: nothing repels them (no contact model) or the contact model is far too soft."""
        st, g = self.particles, self.grid
        if len(st) < 2:
            return
        from ibmflow.particles.neighbours import candidate_pairs

        pairs = candidate_pairs(st.position, st.radius, np.asarray(g.lengths, dtype=np.float64),
                                np.asarray(g.periodic, dtype=np.bool_), 0.0)
        if not len(pairs):
            return
        i, j = pairs[:, 0], pairs[:, 1]
        d = st.position[i] - st.position[j]
        for a in range(3):
            if g.periodic[a]:
                d[:, a] -= g.lengths[a] * np.floor(d[:, a] / g.lengths[a] + 0.5)
        rmin = np.minimum(st.radius[i], st.radius[j])
        overlap = st.radius[i] + st.radius[j] - np.sqrt(np.einsum("ij,ij->i", d, d))
        q = int(np.argmax(overlap / rmin))
        if overlap[q] > 0.5 * rmin[q]:
            a, b = int(i[q]), int(j[q])
            hint = self._overlap_hint("apart")
            self._fail("particle position",
                       f"particles {a} and {b} have gone through each other (overlap "
                       f"{overlap[q]:.4g} m, radii {st.radius[a]:.4g} and {st.radius[b]:.4g} m)"
                       f"{hint}",
                       where=f"x = ({', '.join(f'{c:.4g}' for c in st.position[a])}) m and "
                             f"({', '.join(f'{c:.4g}' for c in st.position[b])}) m")

    def _at(self, idx, comp: int | None = None) -> str:
        """Interior index ``idx`` of velocity component ``comp`` (None: a cell centre) and where
        it sits, in m."""
        g = self.grid
        coords = g.component_coords(comp) if comp is not None else [g.centres(a) for a in range(3)]
        i, j, k = (int(n) for n in idx)
        x = [float(coords[a][n + 1]) for a, n in enumerate((i, j, k))]
        return f"cell ({i}, {j}, {k}), x = ({x[0]:.4g}, {x[1]:.4g}, {x[2]:.4g}) m"

    def _where_fastest(self) -> str:
        g = self.grid
        best = max(range(3), key=lambda c: float(np.max(np.abs(g.interior(self.fluid.velocity[c])))))
        comp = g.interior(self.fluid.velocity[best])
        p = np.unravel_index(int(np.argmax(np.abs(comp))), comp.shape)
        return f"{'uvw'[best]} = {float(comp[p]):.3g} m/s at {self._at(p, best)}"

    def _where_divergence(self) -> str:
        g = self.grid
        out = np.empty(g.cells)
        ops.divergence(*self.fluid.velocity, *(1.0 / hi for hi in g.spacing), 1.0, out, -1)
        a = np.where(np.isfinite(out), np.abs(out), np.inf)
        return self._at(np.unravel_index(int(np.argmax(a)), a.shape))

    def _where_nonfinite(self) -> str:
        g = self.grid
        for c, comp in enumerate(self.fluid.velocity):
            bad = np.argwhere(~np.isfinite(g.interior(comp)))
            if bad.size:
                where = (f"{self._at(bad[0], c)} ({'uvw'[c]}, {len(bad)} of "
                         f"{g.interior(comp).size} cells)")
                good = self._last_good  # the pressure solve spreads a NaN: say where |u| peaked before
                if good is not None and int(good["step"]) < self.step_count:
                    peak = [float(np.max(np.abs(g.interior(good[f"fluid/{n}"])))) for n in "uvw"]
                    c0 = int(np.argmax(peak))
                    a = np.abs(g.interior(good[f"fluid/{'uvw'[c0]}"]))
                    p = np.unravel_index(int(np.argmax(a)), a.shape)
                    where += (f"; the step before, the largest speed was {'uvw'[c0]} = {a[p]:.3g} m/s "
                              f"at {self._at(p, c0)}")
                return where
        return "unknown"

    def _fail(self, quantity: str, message: str, where: str = "") -> None:
        where = f" at {where}" if where else ""
        text = f"unstable at step {self.step_count} (t = {self.time:.6g} s): {message}{where}"
        good = self._last_good
        if good is not None and "history/rows" in good:
            good = dict(good, **{"history/rows": self.history.rows[:good["history/rows"]].copy()})
        if good is not None and "history/wall_rows" in good:
            good = dict(good, **{"history/wall_rows":
                                 self.wall_history.rows[:good["history/wall_rows"]].copy()})
        if good is not None and self.failure_checkpoint is not None:
            from ibmflow.output.checkpoint import write_checkpoint

            write_checkpoint(self.failure_checkpoint, good, {"reason": text})
            text += f"; last good state (step {int(good['step'])}) saved to {self.failure_checkpoint}"
        exc = InstabilityError(text)
        exc.quantity, exc.step, exc.last_good = quantity, self.step_count, good
        raise exc

    # --- results -----------------------------------------------------------------------------
    def fields(self, names=None) -> dict:
        """Cell-centred fields and their coordinates as numpy arrays (``ibmflow.fields``)."""
        from ibmflow.fields import fields

        return fields(self, names)

    def to_xarray(self, names=None):
        """The fields as an xarray Dataset (``ibmflow.fields.to_xarray``; extra ``xarray``)."""
        from ibmflow.fields import to_xarray

        return to_xarray(self, names)

    def diagnostics(self) -> dict:
        out: dict = {}
        if self.fluid is not None:
            out.update({"max_divergence": self.fluid.max_divergence(),
                        "kinetic_energy": self.fluid.kinetic_energy(),
                        "mean_pressure_gradient": self.mean_pressure_gradient})
        if self.particles is not None:
            st = self.particles
            out["particles"] = {"count": len(st), "mean_velocity": st.velocity.mean(axis=0),
                                "mean_angular_velocity": st.angular_velocity.mean(axis=0)}
            if self.forcing is not None:
                out["particles"]["last_step"] = {"hydro_force": self.forcing.hydro_force,
                                                 "hydro_torque": self.forcing.hydro_torque}
                out["particles"]["windowed"] = self.history.statistics(self.averaging)
            if self.dem is not None:
                out["particles"]["dem_substeps"] = int(getattr(self.dem, "substeps", 0))
                out["particles"].update(self.dem.summary())  # energies, contacts, packing
        if self.stages.active:
            out["stages"] = self.stages.summary()
        ref = getattr(self.scene, "reference", None)
        if ref is not None:
            out["reference"] = {"kind": ref.kind,
                                **REGISTRIES["reference"].get(ref.kind).evaluate(ref, self)}
        return out

    @property
    def averaging(self):
        """The window of the windowed means (with stages, of the last stage)."""
        return self.stages.averaging(self.scene.averaging)

    def summary(self) -> dict:
        wall = _time.perf_counter() - self.watch.started
        n = self.watch.counted_steps
        cost = self.watch.stepping / (n * self.grid.ncells) * 1e9 if n else float("nan")
        return {
            "scene": self.scene.name,
            "steps": self.step_count,
            "time": self.time,
            "last_dt": self.dt,
            # what set dt, in steps (advective CFL, explicit viscous limit, time.dt, ...)
            "dt_limits": dict(self.dt_limits),
            "stop_reason": self.stop_reason,
            "cells": list(self.grid.cells),
            "ncells": self.grid.ncells,
            "threads": self.threads,
            "wall_time_s": wall,
            "ns_per_cell_step": cost,
            "ns_per_cell_step_note": "stepping time after the first step (which loads or compiles kernels)",
            "diagnostics": self.diagnostics(),
        }


class ProgressPrinter:
    """Progress lines: step, time and percentage done, dt, divergence, CFL, steps per second and
    ETA, all measured over this run (a restart counts from its checkpoint).

    ``every`` N: a line every N steps. ``auto``: a line every 2 s (10 s into a file or pipe),
    from 3 s into the run, so short runs stay quiet. With a steady-state stop the ETA is the
    sooner of the end time and the steady state extrapolated from the decay of the rate of
    change. A first step that takes over 2 s (kernels compiling on a first run) says so.
    """

    def __init__(self, stream=None, every: int | str = "auto"):
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every = every
        self.gap = 2.0 if self.tty else 10.0
        self._start = None  # (wall, step, time) when this run's first step ended
        self._last = -math.inf
        self._steady: list[tuple[float, float]] = []  # (wall, steady rate) samples
        self._timer = None
        self.wrote = False

    def arm(self) -> None:
        """Before the first step: a note if it takes long (kernel compilation)."""
        import threading

        def note():
            try:
                self._write("compiling kernels (the first run of this version; later runs load "
                            "them from the cache)...", newline=True)
            except (ValueError, OSError):  # the stream went away with the run
                pass

        self._timer = threading.Timer(2.0, note)
        self._timer.daemon = True
        self._timer.start()

    def _write(self, line: str, newline: bool = False) -> None:
        self.stream.write(("\r" + line + ("\n" if newline else "")) if self.tty else line + "\n")
        self.stream.flush()
        self.wrote = True

    def __call__(self, sim: "Simulation") -> None:
        now = _time.perf_counter()
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._start is None:
            self._start = (now, sim.step_count, sim.time)
            self._origin = (sim.watch.started, sim.step_count - 1, sim.time - sim.dt)
        if math.isfinite(sim.steady_rate):
            if not self._steady or self._steady[-1][1] != sim.steady_rate:
                self._steady.append((now, sim.steady_rate))
        if self.every == "auto":
            if now - self._origin[0] < 3.0 or now - self._last < self.gap:
                return
        elif sim.step_count % int(self.every):
            return
        self._last = now
        self._write(self.line(sim, now))

    def line(self, sim: "Simulation", now: float) -> str:
        t = sim.scene.time
        wall0, step0, time0 = self._origin
        elapsed = now - wall0
        frac = 0.0
        if t.steps:
            frac = (sim.step_count - step0) / max(t.steps - step0, 1)
        end = t.end
        if end is None and sim.stages.active and all(s.duration for s in sim.scene.stages):
            end = sum(s.duration for s in sim.scene.stages)  # at most, with until criteria
        if end:
            frac = max(frac, (sim.time - time0) / max(end - time0, 1e-300))
        eta = elapsed * (1 - frac) / frac if frac > 0 else math.inf
        note = ""
        tol = t.steady_tolerance
        if tol is not None and len(self._steady) >= 2:
            (w0, r0), (w1, r1) = self._steady[-2], self._steady[-1]
            if r1 < r0 and r1 > tol and w1 > w0:  # exponential decay of the rate of change
                steady = (w1 - w0) * math.log(r1 / tol) / math.log(r0 / r1) - (now - w1)
                if steady < eta:
                    eta, note = max(steady, 0.0), " (steady)"
        rate = (sim.step_count - step0) / elapsed if elapsed > 0 else 0.0
        div = f"div {sim.fluid.max_divergence():.2e}  " if sim.fluid is not None else ""
        pct = f" ({100 * frac:5.1f} %)" if frac > 0 else ""
        eta_s = f"{eta:6.1f} s{note}" if math.isfinite(eta) else "   n/a"
        stage = f"  [{sim.stages.stage.name}]" if sim.stages.active else ""
        return (f"step {sim.step_count:7d}{stage}  t {sim.time:.4e} s{pct}  dt {sim.dt:.3e} s  {div}"
                f"cfl {getattr(sim, 'last_cfl', 0):.3f}  {rate:7.1f} steps/s  ETA {eta_s}")


def progress_printer(stream=None, every: int | str = 1) -> ProgressPrinter:
    return ProgressPrinter(stream, every)


def run_scene(scene: BaseScene, threads: int | None = None, progress_every: int | None = None,
              stream=None, out_dir=None, rerun: str | None = None,
              restart=None) -> tuple[Simulation, dict]:
    """Run a scene with the outputs its ``output`` section asks for (written under ``out_dir``);
    ``rerun`` overrides the Rerun target, ``restart`` is a checkpoint to continue from."""
    from ibmflow.output.wiring import install_outputs

    sim = Simulation(scene, threads)
    every = scene.output.progress.every if progress_every is None else progress_every
    printer = None
    if every:
        printer = ProgressPrinter(stream, every)
        sim.add_callback(printer, 1, "progress")
    outputs = install_outputs(sim, scene.output, out_dir, rerun=rerun, restart=restart)
    ok = False
    if printer is not None:
        printer.arm()
    with _stop_on_signals(sim):
        try:
            summary = sim.run()
            ok = sim.interrupted is None
        finally:
            if printer is not None and printer._timer is not None:
                printer._timer.cancel()  # also when the run failed before its first step ended
            outputs.close(sim, ok)  # interrupted: the writers write out what they hold
    if sim.interrupted is not None:
        from ibmflow.output.wiring import save_interrupt_checkpoint

        summary["interrupted"] = sim.interrupted
        summary["checkpoint"] = str(save_interrupt_checkpoint(sim, out_dir))
    if printer is not None:
        printer.arm = None  # nothing after the run
        if printer._timer is not None:
            printer._timer.cancel()
        if printer.wrote and printer.tty:
            printer.stream.write("\n")
    return sim, summary


@contextmanager
def _stop_on_signals(sim: Simulation):
    """SIGINT and SIGTERM end the run after the step in progress (its state is whole); a second
    SIGINT stops it at once."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum, frame):
        name = signal.Signals(signum).name
        if sim.interrupted is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        sim.interrupted = name

    old = {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)

