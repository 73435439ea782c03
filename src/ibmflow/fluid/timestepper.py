"""Fractional-step incompressible Navier–Stokes on the MAC grid (seed eqs. 64–68).

Each step is three low-storage Runge–Kutta stages (Wray 1990; Spalart, Moser & Rogers 1991,
gamma = 8/15, 5/12, 3/4, zeta = 0, -17/60, -5/12, alpha = gamma + zeta), each followed by a pressure
projection (Chorin 1968): predictor without pressure, Poisson equation for the pressure, correction.
Diffusion is explicit inside the RK stages, or Crank–Nicolson over each stage with a direct
Helmholtz solve. ``scheme="euler"`` takes one stage instead (gamma = 1, zeta = 0): advection
forward Euler, the viscous term implicit over the whole step (the first-order IMEX Euler step of
Ascher, Ruuth & Wetton 1995), for Stokes-regime scenes stepped far past the explicit viscous
limit, where the three stages would solve the same quasi-steady problem three times.
Driving is a constant pressure gradient or a constant flow rate (the mean
pressure gradient of the last step drives the predictor; a uniform correction after each
projection restores the flow rate and updates that gradient).
Pressure and driving are kinematic (divided by the density) inside the solver.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ibmflow.fluid import galilean
from ibmflow.fluid import operators as ops
from ibmflow.fluid.poisson import (DIRICHLET_CELL, DIRICHLET_FACE, NEUMANN, PERIODIC,
                                   SpectralSolver, eigenvalues)
from ibmflow.grid import Grid

RK3_GAMMA = (8.0 / 15.0, 5.0 / 12.0, 3.0 / 4.0)
RK3_ZETA = (0.0, -17.0 / 60.0, -5.0 / 12.0)
STAGES = {"rk3": tuple(zip(RK3_GAMMA, RK3_ZETA)), "euler": ((1.0, 0.0),)}
RK3_STAGE_UNITS = (8, 2, 5)  # (gamma + zeta) of each stage in fifteenths of dt
# Stability bounds of any 3-stage third-order RK: real axis |z| <= 2.5127, imaginary |z| <= sqrt(3).
RK3_REAL_BOUND = 2.5127453266183286
RK3_IMAG_BOUND = 3.0**0.5


@dataclass(frozen=True)
class Drive:
    kind: str = "none"  # none | pressure_gradient | bulk_velocity
    axis: int = 0
    value: float = 0.0  # kinematic -dp/dx (m/s^2) or bulk velocity (m/s)


def laplacian_spectral_radius(grid: Grid) -> float:
    """Largest |eigenvalue| of the discrete Laplacian of a velocity component (<= sum 4/h^2)."""
    return sum(float(np.max(-eigenvalues(PERIODIC if per else NEUMANN, n, h)))
               for per, n, h in zip(grid.periodic, grid.cells, grid.spacing))


def viscous_dt_limit(grid: Grid, nu: float) -> float:
    """Largest stable explicit dt for diffusion with RK3: nu dt |lambda_max| <= 2.5127."""
    return RK3_REAL_BOUND / (nu * laplacian_spectral_radius(grid))


# implicit fraction theta of the viscous term per RK stage (Crank–Nicolson 1/2, backward Euler 1)
VISCOUS_THETA = {"explicit": 0.0, "crank_nicolson": 0.5, "backward_euler": 1.0}
DAMPED_STEPS = 2  # backward-Euler steps of one-stage Crank–Nicolson after a start
ADVECTION = ("central", "galilean")


class FluidSolver:
    def __init__(self, grid: Grid, nu: float, viscous: str = "explicit", drive: Drive = Drive(),
                 workers: int = 1, scheme: str = "rk3", advection: str = "central"):
        if viscous not in VISCOUS_THETA:
            raise ValueError(f"viscous must be one of {', '.join(VISCOUS_THETA)}, got {viscous!r}")
        if scheme not in STAGES or (scheme == "euler" and viscous == "explicit"):
            raise ValueError(f"scheme must be rk3, or euler with an implicit viscous term; got "
                             f"{scheme!r} with viscous {viscous!r}")
        self.stages = STAGES[scheme]  # (gamma, zeta) of each stage
        if advection not in ADVECTION:
            raise ValueError(f"advection must be one of {', '.join(ADVECTION)}, got {advection!r}")
        self.grid = grid
        self.nu = nu
        self.viscous = viscous
        self.drive = drive
        z = grid.zeros
        self.u, self.v, self.w = z(), z(), z()
        self.phi = np.zeros(grid.cells)  # kinematic pressure of the last stage, no ghosts
        self._phi_owned = True
        self._star = (z(), z(), z())
        self._hold = (z(), z(), z())
        self._rhs = np.zeros(grid.cells)
        # time.advection: galilean corrects along every periodic axis (ibmflow.fluid.galilean)
        self.line_axes = (tuple(a for a in range(3) if grid.periodic[a])
                          if advection == "galilean" else ())
        self._means = galilean.line_scratch(self.u.shape, self.line_axes)
        kinds = tuple(PERIODIC if per else NEUMANN for per in grid.periodic)
        self.poisson = SpectralSolver(kinds, grid.cells, grid.spacing, workers, line_solve=True)
        self.helmholtz: list[SpectralSolver] = []
        self.theta = VISCOUS_THETA[viscous]  # implicit fraction of the viscous term
        # one-stage Crank–Nicolson: the steps after a start or a change of the walls take theta = 1
        # (Rannacher 1984): its stiff modes alternate undamped, and an impulsive start at a step
        # far past the viscous limit overshot the wall speed 2.6-fold
        self.damps = scheme == "euler" and self.theta < 1.0
        self.damped_steps = DAMPED_STEPS if self.damps else 0
        if viscous != "explicit":
            for c in range(3):
                kc = tuple(PERIODIC if grid.periodic[a] else
                           (DIRICHLET_FACE if a == c else DIRICHLET_CELL) for a in range(3))
                self.helmholtz.append(SpectralSolver(kc, grid.cells, grid.spacing, workers,
                                                     line_solve=True))
        self.mean_pressure_gradient = drive.value if drive.kind == "pressure_gradient" else 0.0
        self.stage_cn = 0.0  # theta nu alpha dt of the stage in progress (the implicit part)
        self._incremental = False
        self._shift_sum = 0.0

    @property
    def velocity(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.u, self.v, self.w

    @property
    def predicted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stage's predicted velocity u* (ghosted), between ``predict`` and ``project``."""
        return self._star

    def set_velocity(self, u: np.ndarray, v: np.ndarray, w: np.ndarray) -> None:
        """Set the interior velocity, fill ghosts (the field is not projected)."""
        for dst, src in zip(self.velocity, (u, v, w)):
            dst[...] = src
        self.grid.fill_velocity(self.velocity)

    def step(self, dt: float) -> None:
        """One step of the bare flow (with particles, ``ibmflow.step.advance`` takes the same
        stages with the forcing between them)."""
        self.begin_step()
        for stage in range(len(self.stages)):
            adt = self.predict(stage, dt)
            self.implicit_viscous()
            self.project(adt)
        self.end_step(dt)

    def begin_step(self, incremental: bool = False) -> None:
        """``incremental``: a forcing acts on u* before the projection and sees the last pressure
        gradient (``predict``)."""
        self._incremental = incremental
        self._shift_sum = 0.0

    def predict(self, stage: int, dt: float) -> float:
        """u* of RK stage ``stage`` without the new pressure, ghosts filled; returns alpha dt."""
        g = self.grid
        dxi, dyi, dzi = (1.0 / h for h in g.spacing)
        us, vs, ws = self._star
        explicit = self.viscous == "explicit"
        gam, zet = self.stages[stage]
        adt = (gam + zet) * dt
        f = [0.0, 0.0, 0.0]
        if self.drive.kind != "none":
            # constant flow rate: the last mean pressure gradient drives the predictor, so
            # the implicit viscous term sees it and the correction below tends to zero
            f[self.drive.axis] = self.mean_pressure_gradient * adt
        # theta scheme per stage: (1 - theta) nu adt L u explicit, theta nu adt L u* implicit
        theta = 1.0 if self.damped_steps > 0 else self.theta
        self.stage_cn = 0.0 if explicit else theta * adt * self.nu
        # incremental pressure (Uhlmann 2005 eq. 9; Breugem 2012): the forcing sees the
        # predicted velocity with the last pressure gradient applied (in the same pass), so the
        # projection after it only adds the pressure increment, O(dt) smaller; without forcing
        # the projection would remove that gradient again exactly. With Crank–Nicolson the
        # gradient enters the implicit solve's right-hand side: applied after it, it would
        # leave (nu adt / 2) L grad(phi) in the steady state
        per = g.periodic
        ops.momentum_stage(self.u, self.v, self.w, *self._hold, us, vs, ws, dxi, dyi, dzi,
                           self.nu if explicit else 0.0, gam * dt, zet * dt,
                           0.0 if explicit else (1.0 - theta) * adt * self.nu,
                           f[0], f[1], f[2], self.phi, adt if self._incremental else 0.0,
                           per[0], per[1], per[2])
        if self.line_axes:
            galilean.correct(self.line_axes, g.spacing, self.velocity, self._star, self._hold,
                             gam * dt, self._means)
        g.fill_velocity(self._star)
        return adt

    def implicit_viscous(self) -> None:
        """The implicit part of the stage's viscous term, where the scene has one."""
        if self.viscous != "explicit":
            self._helmholtz(self.stage_cn)
            self.grid.fill_velocity(self._star)

    def project(self, adt: float) -> None:
        """u = u* - adt grad(phi) with D u = 0 (and the held flow rate), ghosts filled."""
        g = self.grid
        dxi, dyi, dzi = (1.0 / h for h in g.spacing)
        us, vs, ws = self._star
        per = g.periodic
        bulk = self.drive.kind == "bulk_velocity"
        comp = self.drive.axis if bulk else -1
        total = ops.divergence(us, vs, ws, dxi, dyi, dzi, 1.0 / adt, self._rhs, comp)
        dphi = self.poisson.solve(self._rhs)
        # the mean of grad(phi) along a periodic axis vanishes, so the projected flow rate is
        # that of u*: the flow-rate shift is known before projecting and fused into it
        shift = [0.0, 0.0, 0.0]
        if bulk:
            shift[comp] = self.drive.value - total / g.ncells
            self._shift_sum += shift[comp]
        ops.project(us, vs, ws, dphi, dxi, dyi, dzi, adt, per[0], per[1], per[2],
                    shift[0], shift[1], shift[2], self.u, self.v, self.w)
        if self._incremental and self._phi_owned:  # in place, no fresh 8 B per cell
            np.add(self.phi, dphi, out=self.phi)
        else:  # dphi may be the solver's buffer: phi owns its array again from the next sum
            self.phi = self.phi + dphi if self._incremental else dphi
            self._phi_owned = self._incremental
        g.fill_velocity(self.velocity)

    def damp_start(self) -> None:
        """The walls changed impulsively (a new stage): damp the next steps (``damped_steps``)."""
        if self.damps:
            self.damped_steps = DAMPED_STEPS

    def end_step(self, dt: float) -> None:
        if self.damped_steps > 0:
            self.damped_steps -= 1
        if self.drive.kind == "bulk_velocity":
            self.mean_pressure_gradient += self._shift_sum / dt

    # --- state ---------------------------------------------------------------------------------
    def state_dict(self) -> dict:
        """Live arrays: the velocity, the last pressure, the RK3 stage terms."""
        return {"u": self.u, "v": self.v, "w": self.w, "phi": self.phi,
                "hold_u": self._hold[0], "hold_v": self._hold[1], "hold_w": self._hold[2],
                "mean_pressure_gradient": np.float64(self.mean_pressure_gradient),
                "damped_steps": np.int64(self.damped_steps)}

    def load_state_dict(self, d: dict) -> None:
        for key, arr in (("u", self.u), ("v", self.v), ("w", self.w), ("hold_u", self._hold[0]),
                         ("hold_v", self._hold[1]), ("hold_w", self._hold[2])):
            if np.shape(d[key]) != arr.shape:
                raise ValueError(f"checkpoint fluid/{key} has shape {np.shape(d[key])}, this "
                                 f"grid needs {arr.shape}")
            arr[...] = d[key]
        self.phi = np.array(d["phi"], dtype=np.float64)
        self._phi_owned = True
        self.mean_pressure_gradient = float(d["mean_pressure_gradient"])
        self.damped_steps = int(d.get("damped_steps", 0))

    def _helmholtz_slice(self, c: int) -> tuple:
        kinds = self.helmholtz[c].kinds
        return tuple(slice(1, self.grid.cells[a]) if kinds[a] == DIRICHLET_FACE
                     else slice(1, self.grid.cells[a] + 1) for a in range(3))

    def project_copy(self, fields, homogeneous: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """P fields = fields - G (D G)^-1 D fields, the divergence-free part, as new ghosted
        arrays: with the walls' velocities (the step's own projection, flow-rate shift included)
        or, ``homogeneous``, with zero boundary values and, where the flow rate is held, zero
        flow rate (the response to a source)."""
        g = self.grid
        dxi, dyi, dzi = (1.0 / h for h in g.spacing)
        per = np.array(g.periodic)
        walls = np.zeros((3, 2, 3)) if homogeneous else g.wall_velocity
        out = tuple(f.copy() for f in fields)
        for c, f in enumerate(out):
            ops.fill_ghosts(f, c, per, walls)
        bulk = self.drive.kind == "bulk_velocity"
        comp = self.drive.axis if bulk else -1
        rhs = np.zeros(g.cells)
        total = ops.divergence(*out, dxi, dyi, dzi, 1.0, rhs, comp)
        dphi = self.poisson.solve(rhs)
        shift = [0.0, 0.0, 0.0]
        if bulk:  # a held flow rate: the response carries none (the mean pressure gradient)
            shift[comp] = (0.0 if homogeneous else self.drive.value) - total / g.ncells
        ops.project(*out, dphi, dxi, dyi, dzi, 1.0, per[0], per[1], per[2], *shift, *out)
        for c, f in enumerate(out):
            ops.fill_ghosts(f, c, per, walls)
        return out

    def helmholtz_inverse(self, c: int, field: np.ndarray, cn: float) -> None:
        """In place on the interior of component c's ghosted ``field``: (1 - cn L)^-1 with
        homogeneous boundary values (the response to a source, e.g. a spread force)."""
        sl = self._helmholtz_slice(c)
        field[sl] = self.helmholtz[c].solve(field[sl].copy(), 1.0, -cn)

    def _helmholtz(self, cn: float) -> None:
        """Crank–Nicolson half: solve (1 - cn L) u* = rhs for each component (direct, spectral)."""
        g = self.grid
        for c, (field, solver) in enumerate(zip(self._star, self.helmholtz)):
            sl = tuple(slice(1, g.cells[a]) if solver.kinds[a] == DIRICHLET_FACE
                       else slice(1, g.cells[a] + 1) for a in range(3))
            r = field[sl].copy()
            for a in range(3):
                if solver.kinds[a] == DIRICHLET_CELL:  # moving-wall ghost 2 u_w - u_1 enters the rhs
                    h2 = g.spacing[a] ** 2
                    lo = [slice(None)] * 3
                    hi = [slice(None)] * 3
                    lo[a], hi[a] = 0, -1
                    r[tuple(lo)] += cn * 2.0 * g.wall_velocity[a, 0, c] / h2
                    r[tuple(hi)] += cn * 2.0 * g.wall_velocity[a, 1, c] / h2
            field[sl] = solver.solve(r, 1.0, -cn)

    # --- diagnostics -------------------------------------------------------------------------
    def max_divergence(self) -> float:
        g = self.grid
        dxi, dyi, dzi = (1.0 / h for h in g.spacing)
        out = np.empty(g.cells)
        ops.divergence(self.u, self.v, self.w, dxi, dyi, dzi, 1.0, out, -1)
        return float(np.max(np.abs(out)))

    def max_speeds(self) -> tuple[float, float, float]:
        return tuple(ops.max_abs_interior(c) for c in self.velocity)  # type: ignore[return-value]

    def kinetic_energy(self) -> float:
        """0.5 * mean(|u|^2) per unit mass, faces averaged to cell centres."""
        g = self.grid
        e = 0.0
        for c, comp in enumerate(self.velocity):
            lo = [slice(1, -1)] * 3
            lo[c] = slice(0, -2)
            e += 0.5 * float(np.mean(0.5 * (g.interior(comp) ** 2 + comp[tuple(lo)] ** 2)))
        return e

    def cell_centred_velocity(self) -> np.ndarray:
        """(3, nx, ny, nz) velocity interpolated to cell centres."""
        g = self.grid
        out = np.empty((3, *g.cells))
        for c, comp in enumerate(self.velocity):
            lo = [slice(1, -1)] * 3
            lo[c] = slice(0, -2)
            out[c] = 0.5 * (g.interior(comp) + comp[tuple(lo)])
        return out
