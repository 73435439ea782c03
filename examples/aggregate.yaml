# yaml-language-server: $schema=../schemas/scene.schema.json
# The seed's dense aggregate (ch. 6, table 6-3: outer diameter 8.66 um, 400 glass spheres of
# 1 um) cut from a dry packing and left to rest with adhesion at the centre of the seed's 12 um
# box, no fluid. Two steps, from the repository root (docs/interactions.md, "Aggregates"):
#   1. a packing wide and deep enough (about 1 min on 2 cores; the default dry_packing box,
#      8 um wide, holds aggregates up to 8 um):
#      ibmflow run examples/dry_packing.yaml --set particles.groups.0.count=1400 \
#        --set 'domain.lengths=[10 um, 10 um, 45 um]' \
#        --set 'particles.groups.0.region.upper=[10 um, 10 um, 45 um]' \
#        --set 'time.end=0.4 ms' --set 'output.checkpoint={}'
#   2. ibmflow run examples/aggregate.yaml  (reads runs/dry_packing: its newest checkpoint)
# From that packing (seed 1) the cut holds 397 spheres, solid fraction 0.611; the hollow one,
# --set particles.groups.0.inner_diameter="4.58 um", 338 (the seed's 400 and 338).
# `ibmflow validate` refuses an outer diameter the packing cannot hold, with the numbers.
name: aggregate
description: a dense aggregate cut from a dry packing, resting with adhesion (no fluid)
domain:
  lengths: ["12 um", "12 um", "12 um"]
  cells: [2, 2, 2]  # no fluid: the grid only carries the box
  boundaries: {x: periodic, y: periodic, z: wall}
time:
  end: "50 us"
  dt: "0.2 us"
particles:
  groups:
    - kind: aggregate
      packing: examples/dry_packing.yaml  # its output: runs/dry_packing
      outer_diameter: "8.66 um"
      density: "2500 kg/m^3"
      rotation: random
      seed: 1
interactions:
  - {kind: spring_dashpot, normal_stiffness: "1 N/m", restitution: 0.9, friction: 0.3}
  - {kind: van_der_waals, hamaker: 1.0e-22, cutoff: "0.4 nm", outer_range: "20 nm"}
dem:
  steps_per_contact: 32
output:
  progress: {every: 50}
