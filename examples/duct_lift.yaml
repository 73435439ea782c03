# yaml-language-server: $schema=../schemas/scene.schema.json
# The seed's lift measurement (chapter 5): a neutrally buoyant-ish sphere (density ratio 1.05,
# polystyrene in water) held at a lateral position in laminar square-duct flow, free to move along
# the flow and to rotate, Re = u_b D / nu = 20, d/D = 0.2, 10 cells per diameter. Reports the
# lateral (lift) force and the lift coefficient f_L = F_L D^2 / (rho u_max^2 d^4) once steady.
name: duct_lift
description: lift on a sphere at a fixed lateral position in square-duct flow (seed ch. 5)
domain:
  lengths: [1.0, 1.0, 1.0]
  cells: 50
  boundaries: {x: periodic, y: wall, z: wall}
fluid: {density: 1.0, viscosity: 0.05}
driving: {kind: bulk_velocity, axis: x, value: 1.0}
initial: {kind: duct, bulk_velocity: 1.0}
particles:
  flow_axis: x
  groups:
    - kind: list
      items:
        - {position: [0.5, 0.5, 0.3], radius: 0.1, density: 1.05, velocity: [1.0, 0, 0],
           constraint: lateral_fixed}
forcing: {kind: direct_forcing}
time: {end: 4.0, dt: auto, cfl: 0.9, viscous: explicit, steady_tolerance: 1e-4}
reference: {kind: duct_lift}
