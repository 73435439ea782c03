# The seed's case 1 (chapter 5), d = 1.75 um: as studies/seed_lift.yaml (d = 1.25 um), with
# the channel 8 d long and 10 cells per diameter (57 across the 10 um channel: 9.98), run twice
# as long (the same d^2/nu). Seed table: z_eq/h = 0.54, 0.55, 0.59 at Re 20, 80, 320; the larger
# sphere's equilibrium lies nearer the centre.
#   ibmflow study studies/seed_lift_large.yaml --out runs/seed_lift_large
name: seed_lift_d175
scene: ../examples/duct_lift.yaml
set:
  time.end: 1.4e-5   # the same d^2/nu as d = 1.25 um at 7 us
  domain.lengths: ["14 um", "10 um", "10 um"]   # 8 d
  domain.cells: [80, 57, 57]   # 10 cells per diameter (57: 9.98)
constants:
  D_h: "10 um"
  h: "5 um"
  d: "1.75 um"
  umax_over_ubulk: 2.09626   # White's series for the square duct
vary:
  Re: [20, 80, 320]
  z_over_h: {start: 0.3, stop: 0.8, num: 6}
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
  f_L_drift: diagnostics.reference.f_L_z_drift
  Re_max: diagnostics.reference.reynolds_max
  cost: run_time_s
search:
  metric: f_L
  along: z_over_h
  bracket: [0.4, 0.8]
  tolerance: 0.005
  metric_tolerance: 0.005   # |f_L| within its windowed mean's drift (0.001-0.005)
  max_runs: 8
figures:
  - {x: z_over_h, y: f_L, lines: [Re, forcing.kind], error: f_L_std, name: lift_profile}
  - {x: Re, y: root, lines: forcing.kind, name: z_eq}
  - {x: z_over_h, y: cost, lines: forcing.kind, name: cost}
