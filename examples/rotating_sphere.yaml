# yaml-language-server: $schema=../schemas/scene.schema.json
# A sphere held in place and rotating at a fixed rate in a simple cubic array (d/L = 0.4,
# phi = 0.0335), 16 cells per diameter, at rotational Reynolds number omega a^2 / nu = 0.04.
# Reports the torque ratio T / (8 pi mu a^3 omega) against Hofmann et al. (1999).
# Vary the resolution with --set domain.cells=N (d/L stays 0.4: N = 2.5 x cells per diameter).
name: rotating_sphere
description: torque on a sphere rotating in a simple cubic array (Hofmann et al. 1999)
domain:
  lengths: [1.0, 1.0, 1.0]
  cells: 40
fluid: {density: 1.0, viscosity: 1.0}
particles:
  groups:
    - kind: list
      items:
        - {position: [0.5, 0.5, 0.5], radius: 0.2, density: 2.0, angular_velocity: [0, 0, 1.0],
           constraint: fixed}
forcing: {kind: direct_forcing}
time: {end: 1.0, dt: auto, cfl: 0.9, viscous: explicit, steady_tolerance: 1e-4}
averaging: {fraction: 0.05}  # a steady run: the mean over its last 5 %
reference: {kind: hofmann_rotation}
