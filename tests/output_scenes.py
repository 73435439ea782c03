"""Small scenes the output tests share."""

# one fixed sphere in a periodic box, 16^3 (zick_homsy at half its resolution)
PARTICLE_SCENE = ["--set", "domain.cells=[16,16,16]", "--set", "particles.groups.0.radius=0.124",
                  "--set", "time.steps=20", "--set", "time.steady_tolerance=null"]

# dry DEM: 40 spheres settling under strong gravity onto a floor (contacts within a few steps)
DRY_SCENE = """
name: dry_bed
domain:
  lengths: ["6 um", "6 um", "6 um"]
  cells: [8, 8, 8]
  boundaries: {x: periodic, y: periodic, z: wall}
particles:
  groups:
    - {kind: random, count: 40, radius: "0.5 um", density: 2500, seed: 3}
interactions:
  - {kind: spring_dashpot, normal_stiffness: 1.0, restitution: 0.9, friction: 0.3}
gravity: [0, 0, -1e6]
time: {steps: 80, dt: 1e-7}
"""


def dry_scene(tmp_path):
    path = tmp_path / "dry.yaml"
    path.write_text(DRY_SCENE)
    return str(path)
