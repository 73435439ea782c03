"""The run loop (Oceananigans' ``run!``): choose dt, take the step, call each callback whose
schedule is due.

The parts of a run each live in their own module: assembly (``ibmflow.model``), the step's stages
(``ibmflow.step``), dt (``ibmflow.timestep``), the guard (``ibmflow.guard``), the state
(``ibmflow.state``); output, progress and the guard hang off the loop as callbacks.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ibmflow.config.scene import BaseScene
from ibmflow.guard import InstabilityError, StabilityGuard
from ibmflow.model import assemble
from ibmflow.registry import REGISTRIES
from ibmflow.state import load_state, state_views
from ibmflow.step import advance
from ibmflow.timestep import TimeStepControl

__all__ = ["Simulation", "InstabilityError", "Callback", "set_threads"]


@dataclass
class Callback:
    func: Callable[["Simulation"], None]
    every: int = 1  # steps
    name: str = ""

    def due(self, step: int) -> bool:
        return self.every > 0 and step % self.every == 0


def set_threads(threads: int | None) -> int:
    """Set numba's thread count (and the FFT worker count that follows it); return it."""
    import numbers

    import numba

    if threads is not None and (isinstance(threads, bool)
                                or not isinstance(threads, numbers.Integral) or threads < 1):
        raise ValueError(f"threads must be a whole number >= 1 (or None: all cores), got {threads!r}")
    n = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    n = max(1, min(n, numba.config.NUMBA_NUM_THREADS))
    numba.set_num_threads(n)
    return n


@dataclass
class Stopwatch:
    started: float = field(default_factory=_time.perf_counter)
    stepping: float = 0.0  # seconds spent in steps after the first (the first includes JIT load)
    counted_steps: int = 0


class Simulation:
    def __init__(self, scene: BaseScene, threads: int | None = None):
        from ibmflow.config.checks import cross_check
        from ibmflow.config.loader import ConfigError

        errors = cross_check(scene)
        if errors:
            raise ConfigError(errors)
        self.scene = scene
        self.threads = set_threads(threads)
        self.model = m = assemble(scene, self.threads)
        self.gravity_now = np.array(scene.gravity, float)  # the stage's (ibmflow.stages)
        self.time = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.callbacks: list[Callback] = []
        self.stop_reason = ""
        self.interrupted: str | None = None  # a signal's name: the run stops after this step
        self.run_id = ""
        self.watch = Stopwatch()
        self._steady_prev: np.ndarray | None = None
        self.steady_rate = math.inf
        self.last_cfl = 0.0
        out = getattr(scene, "output", None)
        self.guard = StabilityGuard(self, out.guard if out is not None else None)
        self.timestep = TimeStepControl(scene, m)
        from ibmflow.stages import StageController

        self.stages = StageController(self)

    # the assembled parts (``ibmflow.model.Model``), None where the scene has not the part
    grid = property(lambda self: self.model.grid)
    fluid = property(lambda self: self.model.fluid)
    particles = property(lambda self: self.model.particles)
    dem = property(lambda self: self.model.dem)
    forcing = property(lambda self: self.model.coupling)
    history = property(lambda self: self.model.history)
    wall_history = property(lambda self: self.model.wall_history)
    rho = property(lambda self: self.model.rho)
    nu = property(lambda self: self.model.nu)

    @property
    def viscous_limit(self) -> float:
        """The explicit viscous limit on dt (s)."""
        return self.timestep.viscous_limit

    @property
    def dt_limit(self) -> str:
        """What set the last dt."""
        return self.timestep.limit

    @property
    def mean_pressure_gradient(self) -> float:
        """Mean -dp/dx along the driving axis, dynamic (Pa/m)."""
        return self.fluid.mean_pressure_gradient * self.rho

    def choose_dt(self) -> float:
        return self.timestep.choose(self)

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

    def advance(self, dt: float) -> None:
        """One step of every part the scene has (``ibmflow.step.advance``)."""
        advance(self.model, dt)

    def step(self) -> None:
        self.guard.before_step(self)
        if self.wall_history is not None:
            self.wall_history.begin(self)  # the energy the budget starts from
        dt = self.choose_dt()
        t0 = _time.perf_counter()
        self.advance(dt)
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
            self.wall_history.record(self.time, dt, self)
        self.guard(self)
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

    # --- state (checkpoints, restart) ----------------------------------------------------------
    def state_dict(self) -> dict:
        """A copy of the full state (``load_state_dict`` restores it bitwise)."""
        return {k: v.copy() if isinstance(v, np.ndarray) else v for k, v in state_views(self).items()}

    def load_state_dict(self, d: dict) -> None:
        load_state(self, d)
        self.guard.reset()

    def restore(self, checkpoint) -> None:
        """Continue from a checkpoint file (its state and its run id)."""
        from ibmflow.output.checkpoint import read_checkpoint

        state, meta = read_checkpoint(checkpoint)
        self.load_state_dict(state)
        self.run_id = str(meta.get("run_id", "")) or self.run_id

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
            "dt_limits": dict(self.timestep.limits),
            "stop_reason": self.stop_reason,
            "cells": list(self.grid.cells),
            "ncells": self.grid.ncells,
            "threads": self.threads,
            "wall_time_s": wall,
            "ns_per_cell_step": cost,
            "ns_per_cell_step_note": "stepping time after the first step (which loads or compiles kernels)",
            "diagnostics": self.diagnostics(),
            **self._solve_summary(),
        }

    def _solve_summary(self) -> dict:
        """The implicit marker solve's iterations and worst residual over the run (this
        process's steps), where the scene has one."""
        stats = getattr(getattr(self.forcing, "scheme", None), "solve_stats", None)
        if not stats or not stats[0]:
            return {}
        n, total, most, worst = stats
        return {"marker_solve": {"stages": n, "iterations_mean": total / n,
                                 "iterations_max": most, "residual_max": worst}}
