# The seed's case 1 (chapter 5), d = 1.25 um: the lift profile F_L(z/h) of a polystyrene sphere
# (1.05 g/cm^3) in water in the 10 um square channel of fig. 5-4, on the line from the channel
# axis to the middle of the top wall, at Re = rho u_max D_h / mu = 20, 80 and 320 (seed eq. 5:
# u_max, not u_bulk), 10 cells per diameter, for each immersed-boundary scheme, and the
# equilibrium z_eq/h where the lift vanishes (seed table: 0.58, 0.65, 0.65).
# The sphere is held at its lateral position, free along the flow and in rotation, and starts
# at the parabola's local velocity u_max (1 - (z/h)^2) and half the vorticity; the mean is over
# the second half of the run. Periodic length 8 d (10 um). 54 grid runs and 9 searches, about
# 200 s each on 2 cores: run it on a cluster (--scheduler) or with --jobs on a big machine.
#   ibmflow study studies/seed_lift.yaml --out runs/seed_lift
# studies/seed_lift_large.yaml is the same for d = 1.75 um; seed_lift_coarse.yaml a coarse
# variant (5 cells per diameter, Re 20) for a few minutes.
name: seed_lift_d125
scene: ../examples/duct_lift.yaml
set:
  time.end: 7.0e-6
constants:
  D_h: "10 um"
  h: "5 um"
  d: "1.25 um"
  umax_over_ubulk: 2.09626   # White's series for the square duct
vary:
  Re: [20, 80, 320]
  z_over_h: {start: 0.3, stop: 0.8, num: 6}
  forcing.kind: [volume_fraction, direct_forcing, ghost_cell]
derive:
  u_max: "Re * fluid.viscosity / (fluid.density * D_h)"
  # the grid's speed along the flow (docs/forcing.md, "Lift in a frame moving with the
  # sphere"): the four walls slide at -frame_u and the bulk velocity is shifted alike. 0 is the
  # lab frame; "u_max * (1 - z_over_h^2)" keeps the sphere nearly still on the grid, with the
  # bias of the sphere's one place in its cell, large for volume fraction and ghost cell at 5
  # cells per diameter. The example's time.advection: galilean removes the lab frame's
  # second-order advection error linear in the sphere's speed across the grid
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
