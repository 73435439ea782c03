# yaml-language-server: $schema=../schemas/scene.schema.json
# A free sphere at the centre of plane Couette flow (walls at z = 0 and 2 moving at -/+ 0.05,
# shear rate 0.05), particle Reynolds number shear a^2 / nu = 0.003, d/H = 0.25, 16 cells per
# diameter. In the Stokes limit it rotates at omega = -shear/2 about the vorticity axis (y here:
# omega_y = +shear/2 for u = shear (z - H/2) e_x) and does not translate. Starts from the linear
# profile. Vary the resolution with --set domain.cells=[N,N,1.6N] (N = 2.5 x cells per diameter).
name: couette_sphere
description: free sphere rotating in plane Couette flow (omega = -shear rate / 2)
domain:
  lengths: [1.25, 1.25, 2.0]
  cells: [40, 40, 64]
  boundaries:
    z: {kind: wall, low: {velocity: [-0.05, 0, 0]}, high: {velocity: [0.05, 0, 0]}}
fluid: {density: 1.0, viscosity: 1.0}
initial: {kind: couette}
particles:
  groups:
    - kind: list
      items:
        - {position: [0.625, 0.625, 1.0], radius: 0.25, density: 1.5}
forcing: {kind: direct_forcing}
time: {end: 0.5, dt: auto, cfl: 0.9, viscous: explicit, steady_tolerance: 1e-4}
reference: {kind: couette_sphere}
