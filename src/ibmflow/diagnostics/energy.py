"""The energy budget of a wall-driven flow with particles: the work of the walls against the
viscous dissipation, the contacts' dissipation and the change of kinetic energy.

Discrete identity (summation by parts of the 7-point Laplacian with the ghost rules of
``ibmflow.grid``), exact on the grid for any velocity field:

    mu sum_nodes u . L_h u dV = -D_h + P_h

- D_h = mu dV sum_c sum_a sum_faces ((u_k+1 - u_k) / h_a)^2, the viscous dissipation, with at a
  wall the half cell between the wall and the first node of a tangential component counted as
  2 ((u_1 - u_w) / h_a)^2 (the reflected ghost u_g = 2 u_w - u_1);
- P_h = sum_walls A sum_c (u_w,high tau_high - u_w,low tau_low), the power of the walls, tau the
  wall stress mu 2 (u_1 - u_w) / h that ``WallHistory`` records.

Advection (Orlandi's energy-conserving form) and the projection do no work on a
divergence-free field, so over a run P_h - D_h is the rate of change of the fluid's kinetic
energy plus the work of the immersed-boundary forcing, which in turn is the work of the
hydrodynamic loads on the particles. The budget of a window is therefore

    W_walls + W_contact_walls = D_visc + D_contacts + dE_kin + residual

with W_walls = sum P_h dt, D_visc = sum D_h dt (the rates of the state at which the step's
viscous term exchanges its energy, ``step_theta``: for Crank–Nicolson the mean of the step's
start and end, whose dissipation is not the mean of theirs), W_contact_walls the work the moving walls do through their contacts with spheres,
D_contacts that minus the contacts' work on the spheres (dissipation in the dashpots plus the
change of the interaction potential), dE_kin the change of the fluid's kinetic energy (the
composite fluid, particle interiors included) and of the particles' (translation and rotation).
The residual is what the coupling and the time discretisation lose or make. Gravity's work is
not counted.
"""

from __future__ import annotations

import numpy as np

# columns after the wall stresses in WallHistory's rows
COLUMNS = ("wall_power", "dissipation", "contact_work", "contact_wall_work", "fluid_energy",
           "particle_energy", "energy_change", "max_overlap")


def _along(f: np.ndarray, a: int, index) -> np.ndarray:
    """f at ``index`` (a slice or index array) along axis a, interior nodes (1..n) across."""
    sl = [slice(1, -1)] * 3
    sl[a] = index
    return f[tuple(sl)]


def dissipation(velocity, grid, mu: float) -> float:
    """D_h, the discrete viscous dissipation rate (W), of the module's identity."""
    total = 0.0
    for c, f in enumerate(velocity):
        for a in range(3):
            n, h = grid.cells[a], grid.spacing[a]
            if grid.periodic[a]:  # pairs (k, k+1), k = 1..n, with u_n+1 = u_1
                d = np.diff(_along(f, a, np.r_[1:n + 1, 1]), axis=a)
                s = float(np.sum(d * d))
            elif c == a:  # wall-normal: nodes 0..n on the faces, zero on the walls
                d = np.diff(_along(f, a, slice(0, n + 1)), axis=a)
                s = float(np.sum(d * d))
            else:  # tangential: nodes 1..n, and the half cells at the walls
                d = np.diff(_along(f, a, slice(1, n + 1)), axis=a)
                lo = _along(f, a, 1) - grid.wall_velocity[a, 0, c]
                hi = _along(f, a, n) - grid.wall_velocity[a, 1, c]
                s = float(np.sum(d * d)) + 2.0 * float(np.sum(lo * lo) + np.sum(hi * hi))
            total += s / (h * h)
    return mu * grid.cell_volume * total


def wall_area(grid, a: int) -> float:
    """Area of one wall normal to axis a."""
    return float(np.prod([grid.lengths[b] for b in range(3) if b != a]))


def wall_power(stresses: np.ndarray, axes, grid) -> float:
    """P_h from WallHistory's stresses (6 per wall axis: low c0..c2, high c0..c2)."""
    p = 0.0
    for k, a in enumerate(axes):
        area = wall_area(grid, a)
        low, high = stresses[6 * k:6 * k + 3], stresses[6 * k + 3:6 * k + 6]
        p += area * float(high @ grid.wall_velocity[a, 1] - low @ grid.wall_velocity[a, 0])
    return p


def particle_energy(state) -> float:
    """Kinetic energy of the particles' translation and rotation, J."""
    if state is None or not len(state):
        return 0.0
    return 0.5 * float(np.sum(state.mass * np.sum(state.velocity ** 2, axis=1))
                       + np.sum(state.inertia * np.sum(state.angular_velocity ** 2, axis=1)))


def energies(sim) -> tuple[float, float]:
    """(fluid, particle) kinetic energy, J."""
    g = sim.grid
    fluid = sim.rho * float(np.prod(g.lengths)) * sim.fluid.kinetic_energy()
    return fluid, particle_energy(sim.particles)


def step_theta(fluid) -> float:
    """Where in the step the viscous term exchanges its energy, as a fraction of the step: for
    one theta stage u_n+1 - u_n = dt nu L((1 - theta) u_n + theta u_n+1), so the exchange is
    exactly that of the state (1 - theta) u_n + theta u_n+1; for the RK3 stages the same sum
    over the stages, sum_k a_k (t_k-1 + theta a_k) with a_k the stage's fraction (1/2 for
    Crank–Nicolson), and 1/2 with explicit diffusion (the trapezoidal rule)."""
    theta = 1.0 if fluid.damped_steps > 0 else fluid.theta
    if len(fluid.stages) == 1:
        return theta
    if theta == 0.0:
        return 0.5
    t = out = 0.0
    for gamma, zeta in fluid.stages:
        a = gamma + zeta
        out += a * (t + theta * a)
        t += a
    return out


def step_columns(sim, stresses: np.ndarray, velocity, axes, previous: float) -> np.ndarray:
    """The COLUMNS of one step's row: wall power and dissipation of ``velocity`` (the state
    ``step_theta`` names, with its wall ``stresses``), the contacts' work, the kinetic energies
    at the step's end and their change from ``previous``."""
    from ibmflow.dem.packing import max_overlap

    dem = sim.dem
    work = dem.step_work if dem is not None else {"contacts": 0.0, "walls": 0.0}
    ef, ep = energies(sim)
    return np.array([wall_power(stresses, axes, sim.grid),
                     dissipation(velocity, sim.grid, sim.scene.fluid.viscosity),
                     work["contacts"], work["walls"], ef, ep, ef + ep - previous,
                     max_overlap(dem) if dem is not None else 0.0])


def budget(cols: np.ndarray, dt: np.ndarray) -> dict:
    """The window's budget (module docstring) from its rows' COLUMNS."""
    c = {name: cols[:, k] for k, name in enumerate(COLUMNS)}
    walls = float(np.sum(c["wall_power"] * dt))
    visc = float(np.sum(c["dissipation"] * dt))
    wc, wwc = float(np.sum(c["contact_work"])), float(np.sum(c["contact_wall_work"]))
    de = float(np.sum(c["energy_change"]))
    supplied = walls + wwc
    residual = supplied - (visc + (wwc - wc) + de)
    return {"wall_work": walls, "contact_wall_work": wwc, "viscous_dissipation": visc,
            "contact_dissipation": wwc - wc, "kinetic_energy_change": de, "residual": residual,
            "residual_relative": residual / supplied if supplied else float("nan"),
            "max_overlap_over_radius": float(np.max(c["max_overlap"]))}
