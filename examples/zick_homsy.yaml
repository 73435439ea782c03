# yaml-language-server: $schema=../schemas/scene.schema.json
# Stokes flow through a simple cubic array of fixed spheres, solid fraction 0.064 (d/L = 0.4963),
# 16 cells per diameter. Reports K = F / (6 pi mu a U) against Zick & Homsy (1982) / Sangani &
# Acrivos (1982): K = 2.810. Vary the resolution with --set domain.cells=[n,n,n] and
# particles.groups.0.radius (keep d/L).
name: zick_homsy
description: Stokes drag on a simple cubic array of spheres (Zick & Homsy 1982)
domain:
  lengths: [1.0, 1.0, 1.0]
  cells: [32, 32, 32]
fluid: {density: 1.0, viscosity: 1.0}
driving: {kind: bulk_velocity, axis: x, value: 0.01}
particles:
  groups:
    - {kind: lattice, n: [1, 1, 1], radius: 0.24815, density: 2.0, constraint: fixed}
forcing: {kind: direct_forcing}
time: {end: 1.0, dt: auto, cfl: 0.9, viscous: explicit, steady_tolerance: 1e-5}
averaging: {fraction: 0.05}  # a steady run: the mean over its last 5 %
reference: {kind: zick_homsy}
