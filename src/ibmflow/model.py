"""Model assembly: the parts a scene needs, and only those (a scene without particles gets no
coupling, one without interactions no DEM)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ibmflow.config.scene import BaseScene, Walls
from ibmflow.fluid.timestepper import Drive, FluidSolver
from ibmflow.grid import Grid
from ibmflow.registry import REGISTRIES


def build_grid(scene: BaseScene) -> Grid:
    dom = scene.domain
    wv = np.zeros((3, 2, 3))
    for a, ax in enumerate("xyz"):
        b = getattr(dom.boundaries, ax)
        if isinstance(b, Walls):
            wv[a, 0], wv[a, 1] = b.low.velocity, b.high.velocity
    return Grid(dom.n, dom.lengths, dom.periodic, wv)


@dataclass
class Model:
    """The assembled parts; ``None`` for a part the scene has not."""

    grid: Grid
    fluid: FluidSolver | None = None
    particles: object | None = None  # ParticleState
    dem: object | None = None  # DemSolver
    coupling: object | None = None  # ParticleCoupling
    history: object | None = None  # per-step particle loads (ibmflow.diagnostics.windowed)
    wall_history: object | None = None  # per-step wall stresses, for references that ask
    rho: float = 0.0
    nu: float = 0.0


def assemble(scene: BaseScene, threads: int) -> Model:
    m = Model(build_grid(scene))
    if scene.fluid is not None:
        _fluid(m, scene, threads)
    if scene.particles is not None:
        _particles(m, scene)
    ref = getattr(scene, "reference", None)
    if ref is not None and m.fluid is not None and \
            getattr(REGISTRIES["reference"].get(ref.kind), "wall_history", False):
        from ibmflow.diagnostics.windowed import WallHistory

        m.wall_history = WallHistory(m.grid, scene.fluid.viscosity)
    return m


def _fluid(m: Model, scene: BaseScene, threads: int) -> None:
    fl = scene.fluid
    m.rho, m.nu = fl.density, fl.nu
    drv = scene.driving
    drive = Drive()
    if drv.kind == "pressure_gradient":
        drive = Drive("pressure_gradient", "xyz".index(drv.axis), drv.value / m.rho)
    elif drv.kind == "bulk_velocity":
        drive = Drive("bulk_velocity", "xyz".index(drv.axis), drv.value)
    m.fluid = FluidSolver(m.grid, m.nu, scene.time.viscous, drive, threads, scene.time.scheme,
                          scene.time.advection)
    init = REGISTRIES["initial"].get(scene.initial.kind)
    m.fluid.set_velocity(*init.velocity(scene.initial, m.grid, m.nu, 0.0))


def _particles(m: Model, scene: BaseScene) -> None:
    from ibmflow.config.placement import scene_particles

    dom = scene.domain
    m.particles = scene_particles(scene)
    if scene.interactions:
        from ibmflow.dem import DemSolver

        m.dem = DemSolver(m.particles, list(scene.interactions), dom.lengths, dom.periodic,
                          gravity=scene.gravity, steps_per_contact=scene.dem.steps_per_contact,
                          fluid_density=scene.fluid.density if scene.fluid else None,
                          wall_velocity=m.grid.wall_velocity, skin=scene.dem.skin,
                          max_substeps=scene.dem.max_substeps)
    if m.fluid is not None:
        from ibmflow.diagnostics.windowed import ParticleHistory, group_slices
        from ibmflow.forcing.coupling import ParticleCoupling
        from ibmflow.timestep import scene_speed_scale

        cls = REGISTRIES["forcing"].get(scene.forcing.kind)
        scheme = cls(scene.forcing, m.grid, m.rho)
        scheme.speed_scale = scene_speed_scale(scene, m.grid, m.particles)
        m.coupling = ParticleCoupling(scheme, m.particles, m.fluid, m.rho, scene.gravity,
                                      scene.forcing.virtual_mass)
        if m.dem is not None:  # the DEM's sub-steps take the implicit drag
            m.coupling.drag_in_dem = True
            m.dem.keep_mean = True
            m.coupling.contact_force = m.dem.mean_contact_force
            m.coupling.near_pairs = lambda: m.dem.pairs  # the Verlet list's
        m.history = ParticleHistory(len(m.particles), group_slices(scene.particles))
