"""Running a scene's protocol (``stages``): which stage is on, its settings, when it ends.

The controller owns the stage index and where each stage started. Entering a stage sets the
wall velocities and gravity the fluid, the coupling and the DEM see (the scene's own where the
stage gives none). After every step it checks the stage's end: its duration or steps, or its
``until`` criterion once ``until.after`` has passed. ``left()`` bounds the next step, so a stage
of given duration ends on its time. Its state goes into checkpoints, so a restart resumes
mid-stage with that stage's settings.
"""

from __future__ import annotations

import numpy as np

from ibmflow.particles.state import FIXED


class StageController:
    def __init__(self, sim):
        self.sim = sim
        self.stages = list(sim.scene.stages)
        self.base_walls = sim.grid.wall_velocity.copy()
        self.base_gravity = np.array(sim.scene.gravity, float)
        self.index = 0
        self.start_time = 0.0
        self.start_step = 0
        self.done = False
        self.log: list[list[float]] = []  # per finished stage: start, end, steps, ended by until
        if self.stages:
            self._apply()

    @property
    def active(self) -> bool:
        return bool(self.stages)

    @property
    def stage(self):
        return self.stages[self.index]

    def _apply(self) -> None:
        """The stage's walls and gravity into every part that holds them."""
        sim, st = self.sim, self.stage
        walls = self.base_walls.copy()
        for ax, w in st.walls.items():
            a = "xyz".index(ax)
            for side, k in (("low", 0), ("high", 1)):
                ws = getattr(w, side)
                if ws is not None:
                    walls[a, k] = ws.velocity
        sim.grid.wall_velocity[...] = walls
        if sim.fluid is not None:  # the ghost cells hold the walls' velocity
            sim.grid.fill_velocity(sim.fluid.velocity)
        if sim.dem is not None:
            sim.dem.wall_velocity[...] = walls.reshape(6, 3)
        g = self.base_gravity if st.gravity is None else np.array(st.gravity, float)
        if sim.forcing is not None:
            sim.forcing.gravity[...] = g
        if sim.dem is not None:
            sim.dem.gravity[...] = g
        sim.gravity_now = g

    def left(self) -> float:
        """Simulated time left in a stage of given duration (inf otherwise)."""
        if not self.stages or self.done or self.stage.duration is None:
            return np.inf
        return self.start_time + self.stage.duration - self.sim.time

    def quantity(self, name: str) -> float:
        p = self.sim.particles
        if p is None or not len(p):
            return 0.0
        free = p.constraint != FIXED
        if name == "max_particle_speed":
            return float(np.max(np.linalg.norm(p.velocity[free], axis=1), initial=0.0))
        kin = 0.5 * np.sum(p.mass * np.sum(p.velocity**2, axis=1))
        rot = 0.5 * np.sum(p.inertia * np.sum(p.angular_velocity**2, axis=1))
        return float(kin + rot)

    def after_step(self) -> None:
        if not self.stages or self.done:
            return
        sim, st = self.sim, self.stage
        elapsed = sim.time - self.start_time
        steps = sim.step_count - self.start_step
        by_until = False
        over = (st.duration is not None and elapsed >= st.duration * (1 - 1e-12)) or \
            (st.steps is not None and steps >= st.steps)
        if st.until is not None and elapsed >= st.until.after * (1 - 1e-12) and \
                self.quantity(st.until.quantity) < st.until.below:
            by_until = over = True
        if not over:
            return
        self.log.append([self.start_time, sim.time, float(steps), float(by_until)])
        if self.index + 1 == len(self.stages):
            self.done = True
            return
        self.index += 1
        self.start_time, self.start_step = sim.time, sim.step_count
        self._apply()
        if sim.fluid is not None:
            sim.fluid.damp_start()

    def averaging(self, averaging):
        """The window of the windowed means: a fraction of the last stage, not of the run."""
        from ibmflow.config.scene import Averaging

        if not self.stages or averaging.start is not None:
            return averaging
        t0 = self.start_time
        return Averaging(start=t0 + (1.0 - averaging.fraction) * (self.sim.time - t0))

    def summary(self) -> list[dict]:
        out = []
        for st, (t0, t1, n, by) in zip(self.stages, self.log):
            out.append({"name": st.name, "start": t0, "end": t1, "steps": int(n),
                        "ended_by": "until" if by else ("duration" if st.duration else "steps")})
        if not self.done and self.stages:
            st = self.stage
            out.append({"name": st.name, "start": self.start_time, "end": self.sim.time,
                        "steps": self.sim.step_count - self.start_step, "ended_by": "running"})
        return out

    def state_dict(self) -> dict:
        if not self.stages:
            return {}
        log = np.array(self.log, float).reshape(-1, 4)
        return {"stage/index": np.int64(self.index), "stage/start_time": np.float64(self.start_time),
                "stage/start_step": np.int64(self.start_step), "stage/done": np.int64(self.done),
                "stage/log": log}

    def load_state_dict(self, d: dict) -> None:
        if not self.stages or "stage/index" not in d:
            return
        index = int(d["stage/index"])
        if not 0 <= index < len(self.stages):
            raise ValueError(f"checkpoint stage {index} is not one of this scene's "
                             f"{len(self.stages)} stages")
        self.index = index
        self.start_time = float(d["stage/start_time"])
        self.start_step = int(d["stage/start_step"])
        self.done = bool(int(d["stage/done"]))
        self.log = [list(map(float, row)) for row in np.asarray(d["stage/log"]).reshape(-1, 4)]
        self._apply()
