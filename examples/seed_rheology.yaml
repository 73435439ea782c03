# yaml-language-server: $schema=../schemas/scene.schema.json
# The seed's case 2 (chapter 6), the dispersed suspension: 400 glass spheres of d = 1 um
# (2.5 g/cm^3; table 6-2's a is the diameter, phi = 0.121) at random in the 12 um box, walls at
# -+u_wall along x (gamma = u_wall / (H/2) = 2500 1/s here), the seed's fluid (0.996 g/cm^3,
# 8.5 mPa s), spring-dashpot (k_n = 1 N/m, e = 0.9, friction 0.3) and van der Waals (A = 0.1 zJ,
# h0 = 0.4 nm), 10 cells per diameter. Direct forcing inside the Crank–Nicolson solve steps far
# past the explicit viscous limit, one implicit stage per step (scheme: euler; dt: auto, the
# advective CFL; docs/forcing.md), the DEM sub-steps the contacts. Backward Euler, not
# Crank–Nicolson: with the step varying, Crank–Nicolson's alternating modes grew at the walls
# (docs/forcing.md); backward Euler damps them, at about 1 % in mu_r at CFL 0.5. Two stages: rest with the walls still (5 us, or until the spheres are still),
# then shear for a strain of 0.5 (the window: the second half). Reports mu_r = <tau_wall> /
# (mu gamma) with its spread, Krieger–Dougherty at phi and the energy budget. The marker solve
# takes one sphere's dense preconditioner for all (viscous_preconditioner: reference) to a
# relative residual of 1e-2: mu_r within 0.2-0.5 % of the 1e-3 solve, 2-4 times cheaper
# (docs/forcing.md, "The seed's dispersed case in minutes"). Cost on 2 cores: at 120^3 about
# 1 s per step of 3.4 us, a strain of 2 at 2500 1/s in 4 minutes; at 5 cells per diameter,
# --set 'domain.cells=[60,60,60]', about a minute for the whole run:
#   ibmflow run examples/seed_rheology.yaml --set 'domain.cells=[60,60,60]'
# studies/seed_rheology.yaml sweeps shear rate and suspension.
name: seed_rheology
description: the seed's dispersed suspension (400 glass spheres, phi 0.121) sheared at 2500 1/s
domain:
  lengths: ["12 um", "12 um", "12 um"]
  cells: [120, 120, 120]
  boundaries:
    z: {kind: wall, low: {velocity: ["-15 mm/s", 0, 0]}, high: {velocity: ["15 mm/s", 0, 0]}}
fluid: {density: "0.996 g/cm^3", viscosity: "8.5 mPa s"}
initial: {kind: rest}
particles:
  groups:
    - {kind: random, count: 400, radius: "0.5 um", density: "2.5 g/cm^3", seed: 0}
interactions:
  - {kind: spring_dashpot, normal_stiffness: "1 N/m", restitution: 0.9, friction: 0.3}
  - {kind: van_der_waals, hamaker: 1.0e-22, cutoff: "0.4 nm", outer_range: "20 nm"}
# at 10 1/s an outer step of about 1 ms holds 4e5 contact sub-steps (2.5 ns each) at 96^3
dem: {max_substeps: 1000000}
# markers retracted 0.4 h, not the default 0.35 h: the observable is the spheres' stresslet, and at
# 10 cells per diameter 0.4 h cuts its error from 6.8 % to 4.0 % of mu_r - 1 (docs/forcing.md,
# "Marker retraction")
forcing: {kind: direct_forcing, solver: cg, retraction: 0.4, viscous_preconditioner: reference,
          viscous_tolerance: 1.0e-2}
time: {dt: auto, cfl: 0.9, viscous: backward_euler, scheme: euler}
stages:
  - name: rest  # 5 us: the figures of docs/forcing.md were measured so (longer rests run too)
    duration: "5 us"
    until: {quantity: max_particle_speed, below: 1.0e-6, after: "1 us"}
    walls: {z: {low: {velocity: [0, 0, 0]}, high: {velocity: [0, 0, 0]}}}
  - name: shear
    duration: "0.2 ms"   # a strain of 0.5 at 2500 1/s
averaging: {fraction: 0.5}
reference: {kind: shear_rheology}
output:
  progress: {every: 10}
