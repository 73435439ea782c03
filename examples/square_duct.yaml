# yaml-language-server: $schema=../schemas/scene.schema.json
# Laminar water flow in a 10 um square microchannel, periodic along the flow (x), run to steady
# state and compared with White's series solution: u_max/u_bulk = 2.09626, f Re = 56.908.
name: square_duct
description: fully developed laminar flow in a square duct (White, Viscous Fluid Flow, 3-48)
domain:
  lengths: ["1.25 um", "10 um", "10 um"]
  cells: [4, 32, 32]
  boundaries: {x: periodic, y: wall, z: wall}
fluid:
  density: "998 kg/m^3"
  viscosity: "1.002 mPa s"
driving: {kind: bulk_velocity, axis: x, value: "0.05 m/s"}
time:
  end: "2 ms"
  dt: auto
  cfl: 0.5
  viscous: explicit
  steady_tolerance: 1e-9
reference: {kind: square_duct}
output:
  progress: {every: 500}
