# The seed's case 2 (chapter 6), dispersed suspensions: 400 (phi = 0.121) and 338 (phi = 0.102)
# glass spheres of 1 um in the 12 um box, sheared at 10, 100, 500, 1000 and 2500 1/s; mu_r
# against the shear rate beside Krieger–Dougherty (phi_max 0.63, [eta] 2.5), which the seed's
# dispersed suspensions met within about 2.5 % at every rate, and the cost of each run.
# Each run rests (walls still, until the spheres are still) and then shears for a strain of
# 1, the window its second half (examples/seed_rheology.yaml). The seed's aggregates are
# studies/seed_rheology_aggregates.yaml. At the example's 120^3 (10 cells per diameter) the runs
# took 2-4 minutes each on 1 thread beside other jobs, 19 minutes at 10 1/s, where the DEM's
# sub-steps dominate (docs/forcing.md, "Over a strain of 1"); two at a time on 2 cores, the ten
# in about half an hour. 8 cells per diameter: set: {domain.cells: [96, 96, 96]}.
#   ibmflow study studies/seed_rheology.yaml --out runs/seed_rheology
name: seed_rheology_dispersed
scene: ../examples/seed_rheology.yaml
constants:
  half_height: "6 um"
  strain: 1.0
vary:
  particles.groups.0.count: [400, 338]
  shear_rate: [10, 100, 500, 1000, 2500]
derive:
  domain.boundaries.z.low.velocity.0: "-shear_rate * half_height"
  domain.boundaries.z.high.velocity.0: "shear_rate * half_height"
  stages.1.duration: "strain / shear_rate"
metrics:
  mu_r: diagnostics.reference.mu_r
  mu_r_std: diagnostics.reference.mu_r_std
  mu_r_kd: diagnostics.reference.mu_r_krieger_dougherty
  phi: diagnostics.reference.phi
  error_kd: diagnostics.reference.error
  cost: run_time_s
figures:
  - {x: shear_rate, y: mu_r, lines: particles.groups.0.count, error: mu_r_std, logx: true, name: mu_r}
  - {x: shear_rate, y: mu_r_kd, lines: particles.groups.0.count, logx: true, name: krieger_dougherty}
  - {x: shear_rate, y: cost, lines: particles.groups.0.count, logx: true, logy: true, name: cost}
