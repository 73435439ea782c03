# yaml-language-server: $schema=../schemas/scene.schema.json
# The seed's lift measurement (chapter 5): a polystyrene sphere (d = 1.25 um, 1.05 g/cm^3) in
# water, held at a lateral position in laminar flow through the 10 um square channel of fig. 5-4,
# free to move along the flow and to rotate. Re = rho u_max D_h / mu = 20 (seed eq. 5: u_max, not
# u_bulk; u_bulk = u_max / 2.09626), d/D_h = 0.125, 10 cells per diameter, periodic length 10 um
# (8 diameters: at 4 the images shift z_eq/h by +0.04). The sphere sits on the line from the
# channel axis to the middle of the top wall,
# at z/h = 0.5 (h the half height); it starts at the undisturbed local velocity and half the local
# vorticity. Reports the lift F_L and f_L = F_L D_h^2 / (rho u_max^2 d^4) (seed eq. 3) as means
# over the second half of the run (averaging.fraction) with their spread and drift.
# time.advection: galilean takes the advection by the flow's line means to fourth order, which
# removes the error linear in the sphere's speed across the grid (docs/forcing.md).
# Move the sphere with --set particles.groups.0.items.0.position=[5e-6,5e-6,Z]; about 3.5 min on
# 2 cores. benchmarks/seed_lift_profile.py runs the profile and finds z_eq.
name: duct_lift
description: lift on a sphere at a fixed lateral position in square-duct flow (seed ch. 5, Re 20)
domain:
  lengths: ["10 um", "10 um", "10 um"]
  cells: [80, 80, 80]
  boundaries:  # the walls' velocities: zero in the lab; -U in a frame moving with the sphere
    x: periodic
    y: {kind: wall, low: {velocity: [0, 0, 0]}, high: {velocity: [0, 0, 0]}}
    z: {kind: wall, low: {velocity: [0, 0, 0]}, high: {velocity: [0, 0, 0]}}
fluid: {density: "0.998 g/cm^3", viscosity: "1.002 mPa s"}
driving: {kind: bulk_velocity, axis: x, value: 0.957904}
initial: {kind: duct, bulk_velocity: 0.957904}
particles:
  flow_axis: x
  groups:
    - kind: list
      items:
        - {position: ["5 um", "5 um", "7.5 um"], radius: "0.625 um", density: "1.05 g/cm^3",
           velocity: [1.5627, 0, 0], angular_velocity: [0, -185845, 0],
           constraint: lateral_fixed}
forcing: {kind: direct_forcing}
time: {end: 7.0e-6, dt: auto, cfl: 0.9, viscous: explicit, advection: galilean}
averaging: {fraction: 0.5}
reference: {kind: duct_lift}
