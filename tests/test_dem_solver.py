"""DemSolver: sub-step count, exact free fall, constraints, buoyancy, restart, dry settling."""

import math

import numpy as np
import pytest

from ibmflow.config.particles import ParticlesConfig
from ibmflow.config.placement import build_particles
from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.particles import ParticleState

R, RHO = 0.5e-6, 2500.0
M = 4 / 3 * math.pi * R**3 * RHO
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9, friction=0.3)


def one(pos=(2e-6, 2e-6, 2e-6), vel=(0, 0, 0), constraint=0):
    return ParticleState(np.array([pos], float), np.array([vel], float), np.zeros((1, 3)), [R],
                         [RHO], [constraint])


def test_contact_time_and_substeps():
    s = ParticleState(np.array([[1e-6, 2e-6, 2e-6], [3e-6, 2e-6, 2e-6]]), np.zeros((2, 3)),
                      np.zeros((2, 3)), [R, R], [RHO, RHO], [0, 0])
    dem = DemSolver(s, [CONTACT], [4e-6] * 3, [True] * 3, steps_per_contact=20)
    # t_c = pi sqrt(m*/k_n), m* = m/2: about 80 ns for the seed glass spheres (REFERENCES.md)
    assert dem.contact_time() == pytest.approx(math.pi * math.sqrt(M / 2 / 1.0), rel=1e-12)
    assert dem.contact_time() == pytest.approx(80e-9, rel=0.01)
    dem.advance(1e-6)
    assert dem.substeps == math.ceil(1e-6 / (dem.contact_time() / 20))


def test_no_interactions_no_neighbour_search():
    s = ParticleState(np.array([[1e-6, 2e-6, 2e-6], [1.5e-6, 2e-6, 2e-6]]), np.zeros((2, 3)),
                      np.zeros((2, 3)), [R, R], [RHO, RHO], [0, 0])  # overlapping
    dem = DemSolver(s, [], [4e-6] * 3, [True] * 3)
    dem.advance(1e-6)
    assert len(dem.pairs) == 0 and dem.substeps == 1
    assert np.all(s.velocity == 0.0)


def test_free_fall_is_exact():
    # velocity Verlet integrates a constant force exactly: x = x0 + v0 t + g t^2 / 2 (1e-12)
    g = np.array([0.0, 0.0, -9.81])
    s = one(pos=(2e-6, 2e-6, 1e-3), vel=(1e-4, 0, 0))
    dem = DemSolver(s, [CONTACT], [4e-6, 4e-6, 2e-3], [True, True, False], gravity=g)
    t = 0.0
    for _ in range(10):
        dem.advance(1e-6)
        t += 1e-6
    assert s.position[0, 2] == pytest.approx(1e-3 - 0.5 * 9.81 * t * t, rel=1e-12)
    assert s.velocity[0, 2] == pytest.approx(-9.81 * t, rel=1e-12)
    assert s.position[0, 0] == pytest.approx((2e-6 + 1e-4 * t) % 4e-6, rel=1e-12)


def test_buoyancy_and_hydro_force():
    g = (0.0, 0.0, -9.81)
    s = one()
    dem = DemSolver(s, [], [4e-6] * 3, [True] * 3, gravity=g, fluid_density=RHO)
    dem.advance(1e-3)
    assert np.all(s.velocity == 0.0)  # neutrally buoyant
    s2 = one()
    dem = DemSolver(s2, [], [4e-6] * 3, [True] * 3, gravity=g)
    dem.advance(1e-3, hydro_force=[[0.0, 0.0, 9.81 * M]])  # a drag that holds the weight
    assert np.abs(s2.velocity).max() < 1e-15


def test_constraints():
    g = (1.0, 2.0, 3.0)
    s = ParticleState(np.array([[1e-6, 1e-6, 1e-6], [3e-6, 3e-6, 3e-6]]), np.zeros((2, 3)),
                      np.zeros((2, 3)), [R, R], [RHO, RHO], [1, 2], flow_axis=1)
    x0 = s.position.copy()
    dem = DemSolver(s, [CONTACT], [4e-6] * 3, [True] * 3, gravity=g)
    dem.advance(1e-4, hydro_torque=[[1e-20, 0, 0], [0, 0, 1e-20]])
    assert np.array_equal(s.position[0], x0[0]) and np.all(s.angular_velocity[0] == 0)
    moved = s.position[1] - x0[1]
    assert moved[0] == 0.0 and moved[2] == 0.0 and moved[1] != 0.0
    assert s.velocity[1, 1] == pytest.approx(2.0 * 1e-4, rel=1e-12)
    assert s.angular_velocity[1, 2] == pytest.approx(1e-20 / (0.4 * M * R * R) * 1e-4, rel=1e-12)


