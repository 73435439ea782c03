# yaml-language-server: $schema=../schemas/scene.schema.json
# Inertial focusing of many particles (seed ch. 5, fig. 5-4): 1.0 um polystyrene spheres
# (1.05 g/cm^3) in water through the 10 um square channel, 20 um long (periodic), at
# Re = rho u_max D_h / mu = 250 (seed eq. 5: u_max = 25.1 m/s, u_bulk = u_max / 2.09626).
# The particles start at rest at random positions; the seed's fig. 5-4 has them gather into
# tight streams at Re 250 and loose ones at Re 50 (--set driving.value=2.395
# --set initial.bulk_velocity=2.395). 5 cells per diameter (the seed's resolution is not stated;
# a coarse, affordable reading), volume fraction as in the seed, contacts with walls and each
# other by the spring-dashpot model. The positions are written to particles.h5; then
#   ibmflow focusing RUN_RE250 RUN_RE50 --figure focusing.png
# prints the spread of the cross-section positions about the focusing points over time and
# draws the histograms (docs/focusing.md). About 12 minutes on 2 cores.
name: focusing
description: inertial focusing of 1 um particles in a 10 um square channel (seed fig. 5-4)
domain:
  lengths: ["20 um", "10 um", "10 um"]
  cells: [100, 50, 50]
  boundaries: {x: periodic, y: wall, z: wall}
fluid: {density: "0.998 g/cm^3", viscosity: "1.002 mPa s"}
driving: {kind: bulk_velocity, axis: x, value: 11.975}
initial: {kind: duct, bulk_velocity: 11.975}
particles:
  flow_axis: x
  groups:
    - {kind: random, count: 40, radius: "0.5 um", density: "1.05 g/cm^3", seed: 1}
interactions:
  - {kind: spring_dashpot, normal_stiffness: "1 N/m", restitution: 0.9, friction: 0.3}
forcing: {kind: volume_fraction}
time: {end: 6.0e-5, dt: auto, cfl: 0.5, viscous: explicit}
output:
  particle_series: {every: 20}
