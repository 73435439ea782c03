# yaml-language-server: $schema=../schemas/scene.schema.json
# A free sphere at the centre of plane Couette flow (walls at z = 0 and 3 moving at -/+ 0.075,
# shear rate 0.05), particle Reynolds number shear a^2 / nu = 0.003, d/H = 1/6, periodic images
# 4 diameters apart, 16 cells per diameter. In the Stokes limit it rotates at omega = -shear/2
# about the vorticity axis (omega_y = +shear/2 for u = shear (z - H/2) e_x) and does not
# translate. Starts from the linear profile. Closer walls or images slow it down (d/H = 1/4 with
# images 2.5 d apart: 0.963 x shear/2 at any resolution). Vary the resolution with
# --set domain.cells=[4N,4N,6N] (N cells per diameter).
name: couette_sphere
description: free sphere rotating in plane Couette flow (omega = -shear rate / 2)
domain:
  lengths: [2.0, 2.0, 3.0]
  cells: [64, 64, 96]
  boundaries:
    z: {kind: wall, low: {velocity: [-0.075, 0, 0]}, high: {velocity: [0.075, 0, 0]}}
fluid: {density: 1.0, viscosity: 1.0}
initial: {kind: couette}
particles:
  groups:
    - kind: list
      items:
        - {position: [1.0, 1.0, 1.5], radius: 0.25, density: 1.5}
forcing: {kind: direct_forcing}
time: {end: 1.0, dt: auto, cfl: 0.9, viscous: explicit, steady_tolerance: 1e-4}
averaging: {fraction: 0.05}  # a steady run: the mean over its last 5 %
reference: {kind: couette_sphere}
