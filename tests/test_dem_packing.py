"""Packing figures of a DEM state: slab volumes, coordination number, packing fraction."""

import math

import numpy as np
import pytest

from ibmflow.dem import DemSolver
from ibmflow.dem.packing import packing_summary, slab_volume
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.particles import ParticleState

R = 0.5e-6
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9)


def lattice(n, a, z0=None):
    idx = np.array(list(np.ndindex(*n)), float)
    pos = (idx + 0.5) * a
    if z0 is not None:
        pos[:, 2] = z0 + idx[:, 2] * a
    k = len(pos)
    return ParticleState(pos, np.zeros((k, 3)), np.zeros((k, 3)), np.full(k, R), np.full(k, 2500.0),
                         np.zeros(k, np.int64))


def test_slab_volume_exact():
    c, r = np.array([0.0, 0.0, 0.3]), np.array([1.0, 2.0, 1.0])
    whole = 4 / 3 * math.pi * r**3
    assert slab_volume(c, r, -5.0, 5.0) == pytest.approx(whole, rel=1e-14)
    assert slab_volume(np.zeros(1), np.ones(1), 0.0, 5.0)[0] == pytest.approx(2 / 3 * math.pi, rel=1e-14)
    # cap of height 0.5 on a unit sphere: pi h^2 (3 r - h) / 3
    cap = slab_volume(np.zeros(1), np.ones(1), 0.5, 2.0)[0]
    assert cap == pytest.approx(math.pi * 0.25 * 2.5 / 3, rel=1e-14)
    assert slab_volume(np.zeros(1), np.ones(1), 2.0, 3.0)[0] == 0.0


def test_simple_cubic_periodic_lattice():
    a = 2 * R * 0.999  # slightly overlapping: every sphere touches its six neighbours
    s = lattice((4, 4, 4), a)
    dem = DemSolver(s, [CONTACT], [4 * a] * 3, [True] * 3)
    out = packing_summary(dem)
    assert out["contacts"] == 3 * 64 and out["coordination_number"] == 6.0
    assert out["wall_contacts"] == 0
    assert out["packing_fraction"] == pytest.approx(math.pi / 6 / 0.999**3, rel=1e-12)
    assert out["kinetic_energy"] == 0.0


def test_bed_on_a_floor_bulk_slab():
    # eight touching simple-cubic layers on the floor: H = 2 <z> = 8 d; the slab [d, 7 d] holds
    # six whole layers, phi = pi/6
    d = 2 * R
    s = lattice((3, 3, 8), d, z0=R)
    dem = DemSolver(s, [CONTACT], [3 * d, 3 * d, 20 * d], [True, True, False], gravity=(0, 0, -9.81))
    out = packing_summary(dem)
    assert out["bed_height"] == pytest.approx(8 * d, rel=1e-12)
    assert out["packing_fraction"] == pytest.approx(math.pi / 6, rel=1e-12)
    assert out["mean_position"][2] == pytest.approx(4 * d, rel=1e-12)
