# A coarse variant of studies/seed_lift.yaml for a few minutes on 2 cores (part of the slow
# tests): d = 1.25 um at Re 20, 5 cells per diameter (40^3), the three schemes, the lift at
# z/h = 0.3, 0.55 and 0.8 and the zero crossing between 0.4 and 0.8.
#   ibmflow study studies/seed_lift_coarse.yaml --out runs/seed_lift_coarse --jobs 2
name: seed_lift_coarse
scene: ../examples/duct_lift.yaml
set:
  time.end: 7.0e-6
  domain.cells: [40, 40, 40]
constants:
  D_h: "10 um"
  h: "5 um"
  d: "1.25 um"
  umax_over_ubulk: 2.09626
vary:
  Re: [20]
  z_over_h: [0.3, 0.55, 0.8]
  forcing.kind: [volume_fraction, direct_forcing, ghost_cell]
derive:
  u_max: "Re * fluid.viscosity / (fluid.density * D_h)"
  # the grid's speed along the flow, 0 the lab frame (studies/seed_lift.yaml says more)
  frame_u: "0"
  driving.value: "u_max / umax_over_ubulk - frame_u"
  initial.bulk_velocity: "driving.value"
  domain.boundaries.y.low.velocity.0: "-frame_u"
  domain.boundaries.y.high.velocity.0: "-frame_u"
  domain.boundaries.z.low.velocity.0: "-frame_u"
  domain.boundaries.z.high.velocity.0: "-frame_u"
  particles.groups.0.items.0.radius: "d / 2"
  particles.groups.0.items.0.position.2: "h * (1 + z_over_h)"
  particles.groups.0.items.0.velocity.0: "u_max * (1 - z_over_h^2) - frame_u"
  particles.groups.0.items.0.angular_velocity.1: "-u_max * z_over_h / h"
metrics:
  f_L: diagnostics.reference.f_L_z
  f_L_std: diagnostics.reference.f_L_z_std
  cost: run_time_s
search:
  metric: f_L
  along: z_over_h
  bracket: [0.4, 0.8]
  tolerance: 0.02
  metric_tolerance: 0.02   # |f_L| within its noise at 5 cells per diameter
  max_runs: 8
figures:
  - {x: z_over_h, y: f_L, lines: forcing.kind, error: f_L_std, name: lift_profile}
