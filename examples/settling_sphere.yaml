# yaml-language-server: $schema=../schemas/scene.schema.json
# A heavy sphere (density ratio 1.5) settling from rest in a closed box of 4 x 4 x 12 diameters,
# 8 cells per diameter, in units of the diameter: d = 1, rho_f = 1, nu = 0.1, g = 10. It reaches a
# terminal velocity near 1.2 (Re about 12) by t = 4; the reference reports the mean velocity over
# t = 5..7 with its spread and drift, Re and the drag coefficient. The case the time-step
# convergence of the coupling is tested on (tests/test_coupling.py): vary --set time.cfl=...
name: settling_sphere
description: a heavy sphere settling in a closed box (terminal velocity, Re about 12)
domain:
  lengths: [4.0, 4.0, 12.0]
  cells: [32, 32, 96]
  boundaries: {x: {kind: wall}, y: {kind: wall}, z: {kind: wall}}
fluid: {density: 1.0, viscosity: 0.1}
gravity: [0, 0, -10.0]
particles:
  groups:
    - kind: list
      items:
        - {position: [2.0, 2.0, 10.5], radius: 0.5, density: 1.5}
forcing: {kind: direct_forcing}
time: {end: 7.0, dt: auto, cfl: 0.5, viscous: explicit}
averaging: {start: 5.0}
reference: {kind: settling_sphere}
