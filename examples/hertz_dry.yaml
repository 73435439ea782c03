# yaml-language-server: $schema=../schemas/scene.schema.json
# Dry DEM with the example plugin (pip install -e plugins/ibmflow-hertz): four 1 um glass-density
# spheres fall 1 um onto the floor wall under a strong gravity and come to rest on a Hertz
# contact. At rest 4/3 E* sqrt(R) delta^(3/2) = m g, so the centres settle at z = R - delta,
# delta = (3 m g / (4 E* sqrt(R)))^(2/3) with E* = E / (2 (1 - nu^2)) = 0.860 nm here.
name: hertz_dry
description: spheres settling onto a wall on the hertz_mindlin plugin contact (no fluid)
domain:
  lengths: ["4 um", "4 um", "4 um"]
  cells: [2, 2, 2]
  boundaries: {x: periodic, y: periodic, z: wall}
gravity: [0, 0, -1.0e4]
time:
  end: "0.4 ms"
  dt: "4 us"
particles:
  groups:
    - kind: lattice
      n: [2, 2, 1]
      radius: "0.5 um"
      density: "2500 kg/m^3"
      region: {lower: ["0 um", "0 um", "1 um"], upper: ["4 um", "4 um", "2 um"]}
interactions:
  - kind: hertz_mindlin
    youngs_modulus: 1.0e6  # Pa
    poisson_ratio: 0.3
    restitution: 0.5
    friction: 0.3
    impact_velocity: "0.2 m/s"
dem:
  steps_per_contact: 32
output:
  progress: {every: 0}
