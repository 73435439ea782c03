"""Progress lines of a running simulation (a callback)."""

from __future__ import annotations

import math
import sys
import time as _time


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
