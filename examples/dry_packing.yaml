# yaml-language-server: $schema=../schemas/scene.schema.json
# Dry DEM, no fluid: 500 glass spheres of 1 um diameter (the seed's particles: rho = 2.5 g/cm^3,
# k_n = 1 N/m, e = 0.9, mu = 0.3, A = 0.1 zJ, h0 = 0.4 nm) placed at random in the upper part of
# a periodic 8 x 8 um column fall onto the floor wall and settle into a random packing, the way
# the seed builds its aggregates. Gravity is raised to 5000 m/s^2 so that the fall takes 0.3 ms
# (about 10^5 DEM sub-steps of t_c / 32, t_c = pi sqrt(m*/k_n) = 80 ns). Impacts at ~0.4 m/s carry
# far more energy than the adhesion well A R*/(6 h0) = 1e-20 J, so spheres do not stick on first
# touch: the bed packs at about 0.60 with about 5 contacts per sphere, held together at rest by
# the adhesion. The summary reports packing fraction, coordination number and kinetic energy.
name: dry_packing
description: spheres falling under gravity into a random packing (spring_dashpot + van_der_waals)
domain:
  lengths: ["8 um", "8 um", "30 um"]
  cells: [2, 2, 4]  # no fluid: the grid only carries the box
  boundaries: {x: periodic, y: periodic, z: wall}
gravity: [0, 0, -5000]
time:
  end: "0.3 ms"
  dt: "2 us"  # outer step: progress and guards; the DEM sub-steps it by the contact time
particles:
  groups:
    - kind: random
      count: 500
      radius: "0.5 um"
      density: "2500 kg/m^3"
      seed: 1
      region: {lower: ["0 um", "0 um", "6 um"], upper: ["8 um", "8 um", "30 um"]}
interactions:
  - {kind: spring_dashpot, normal_stiffness: "1 N/m", restitution: 0.9, friction: 0.3}
  - {kind: van_der_waals, hamaker: 1.0e-22, cutoff: "0.4 nm", outer_range: "20 nm"}
dem:
  steps_per_contact: 32
output:
  progress: {every: 25}
