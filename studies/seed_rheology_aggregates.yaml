# The seed's case 2 (chapter 6), aggregates: a dense and a hollow aggregate of outer diameter
# 8.66 um (hollow inside 4.58 um) cut from a dry packing of the glass spheres, resting in the
# fluid with adhesion until still, then sheared at 10, 100, 500, 1000 and 2500 1/s for a strain
# of 0.5 or 2.4 ms, whichever is longer (the seed's dense aggregate broke 0.9 ms after the start
# of shear at 2500 1/s and its viscosity is a mean over 1.0 ms after that: a strain of 6 there),
# the window the last 40 %. The seed: both rotate rigidly at 10 1/s with the viscosity of
# Krieger–Dougherty for one solid sphere of 8.66 um; at 2500 1/s they break up and mu_r falls by
# 20 % (dense) and 26 % (hollow). At 5 cells per diameter (set domain.cells: [60, 60, 60]) the
# runs at 2500 1/s take about 18 minutes on 2 cores, those at 10 1/s 12-15 minutes per strain of
# 0.25 (docs/forcing.md). It needs the
# packing first (docs/interactions.md, "Aggregates"):
#   ibmflow run examples/dry_packing.yaml --set particles.groups.0.count=1400 \
#     --set 'domain.lengths=[10 um, 10 um, 45 um]' \
#     --set 'particles.groups.0.region.upper=[10 um, 10 um, 45 um]' \
#     --set 'time.end=0.4 ms' --set 'output.checkpoint={}'
#   ibmflow study studies/seed_rheology_aggregates.yaml --out runs/seed_rheology_aggregates
name: seed_rheology_aggregates
scene: ../examples/seed_rheology.yaml
set:
  particles.groups.0: {kind: aggregate, packing: examples/dry_packing.yaml,
                       outer_diameter: "8.66 um", density: "2.5 g/cm^3", rotation: random, seed: 1}
  averaging.fraction: 0.4
  # touching spheres as one rigid body of the marker solve (docs/forcing.md, "Touching
  # particles as one body"): without it the contacts' self-stress is carried by the fluid
  forcing.contact_bodies: 0.01
  # only the 3-core of the touching pairs and the spheres it holds are rigid (docs/forcing.md,
  # "Which touching particles are rigid"): the spring-dashpot has no rolling resistance
  forcing.body_core: 3
  # markers within 1.5 h of another body's surface out of the marker solve: spheres that come
  # loose separate at the resolved scale instead of being held by the kernel nodes they share
  # (docs/forcing.md, "Near contact")
  forcing.contact_zone: 1.5
  # a resting or slowly turning aggregate's solve plateaus for tens of iterations (docs/forcing.md,
  # "The aggregates at 10 cells per diameter")
  forcing.viscous_stall: 40
  forcing.viscous_max_iterations: 200
constants:
  half_height: "6 um"
  strain: 0.5
  shear_time: "2.4 ms"
vary:
  particles.groups.0.inner_diameter: [null, "4.58 um"]   # null: dense
  shear_rate: [10, 100, 500, 1000, 2500]
derive:
  domain.boundaries.z.low.velocity.0: "-shear_rate * half_height"
  domain.boundaries.z.high.velocity.0: "shear_rate * half_height"
  stages.1.duration: "max(strain / shear_rate, shear_time)"
metrics:
  mu_r: diagnostics.reference.mu_r
  mu_r_std: diagnostics.reference.mu_r_std
  mu_r_drift: diagnostics.reference.mu_r_drift
  coordination: diagnostics.particles.coordination_number
  phi: diagnostics.reference.phi
  mu_r_kd_envelope: diagnostics.reference.mu_r_krieger_dougherty_envelope
  cost: run_time_s
figures:
  - {x: shear_rate, y: mu_r, lines: particles.groups.0.inner_diameter, error: mu_r_std, logx: true, name: mu_r}
