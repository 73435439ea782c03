# yaml-language-server: $schema=../schemas/scene.schema.json
# Decaying 2-D Taylor-Green vortex in the xy plane of a periodic box; compared with the exact
# solution exp(-2 nu k^2 t) (Taylor & Green 1937).
name: taylor_green
description: 2-D Taylor-Green vortex, exact decay
domain:
  lengths: [6.283185307179586, 6.283185307179586, 0.19634954084936207]
  cells: [64, 64, 2]
fluid: {density: 1.0, viscosity: 0.1}
initial: {kind: taylor_green, amplitude: 1.0, plane: xy}
time: {end: 1.0, dt: auto, cfl: 0.5}
reference: {kind: taylor_green}