def _bed():
    cfg = ParticlesConfig(groups=[{"kind": "random", "count": 40, "radius": R, "density": RHO,
                                   "seed": 3}])
    return build_particles(cfg, [6e-6, 6e-6, 6e-6], [True, True, False])


def test_restart_is_bitwise():
    g = (0.0, 0.0, -1e6)  # strong gravity packs them within a few microseconds
    a = _bed()
    dem_a = DemSolver(a, [CONTACT], [6e-6] * 3, [True, True, False], gravity=g)
    for _ in range(40):
        dem_a.advance(1e-7)
    ckpt = {k: v.copy() for k, v in dem_a.state_dict().items()}
    for _ in range(40):
        dem_a.advance(1e-7)
    b = _bed()
    dem_b = DemSolver(b, [CONTACT], [6e-6] * 3, [True, True, False], gravity=g)
    dem_b.load_state_dict(ckpt)
    for _ in range(40):
        dem_b.advance(1e-7)
    assert len(dem_a.pairs) > 0 and np.any(dem_a.hist != 0)
    for k, v in dem_a.state_dict().items():
        assert np.array_equal(v, dem_b.state_dict()[k]), k


def test_dry_settling_into_a_packing():
    s = _bed()
    z0 = s.position[:, 2].mean()
    # strong gravity: free-fall speeds ~ 1 m/s; settled means ~1000 times slower (spheres may
    # keep rolling: the contact model has no rolling resistance)
    dem = DemSolver(s, [CONTACT], [6e-6] * 3, [True, True, False], gravity=(0, 0, -1e6))
    t_end = 2e-4  # outer steps of 50 contact times, until every speed is below 1 mm/s
    while dem.time < t_end * (1 - 1e-12):
        dem.advance(min(50 * dem.contact_time(), t_end - dem.time))
        if float((s.velocity**2).sum(axis=1).max()) < 1e-3**2:
            break
    assert s.position[:, 2].mean() < z0
    assert np.all(s.position[:, 2] > R * 0.99)  # on the floor, overlaps small
    assert np.abs(s.velocity).max() < 2e-3
    pairs = dem.pairs
    d = s.position[pairs[:, 0]] - s.position[pairs[:, 1]]
    d[:, :2] -= 6e-6 * np.round(d[:, :2] / 6e-6)
    assert np.sqrt((d**2).sum(1)).min() > 2 * R * 0.98


def test_particle_order_does_not_matter():
    # the loop renumbers the spheres in cell order; given in another order, the same spheres
    # follow the same trajectories (to rounding: sums in another order) and keep their indices
    g = (0.0, 0.0, -1e6)
    a = _bed()
    p = np.random.default_rng(11).permutation(len(a))
    b = ParticleState(a.position[p], a.velocity[p], a.angular_velocity[p], a.radius[p],
                      a.density[p], a.constraint[p])
    dem_a = DemSolver(a, [CONTACT], [6e-6] * 3, [True, True, False], gravity=g)
    dem_b = DemSolver(b, [CONTACT], [6e-6] * 3, [True, True, False], gravity=g)
    for _ in range(30):
        dem_a.advance(1e-7)
        dem_b.advance(1e-7)
    assert dem_a.rebuilds > 8  # renumbered on the way
    assert np.allclose(b.position, a.position[p], rtol=0, atol=1e-9 * R)
    assert np.allclose(b.velocity, a.velocity[p], rtol=1e-6, atol=1e-9)
    assert np.allclose(dem_b.contact_force()[0], dem_a.contact_force()[0][p], rtol=1e-6,
                       atol=1e-12 * float(np.abs(dem_a.contact_force()[0]).max()))
    # b's particle k is a's particle p[k]: the same Verlet list
    assert {tuple(sorted(q)) for q in p[dem_b.pairs].tolist()} == set(map(tuple, dem_a.pairs.tolist()))
    assert sorted(dem_a.perm.tolist()) == list(range(len(a)))
