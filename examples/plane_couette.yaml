# yaml-language-server: $schema=../schemas/scene.schema.json
# Plane Couette flow of water between walls 12 um apart moving at -/+ 3 mm/s along x (shear rate
# 500 1/s), from rest to steady state; compared with the exact linear profile.
name: plane_couette
description: plane Couette flow, exact linear profile
domain:
  lengths: ["3 um", "3 um", "12 um"]
  cells: [4, 4, 16]
  boundaries:
    x: periodic
    y: periodic
    z: {kind: wall, low: {velocity: ["-3 mm/s", 0, 0]}, high: {velocity: ["3 mm/s", 0, 0]}}
fluid: {density: "996 kg/m^3", viscosity: "8.5 mPa s"}
time: {end: "1 ms", dt: auto, cfl: 0.5, steady_tolerance: 1e-12}
reference: {kind: plane_couette}
