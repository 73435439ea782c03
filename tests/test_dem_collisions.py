"""Dry collisions against the linear spring-dashpot and rigid-body impulse solutions.

References: REFERENCES.md 'DEM contact' (seed eqs. 79-80: damped contact time
t_c = pi / sqrt(k/m* - (eta/2m*)^2), e = exp(-(eta/2m*) t_c)); rigid-body impulse theory of an
oblique sphere-wall impact with Coulomb sliding throughout (e.g. Brach, Mechanical Impact
Dynamics): v_t' = v_t - mu (1 + e) v_n, w' = 5/2 mu (1 + e) v_n / r.
"""

import math

import numpy as np
import pytest

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot, damping_factor
from ibmflow.particles import ParticleState

R, RHO, K = 0.5e-6, 2500.0, 1.0  # seed glass spheres, k_n = 1 N/m
L = 8e-6


def two_spheres(gap, v, r2=R, periodic=(True, True, True), box=L):
    pos = [[box / 2 - R - gap / 2, box / 2, box / 2], [box / 2 + r2 + gap / 2, box / 2, box / 2]]
    return ParticleState(np.array(pos), np.array([[v / 2, 0, 0], [-v / 2, 0, 0]]),
                         np.zeros((2, 3)), [R, r2], [RHO, RHO], [0, 0])


def run_head_on(e, steps_per_contact=32):
    s = two_spheres(2e-11, 1e-3)
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=e)], [L] * 3,
                    [True] * 3, steps_per_contact=steps_per_contact)
    dt = dem.contact_time() / steps_per_contact
    gaps = []
    for _ in range(3 * steps_per_contact):
        dem.advance(dt)
        gaps.append(abs(s.position[1, 0] - s.position[0, 0]) - 2 * R)
    return s, dem, dt, np.array(gaps)


@pytest.mark.parametrize("e", [0.5, 0.9, 0.99])
def test_head_on_restitution_and_duration(e):
    s, dem, dt, gaps = run_head_on(e)
    vrel = s.velocity[1, 0] - s.velocity[0, 0]
    # restitution within 1 % (issue 4)
    assert vrel / 1e-3 == pytest.approx(e, rel=1e-2)
    m = 4 / 3 * math.pi * R**3 * RHO
    ms = m / 2  # eq. (80)
    eta = damping_factor(e) * math.sqrt(ms * K)  # eq. (79)
    tc = math.pi / math.sqrt(K / ms - (eta / (2 * ms)) ** 2)
    inside = np.nonzero(gaps < 0)[0]
    i0, i1 = inside[0], inside[-1]
    t0 = (i0 - 1 + gaps[i0 - 1] / (gaps[i0 - 1] - gaps[i0])) * dt  # linear interpolation
    t1 = (i1 + gaps[i1] / (gaps[i1] - gaps[i1 + 1])) * dt
    # duration of the overlap within 2 % of the damped analytic value (issue 4)
    assert t1 - t0 == pytest.approx(tc, rel=2e-2)
    assert e == pytest.approx(math.exp(-eta / (2 * ms) * tc), rel=1e-12)  # the reference itself


def test_elastic_energy_over_100_collisions():
    # e = 1: kinetic energy conserved to 1e-6 relative over 100 collisions (issue 4). The step that
    # straddles contact onset or end errs by O((dt/t_c)^3), so this runs 500 steps per contact.
    r2, box = 0.4e-6, 2 * R + 2 * 0.4e-6 + 1e-10
    s = ParticleState(np.array([[box / 4, 1e-6, 1e-6], [3 * box / 4, 1e-6, 1e-6]]),
                      np.array([[1e-3, 0, 0], [-0.7e-3, 0, 0]]), np.zeros((2, 3)), [R, r2],
                      [RHO, RHO], [0, 0])
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=1.0)],
                    [box, 2e-6, 2e-6], [True] * 3, steps_per_contact=500)
    e0 = dem.energy()["kinetic"]
    dt = dem.contact_time() / 500
    collisions, touching, steps = 0, False, 0
    while collisions < 100 or touching:
        dem.advance(dt)
        steps += 1
        d = s.position[1, 0] - s.position[0, 0]
        d -= box * round(d / box)
        now = abs(d) < R + r2
        collisions += now and not touching
        touching = now
        assert steps < 400_000
    assert dem.energy()["kinetic"] == pytest.approx(e0, rel=1e-6)


def test_oblique_sliding_wall_impact():
    e, mu, vn, vt = 0.9, 0.3, 1e-3, 5e-3  # vt > 7/2 mu (1+e) vn: sliding throughout
    s = ParticleState(np.array([[2e-6, 2e-6, R + 2e-12]]), np.array([[vt, 0, -vn]]),
                      np.zeros((1, 3)), [R], [RHO], [0])
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=e, friction=mu)],
                    [1e9, 1e9, 4e-6], [True, True, False])
    dt = dem.contact_time() / dem.steps_per_contact
    ratio = 0.0
    for _ in range(4 * dem.steps_per_contact):
        dem.advance(dt)
        f, _ = dem.contact_force()
        fn, ft = abs(f[0, 2]), math.hypot(f[0, 0], f[0, 1])
        ratio = max(ratio, ft / fn if fn > 0 else (0.0 if ft == 0 else math.inf))
    # |F_t| <= mu |F_n| at every step (Coulomb, seed eq. 81)
    assert ratio <= mu * (1 + 1e-12)
    e_n = s.velocity[0, 2] / vn
    assert e_n == pytest.approx(e, rel=1e-2)
    # rigid-body impulse solution with Coulomb sliding, 2 %
    assert s.velocity[0, 0] == pytest.approx(vt - mu * (1 + e_n) * vn, rel=2e-2)
    assert s.angular_velocity[0, 1] == pytest.approx(2.5 * mu * (1 + e_n) * vn / R, rel=2e-2)
    assert s.angular_velocity[0, 0] == 0.0 and s.angular_velocity[0, 2] == 0.0


def test_collision_with_fixed_sphere_uses_free_mass():
    # a fixed partner acts as infinite mass: m* = m, e recovered within 1 %
    s = two_spheres(2e-11, 0.0)
    s.velocity[0] = (1e-3, 0, 0)
    s.constraint[1] = 1
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=0.7)], [L] * 3,
                    [True] * 3)
    x1 = s.position[1].copy()
    dem.advance(20 * dem.contact_time())
    assert np.array_equal(s.position[1], x1) and np.all(s.velocity[1] == 0)
    assert -s.velocity[0, 0] / 1e-3 == pytest.approx(0.7, rel=1e-2)


def test_collision_across_periodic_boundary():
    s = two_spheres(2e-11, 1e-3, box=L)
    s.position[:, 0] -= L / 2  # the contact now straddles x = 0
    s.position[:, 0] %= L
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=0.9)], [L] * 3,
                    [True] * 3)
    dem.advance(5 * dem.contact_time())
    assert (s.velocity[1, 0] - s.velocity[0, 0]) / 1e-3 == pytest.approx(0.9, rel=1e-2)
