"""Schedules for output callbacks: every N steps, or every T seconds of simulated time.

A time-interval schedule is due at the first step whose end crosses a multiple of T, computed
from (time - dt, time] alone, so it needs no state and a restarted run fires at the same steps.
"""

from __future__ import annotations

import math
from typing import Callable


class Scheduled:
    """Call ``func(sim)`` when the schedule of ``section`` (a ``config.output.Scheduled``) is due."""

    def __init__(self, section, func: Callable, name: str = ""):
        self.steps = section.steps
        self.interval = section.interval
        self.func = func
        self.__name__ = name or getattr(func, "__name__", "output")

    def due(self, sim) -> bool:
        if self.steps is not None:
            return sim.step_count % self.steps == 0
        T = self.interval
        return _period(sim.time, T) > _period(sim.time - sim.dt, T)

    def __call__(self, sim) -> None:
        if self.due(sim):
            self.func(sim)


def _period(t: float, T: float) -> int:
    # a tolerance of 1e-9 periods, so t = 3 T that summed to 2.9999999999 T counts as the third
    return math.floor(t / T + 1e-9)
