"""One time step of a particle-laden scene, in the order it takes (docs/solver.md, README
"Architecture").

The fluid's stages (three low-storage RK3 ones, or one IMEX Euler stage; ``FluidSolver``) each
predict, solve the implicit part of the viscous term where the scene has one, and project; the
forcing scheme acts on the predicted velocity (every scheme by default) or on the projected one
(volume fraction's ``relaxation_stage: projected``, the seed's eq. 68). The impulses of the step
then give the hydrodynamic force and torque, and the particles move: by Newton–Euler in
the coupling, or by the DEM's sub-steps with their contacts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ibmflow.model import Model


def advance(m: "Model", dt: float) -> None:
    """Advance every part of the scene ``m`` holds by ``dt``."""
    fluid, coupling, dem = m.fluid, m.coupling, m.dem
    if coupling is not None:
        coupling.begin_step(dt)  # geometry at the start, or per stage at its middle
    try:
        if fluid is not None:
            _stages(fluid, coupling, dt)
        if coupling is not None:
            coupling.impulses(dt)  # hydrodynamic force and torque of the step
    finally:
        if coupling is not None:
            coupling.restore_positions()  # the stages' positions x_n + c dt u_n undone
    if dem is not None:
        dem.advance(dt, *(coupling.dem_load() if coupling is not None else (None,) * 4))
    elif coupling is not None and coupling.moving:
        coupling.move(dt)  # Newton–Euler without contacts
    if coupling is not None:
        coupling.end_motion(dt)


def _stages(fluid, coupling, dt: float) -> None:
    """The fluid's RK stages with the forcing in each."""
    before = coupling is not None and coupling.before_projection
    after = coupling is not None and not before
    fluid.begin_step(incremental=before and coupling.incremental)
    for stage in range(len(fluid.stages)):
        if coupling is not None:
            coupling.prepare_stage(fluid.velocity, stage)  # the stage's geometry
        adt = fluid.predict(stage, dt)  # advection, explicit diffusion, driving
        fluid.implicit_viscous()  # Crank–Nicolson or backward Euler only
        if before:
            coupling.force(fluid.predicted, stage, adt)
        fluid.project(adt)
        if after:
            coupling.force(fluid.velocity, stage, adt)  # seed eq. 68
    fluid.end_step(dt)
