"""The particles section: groups, validation naming the field, placement errors."""

import numpy as np
import pytest
import yaml
from pydantic import ValidationError

from ibmflow.config.particles import ParticlesConfig
from ibmflow.config.placement import build_particles
from ibmflow.particles.state import FIXED, LATERAL_FIXED

BOX = [10e-6, 10e-6, 10e-6]


def test_list_lattice_random_from_yaml():
    text = """
    flow_axis: y
    groups:
      - kind: list
        items:
          - {position: [1 um, 1 um, 1 um], radius: 0.5 um, density: 2.5 g/cm^3,
             velocity: [1e-3, 0, 0], constraint: fixed}
          - {position: [3 um, 1 um, 1 um], radius: 5e-7, density: 2500, constraint: lateral_fixed}
      - {kind: lattice, n: [2, 2, 2], radius: 0.5 um, density: 1050,
         region: {lower: [5 um, 5 um, 5 um], upper: [9 um, 9 um, 9 um]}}
      - {kind: random, count: 30, radius: 0.4 um, density: 1050, seed: 7}
    """
    cfg = ParticlesConfig.model_validate(yaml.safe_load(text))
    s = build_particles(cfg, BOX, (True, True, False))
    assert len(s) == 2 + 8 + 30
    assert s.flow_axis == 1
    assert s.constraint[0] == FIXED and s.constraint[1] == LATERAL_FIXED
    assert s.density[0] == pytest.approx(2500.0) and s.velocity[0, 0] == 1e-3
    assert np.allclose(sorted(set(s.position[2:10, 0])), [6e-6, 8e-6])
    # mass and moment of inertia of a sphere: 4/3 pi r^3 rho, 2/5 m r^2
    assert s.mass[0] == pytest.approx(4 / 3 * np.pi * 0.5e-6**3 * 2500, rel=1e-14)
    assert s.inertia[0] == pytest.approx(0.4 * s.mass[0] * 0.5e-6**2, rel=1e-14)
    # random spheres avoid everything placed before them and stay off the walls
    assert np.all(s.position[:, 2] >= s.radius) and np.all(s.position[:, 2] <= 10e-6 - s.radius)
    again = build_particles(cfg, BOX, (True, True, False))
    assert np.array_equal(again.position, s.position)  # seeded


@pytest.mark.parametrize("group, field", [
    ({"kind": "list", "items": [{"position": [0, 0, 0], "radius": -1e-6, "density": 1}]}, "radius"),
    ({"kind": "list", "items": [{"position": [0, 0, 0], "radius": 1e-6, "density": 0}]}, "density"),
    ({"kind": "lattice", "n": [0, 1, 1], "radius": 1e-6, "density": 1}, "n"),
    ({"kind": "random", "count": 3, "radius": 1e-6, "density": 1, "colour": "red"}, "colour"),
    ({"kind": "list", "items": [{"position": [0, 0, 0], "radius": 1e-6, "density": 1,
                                 "constraint": "glued"}]}, "constraint"),
    ({"kind": "hexagonal", "radius": 1e-6, "density": 1}, "kind"),
])
def test_bad_input_names_the_field(group, field):
    with pytest.raises(ValidationError, match=field):
        ParticlesConfig(groups=[group])


def test_random_cannot_place_says_why():
    cfg = ParticlesConfig(groups=[{"kind": "random", "count": 3000, "radius": 0.5e-6,
                                   "density": 1000, "max_attempts": 200}])
    with pytest.raises(ValueError, match=r"groups\[0\]: placed only \d+ of 3000"):
        build_particles(cfg, BOX)


def test_overlap_and_outside_box_errors():
    two = {"kind": "list", "items": [{"position": [2e-6, 2e-6, 2e-6], "radius": 1e-6, "density": 1},
                                     {"position": [3e-6, 2e-6, 2e-6], "radius": 1e-6, "density": 1}]}
    with pytest.raises(ValueError, match=r"items\[0\] and .*items\[1\] overlap"):
        build_particles(ParticlesConfig(groups=[two]), BOX)
    out = {"kind": "list", "items": [{"position": [2e-6, 2e-6, 0.5e-6], "radius": 1e-6, "density": 1}]}
    with pytest.raises(ValueError, match="sticks out of the box along z"):
        build_particles(ParticlesConfig(groups=[out]), BOX)
    build_particles(ParticlesConfig(groups=[out]), BOX, (True, True, True))  # periodic: fine
    dense = {"kind": "lattice", "n": [6, 1, 1], "radius": 1e-6, "density": 1}
    with pytest.raises(ValueError, match="lattice spacing along x"):
        build_particles(ParticlesConfig(groups=[dense]), BOX)
