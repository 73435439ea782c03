"""What every immersed-boundary scheme provides, and the coupling shared by all of them.

A scheme forces the fluid inside a Runge–Kutta stage, either on the predicted velocity before the
projection (``stage = "pre_projection"``: every scheme by default) or after it
(``"post_projection"``: the volume-fraction method as in seed eq. 68). It reports the force and
torque it put into the fluid, rho_f * sum f dV and rho_f * sum r x f dV, per particle.

The hydrodynamic impulse on a particle over a step is then, for every scheme,
    J = rho_f [ int_Vp(n+1) u dV - int_Vp(n) u dV ] - rho_f sum_stages sum f dV dt_stage
(Uhlmann 2005 eq. 19 with the fluid inside the particle integrated numerically, Kempe & Fröhlich
2012 eq. 19), each integral taken over the volume the forcing used in its step, so that the rate is
that of the moving particle volume. For the volume-fraction method the inside term cancels the
particle's own acceleration that its forcing (seed eqs. 70–71) puts back into the composite
fluid one step late; without it a neutrally buoyant sphere follows a uniformly accelerated fluid
at half its acceleration. The form stays stable at density ratio 1, where the rigid-body
approximation of the fluid inside (Uhlmann's (rho_p - rho_f) V du/dt) would divide by zero.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field

from ibmflow.config.base import Model

# Uhlmann (2005): explicit coupling goes unstable below about this particle/fluid density ratio
EXPLICIT_DENSITY_LIMIT = 1.2


class CouplingParams(Model):
    """Parameters every scheme shares: the coupling of the particle motion."""

    virtual_mass: Annotated[float, Field(ge=0.0, le=4.0)] = Field(
        1.0, description="virtual-mass coefficient C_V of the stabilised particle update "
                         "(Schwarz et al. 2015); free particles need rho_p/rho_f + C_V >= 1.2")
    stage_positions: Literal["midpoint", "start"] | None = Field(
        None, description="where moving particles are in each RK stage's forcing: midpoint "
                          "(at the middle of the stage, x_n + c dt u_n, a second-order "
                          "quadrature of the forcing in time) or start (at the step's start "
                          "in every stage, first order in the particle's speed across the "
                          "grid); unset: midpoint for direct forcing and volume fraction with "
                          "explicit diffusion in steps where a particle crosses more than 1e-3 "
                          "cells, start otherwise (docs/forcing.md, 'Answers converged in dt', "
                          "item 5)")
    geometry_tolerance: Annotated[float, Field(ge=0.0, le=0.01)] = Field(
        0.0, description="grid spacings a particle may move before the geometry (covered "
                         "nodes, fractions, markers or ghost nodes) is built again; 0 (default) "
                         "builds it every step. For suspensions measured by their stresses "
                         "(1e-3: mu_r within 6e-5); not for the force on a slowly translating, "
                         "turning particle, whose lateral force it moved by 8-35 % "
                         "(docs/forcing.md, 'Geometry kept between steps')")


class ForcingScheme:
    """Base of the registered schemes; subclasses set ``stage`` and implement ``apply``."""

    stage = "pre_projection"
    fluid_solver = None  # the FluidSolver, set by the coupling
    margin = 3  # box margin in cells beyond the radius
    min_density_ratio: float | None = None  # free particles below this ratio are refused
    # the stage positions an unset ``stage_positions`` takes with explicit diffusion
    default_stage_positions = "midpoint"
    reads_covered = True  # whether ``apply`` reads the covered nodes (``update_geometry``'s solid)

    def __init__(self, params, grid, rho_f: float):
        self.params = params
        self.grid = grid
        self.rho_f = rho_f
        self.speed_scale = 0.0  # the scene's largest imposed speed (set by the model)

    # the fluid solver adds the last pressure gradient to the predicted velocity before forcing
    # (Uhlmann 2005): right for schemes that force a thin shell; a scheme that overwrites whole
    # regions of the field (ghost cell) would accumulate pressure there and sets this False
    incremental_pressure = True

    def refresh_walls(self) -> None:
        """Every step, where the geometry is kept: what in it depends on the walls' speeds."""

    @classmethod
    def large_dt_refusal(cls, params) -> str:
        """Why this scheme cannot step past the explicit viscous limit with Crank–Nicolson
        ('' when it can: its forces are part of the implicit viscous solve)."""
        return (f"{params.kind} forces the fluid outside the implicit viscous solve, so past "
                f"the explicit viscous limit its no-slip condition fades (a fixed sphere's drag "
                f"falls many times too low)")

    def set_fluid(self, nu: float) -> None:
        """Called once with the fluid's kinematic viscosity, before the first step."""
        self.nu = nu

    def update_geometry(self, state, origin, solid, B) -> None:
        """Called once per step after the shared boxes and the covered nodes (``solid``, an
        ``ibmflow.forcing.solid.SolidRuns``) are computed."""

    def before_stage(self, fields) -> None:
        """Called before each RK stage predicts, with the velocity at the stage's start."""

    def begin_stage(self, stage: int, adt: float) -> None:
        """Called before ``apply`` in each RK stage (0, 1, 2) with its alpha * dt."""

    def state_dict(self) -> dict:
        """Arrays a bitwise restart needs (a solver's warm start); none by default."""
        return {}

    def load_state_dict(self, d: dict) -> None:
        pass

    def apply(self, fields, state, adt: float, groups) -> tuple[np.ndarray, np.ndarray]:
        """Force the fluid in ``fields``; return (force, torque) given to the fluid, (N, 3) each."""
        raise NotImplementedError

    @classmethod
    def check(cls, params, scene) -> list[tuple[str, str]]:
        """Scene-level checks (field path, message); the density-ratio limit is checked here."""
        errors = []
        if scene.particles is None or not scene.fluid:
            return errors
        from ibmflow.config.placement import scene_particles

        st = scene_particles(scene)
        from ibmflow.particles.state import FREE, LATERAL_FIXED

        free = np.isin(st.constraint, (FREE, LATERAL_FIXED))  # moved by the hydrodynamic force
        if not np.any(free):
            return errors
        ratio = float(np.min(st.density[free]) / scene.fluid.density)
        cv = params.virtual_mass
        if cls.min_density_ratio is not None and ratio < cls.min_density_ratio:
            errors.append(("forcing.kind", f"{cls.kind} is unstable for moving particles below a "
                           f"particle/fluid density ratio of {cls.min_density_ratio:g}; this scene "
                           f"has {ratio:.3g}"))
        elif ratio + cv < EXPLICIT_DENSITY_LIMIT:
            errors.append(("forcing.virtual_mass", f"the particle update is explicit and unstable "
                           f"when density ratio + virtual_mass < {EXPLICIT_DENSITY_LIMIT:g} (Uhlmann "
                           f"2005); this scene has {ratio:.3g} + {cv:g}; raise virtual_mass to at "
                           f"least {EXPLICIT_DENSITY_LIMIT - ratio:.3g}"))
        return errors



def large_dt_refusal(scene) -> str:
    """Why a particle scene with Crank–Nicolson is held to the explicit viscous limit ('' when
    it is not: a scheme whose forces enter the implicit solve; the DEM then sub-steps contacts
    with the drag linearised about the step's start)."""
    from ibmflow.registry import REGISTRIES

    forcing = getattr(scene, "forcing", None)
    if forcing is None or getattr(scene, "particles", None) is None:
        return ""
    return REGISTRIES["forcing"].get(forcing.kind).large_dt_refusal(forcing)
