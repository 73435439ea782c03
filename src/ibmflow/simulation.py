"""The run loop: assemble the stages a scene needs, step, run scheduled callbacks.

``Simulation.run()`` is a plain loop (Oceananigans' ``run!``): choose dt, advance every stage, then
call each callback whose schedule is due. Output, progress and guards hang off it as callbacks.
"""

from __future__ import annotations

import math
import sys
import time as _time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ibmflow.config.scene import BaseScene, Walls
from ibmflow.fluid import operators as ops
from ibmflow.fluid.timestepper import (RK3_IMAG_BOUND, Drive, FluidSolver,
                                       viscous_dt_limit)
from ibmflow.grid import Grid
from ibmflow.registry import REGISTRIES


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
        self.time = 0.0
        self.step_count = 0
        self.dt = 0.0
        self.callbacks: list[Callback] = []
        self.stop_reason = ""
        self.watch = Stopwatch()
        self._steady_prev: np.ndarray | None = None
        self.steady_rate = math.inf
        self._viscous_limit = viscous_dt_limit(self.grid, self.nu)
        self._velocity_scale = self._driving_velocity_scale()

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
            dt = float(t.dt)
        else:
            speeds = self.fluid.max_speeds()
            h = self.grid.spacing
            rate = sum(max(s, self._velocity_scale) / hi for s, hi in zip(speeds, h))
            if not math.isfinite(rate):
                self._fail("velocity", "non-finite velocity", where=self._where_nonfinite())
            dt = t.cfl * RK3_IMAG_BOUND / rate if rate > 0 else math.inf
            if t.viscous == "explicit":
                dt = min(dt, t.cfl * self._viscous_limit)
            if t.dt_max is not None:
                dt = min(dt, t.dt_max)
            if not math.isfinite(dt):
                dt = (t.end or 1.0) / 100.0
        if t.end is not None and self.time + dt > t.end * (1 - 1e-12):
            dt = t.end - self.time
        return dt

    # --- the loop ----------------------------------------------------------------------------
    def add_callback(self, func: Callable[["Simulation"], None], every: int = 1, name: str = "") -> None:
        self.callbacks.append(Callback(func, every, name or getattr(func, "__name__", "")))

    def finished(self) -> bool:
        t = self.scene.time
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
        dt = self.choose_dt()
        t0 = _time.perf_counter()
        self.fluid.step(dt)
        elapsed = _time.perf_counter() - t0
        if self.step_count > 0:
            self.watch.stepping += elapsed
            self.watch.counted_steps += 1
        self.dt = dt
        self.time += dt
        self.step_count += 1
        self._guard()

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

    # --- guards ------------------------------------------------------------------------------
    def _guard(self) -> None:
        speeds = self.fluid.max_speeds()
        if not all(math.isfinite(s) for s in speeds):
            self._fail("velocity", "non-finite velocity", where=self._where_nonfinite())
        cfl = self.dt * sum(s / h for s, h in zip(speeds, self.grid.spacing))
        if cfl > RK3_IMAG_BOUND:
            self._fail("CFL", f"advective CFL number {cfl:.3g} exceeds the RK3 bound "
                              f"{RK3_IMAG_BOUND:.3f}")
        self.last_cfl = cfl

    def _where_nonfinite(self) -> str:
        for name, comp in zip("uvw", self.fluid.velocity):
            bad = np.argwhere(~np.isfinite(self.grid.interior(comp)))
            if bad.size:
                i, j, k = bad[0]
                return f"{name} at cell ({i}, {j}, {k})"
        return "unknown"

    def _fail(self, quantity: str, message: str, where: str = "") -> None:
        where = f" at {where}" if where else ""
        raise InstabilityError(f"unstable: {message}{where}, step {self.step_count}, "
                               f"t = {self.time:.6g} s ({quantity})")

    # --- results -----------------------------------------------------------------------------
    def diagnostics(self) -> dict:
        out = {"max_divergence": self.fluid.max_divergence(),
               "kinetic_energy": self.fluid.kinetic_energy(),
               "mean_pressure_gradient": self.mean_pressure_gradient}
        ref = getattr(self.scene, "reference", None)
        if ref is not None:
            out["reference"] = {"kind": ref.kind,
                                **REGISTRIES["reference"].get(ref.kind).evaluate(ref, self)}
        return out

    def summary(self) -> dict:
        wall = _time.perf_counter() - self.watch.started
        n = self.watch.counted_steps
        cost = self.watch.stepping / (n * self.grid.ncells) * 1e9 if n else float("nan")
        return {
            "scene": self.scene.name,
            "steps": self.step_count,
            "time": self.time,
            "last_dt": self.dt,
            "stop_reason": self.stop_reason,
            "cells": list(self.grid.cells),
            "ncells": self.grid.ncells,
            "threads": self.threads,
            "wall_time_s": wall,
            "ns_per_cell_step": cost,
            "ns_per_cell_step_note": "stepping time after the first step (which loads or compiles kernels)",
            "diagnostics": self.diagnostics(),
        }


def progress_printer(stream=None) -> Callable[[Simulation], None]:
    """Progress line: step, time, dt, max divergence, CFL, ETA."""
    stream = stream or sys.stderr
    tty = stream.isatty()

    def show(sim: Simulation) -> None:
        t = sim.scene.time
        elapsed = _time.perf_counter() - sim.watch.started
        frac = 0.0
        if t.steps:
            frac = sim.step_count / t.steps
        if t.end:
            frac = max(frac, sim.time / t.end)
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        line = (f"step {sim.step_count:7d}  t {sim.time:.4e} s  dt {sim.dt:.3e} s  "
                f"div {sim.fluid.max_divergence():.2e}  cfl {getattr(sim, 'last_cfl', 0):.3f}  "
                f"ETA {eta:6.1f} s")
        stream.write(("\r" + line) if tty else (line + "\n"))
        stream.flush()

    return show


def run_scene(scene: BaseScene, threads: int | None = None, progress_every: int | None = None,
              stream=None) -> tuple[Simulation, dict]:
    sim = Simulation(scene, threads)
    every = scene.output.progress.every if progress_every is None else progress_every
    if every:
        sim.add_callback(progress_printer(stream), every, "progress")
    summary = sim.run()
    if every and (stream or sys.stderr).isatty():
        (stream or sys.stderr).write("\n")
    return sim, summary

