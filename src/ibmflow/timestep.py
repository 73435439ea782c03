"""The time step: ``time.dt``, or the largest the scene's limits allow (``dt: auto``), and what
set it."""

from __future__ import annotations

import math
import warnings

import numpy as np

from ibmflow.fluid.galilean import D4_WAVENUMBER_MAX
from ibmflow.fluid.timestepper import RK3_IMAG_BOUND, viscous_dt_limit
from ibmflow.particles.state import FIXED

# dt: auto with particles inside an implicit viscous solve takes the advective CFL number and the
# particles' own rates, with no bound in multiples of the explicit viscous limit: sheared
# suspensions gave mu_r within 0.3 % of the 10^3 x value up to 9 x 10^5 x (CFL 0.9), at 2500
# and 100 1/s, over windows after the start-up (docs/forcing.md)


class TimeStepControl:
    def __init__(self, scene, model):
        self.scene = scene
        m = model
        self.viscous_limit = viscous_dt_limit(m.grid, m.nu) if m.fluid else math.inf
        self.velocity_scale = driving_velocity_scale(scene, m.grid) if m.fluid else 0.0
        # dt: auto within the explicit viscous limit (explicit diffusion, or a forcing that
        # an implicit viscous step holds to that limit)
        self.held_viscous = scene.time.viscous == "explicit"
        if m.coupling is not None and scene.time.viscous != "explicit":
            from ibmflow.forcing.base import large_dt_refusal

            why = large_dt_refusal(scene)
            self.held_viscous = bool(why)
            if why and scene.time.dt == "auto":
                warnings.warn(f"time.viscous: {scene.time.viscous} with particles: dt is held to "
                              f"the explicit viscous limit ({scene.time.cfl:g} x "
                              f"{self.viscous_limit:.4g} s): {why}", stacklevel=3)
        # the largest modified wavenumber (times h) of advection along each axis: 1 for the
        # central scheme, 1.37 along the lines time.advection: galilean corrects
        self.wavenumber = [D4_WAVENUMBER_MAX if a in getattr(m.fluid, "line_axes", ()) else 1.0
                           for a in range(3)]
        self.limit = ""  # what set the last dt
        self.limits: dict[str, int] = {}  # and how many steps each limit set

    def choose(self, sim) -> float:
        t = self.scene.time
        if t.dt != "auto":
            dt, why = float(t.dt), "time.dt"
        elif sim.fluid is None:
            # a dry DEM run sub-steps each outer step by the contact time
            dt, why = float(t.dt_max), "time.dt_max"
        else:
            dt, why = self._auto(sim)
        ends = [(sim.stages.left(), "stage end")]
        if t.end is not None:
            ends.append((t.end - sim.time, "time.end"))
        left, what = min(ends)
        if math.isfinite(left):
            if left <= dt * (1 + 1e-12):
                dt, why = left, what
            elif left < 2 * dt and sim.history is not None:
                # particles: two equal steps rather than a full one and a sliver, whose impulse
                # would carry the lagged terms of the step before into the windowed means
                dt, why = 0.5 * left, f"{what} (two equal last steps)"
        self.limit = why
        self.limits[why] = self.limits.get(why, 0) + 1
        return dt

    def _auto(self, sim) -> tuple[float, str]:
        t = self.scene.time
        speeds = sim.fluid.max_speeds()
        h = sim.grid.spacing
        rate = sum(max(s, self.velocity_scale) / hi * k
                   for s, hi, k in zip(speeds, h, self.wavenumber))
        if not math.isfinite(rate):
            sim.guard.fail("velocity", "non-finite velocity", where=sim.guard.where_nonfinite())
        coupling = sim.forcing
        if not self.held_viscous and coupling is not None and coupling.moving:
            # past the viscous limit the particles' own motion bounds dt: their surface speed,
            # and the distance their acceleration covers in a step (a sphere settling from rest)
            rate = max(rate, _particle_rate(sim, min(h)))
        dt, why = (t.cfl * RK3_IMAG_BOUND / rate, "advective CFL") if rate > 0 else (math.inf, "")
        if t.scheme == "euler":
            # forward-Euler advection (central) with theta >= 1/2 implicit diffusion: each Fourier
            # mode keeps |g| <= 1 when (omega dt)^2 <= 2 nu lambda dt, i.e. dt <= 2 nu / |u|^2
            # (Cauchy-Schwarz over the axes; frozen-coefficient analysis)
            speed2 = sum((max(s, self.velocity_scale) * k) ** 2
                         for s, k in zip(speeds, self.wavenumber))
            if speed2 > 0 and t.cfl * 2.0 * sim.fluid.nu / speed2 < dt:
                dt, why = t.cfl * 2.0 * sim.fluid.nu / speed2, "forward-Euler advection bound"
        if self.held_viscous and t.cfl * self.viscous_limit < dt:
            dt, why = t.cfl * self.viscous_limit, "explicit viscous limit"
        if t.dt_max is not None and t.dt_max < dt:
            dt, why = t.dt_max, "time.dt_max"
        if not math.isfinite(dt):
            span = t.end or min((s.duration for s in self.scene.stages if s.duration), default=1.0)
            dt, why = span / 100.0, "time.end / 100 (no velocity scale)"
        return dt, why


def _particle_rate(sim, hmin: float) -> float:
    st = sim.particles
    surface = np.abs(st.velocity).sum(axis=1) + np.abs(st.angular_velocity).sum(axis=1) * st.radius
    rate = float(np.max(surface, initial=0.0)) * 3.0 / hmin
    acc = np.linalg.norm(sim.forcing.last_acceleration, axis=1)
    free = st.constraint != FIXED
    g = float(np.linalg.norm(sim.gravity_now))
    buoy = g * np.abs(1.0 - sim.rho / st.density)
    amax = float(np.max(np.maximum(acc, buoy)[free], initial=0.0))
    if amax > 0:
        rate = max(rate, 1.0 / math.sqrt(hmin / amax))
    return rate


def driving_velocity_scale(scene, grid) -> float:
    """A velocity bound known before the flow develops (for dt: auto from rest)."""
    scales = [float(np.max(np.abs(grid.wall_velocity)))]
    if scene.driving.kind == "bulk_velocity":
        scales.append(2.5 * abs(scene.driving.value))  # u_max <= 2.1 u_bulk in a square duct
    elif scene.driving.kind == "pressure_gradient":
        walls = [L for L, p in zip(grid.lengths, grid.periodic) if not p]
        if walls:  # plane Poiseuille maximum, an upper bound for any duct of that height
            scales.append(abs(scene.driving.value) * min(walls) ** 2 / (8 * scene.fluid.viscosity))
    return max(scales)


def scene_speed_scale(scene, grid, particles) -> float:
    """The largest speed the scene imposes over its run: the driving's bound, the walls of
    every stage, the particles' initial surface speeds |u| + |w| r."""
    scales = [driving_velocity_scale(scene, grid)]
    walls = [getattr(scene.domain.boundaries, a) for a in "xyz"]
    walls = [w for w in walls if getattr(w, "kind", None) == "wall"]
    walls += [w for stage in scene.stages for w in stage.walls.values()]
    scales += [max(abs(float(c)) for c in side.velocity)
               for w in walls for side in (w.low, w.high) if side is not None]
    if particles is not None and len(particles):
        speed = (np.linalg.norm(particles.velocity, axis=1)
                 + np.linalg.norm(particles.angular_velocity, axis=1) * particles.radius)
        scales.append(float(speed.max()))
    return max(scales)
