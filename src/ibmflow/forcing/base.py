"""What every immersed-boundary scheme provides, and the coupling shared by all of them.

A scheme forces the fluid inside a Runge–Kutta stage, either on the predicted velocity before the
projection (``stage = "pre_projection"``: direct forcing, ghost cell) or after it
(``"post_projection"``: the volume-fraction method, seed eq. 68). It reports the force and torque
it put into the fluid, rho_f * sum f dV and rho_f * sum r x f dV, per particle.

The hydrodynamic impulse on a particle over a stage is then
    J = rho_f [ d/dt int_Vp u dV ] dt_stage - rho_f sum f dV dt_stage
(Uhlmann 2005 eq. 19 with the fluid inside the particle integrated numerically, Kempe & Fröhlich
2012 eq. 19), or, for the volume-fraction method, J = -rho_f int_Vp f dV dt (seed eqs. 70–71).
Either form stays stable at density ratio 1, where the rigid-body approximation of the fluid inside
(Uhlmann's (rho_p - rho_f) V du/dt) would divide by zero.
"""

from __future__ import annotations

import numpy as np

from ibmflow.forcing import geometry as geo


class ForcingScheme:
    """Base of the registered schemes; subclasses set ``stage`` and implement ``apply``."""

    stage = "pre_projection"
    inside_fluid = True  # impulse includes rho_f d/dt of the fluid momentum inside the particle
    margin = 3  # box margin in cells beyond the radius
    min_density_ratio: float | None = None  # free particles below this ratio are refused

    def __init__(self, params, grid, rho_f: float):
        self.params = params
        self.grid = grid
        self.rho_f = rho_f

    def update_geometry(self, state, origin, alpha, B) -> None:
        """Called once per step after the shared boxes and volume fractions are computed."""

    def apply(self, fields, state, adt: float, groups) -> tuple[np.ndarray, np.ndarray]:
        """Force the fluid in ``fields``; return (force, torque) given to the fluid, (N, 3) each."""
        raise NotImplementedError

    @classmethod
    def check(cls, params, scene) -> list[tuple[str, str]]:
        """Scene-level checks (field path, message); the density-ratio limit is checked here."""
        errors = []
        if cls.min_density_ratio is not None and scene.particles is not None and scene.fluid:
            from ibmflow.config.particles import build_particles

            st = build_particles(scene.particles, scene.domain.lengths, scene.domain.periodic)
            free = st.constraint != 1
            if np.any(free):
                ratio = float(np.min(st.density[free]) / scene.fluid.density)
                if ratio < cls.min_density_ratio:
                    errors.append(("forcing.kind", f"{cls.kind} couples moving particles explicitly "
                                   f"and is unstable below a particle/fluid density ratio of "
                                   f"{cls.min_density_ratio:g}; this scene has {ratio:.3g}. Use "
                                   f"volume_fraction or direct_forcing, or fix the particles"))
        return errors

