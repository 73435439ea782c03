"""DEM sub-steps with the hydrodynamic drag linearised about the outer step's start.

Past the explicit viscous limit a fluid step spans many particle relaxation times
tau_p = m / (3 pi mu d). The DEM then takes F(v) = F_n - c (v - v_n) over its sub-steps,
integrated exactly over each half kick (``DemSolver._relaxation``). Here "the flow" is a uniform
fluid velocity u_f with Stokes drag F = c (u_f - v), re-evaluated at each outer step's start as
the fluid solver would. Seed glass spheres (ch. 6): d = 1 um, 2.5 g/cm^3, mu = 8.5 mPa s.
"""

import math

import numpy as np
import pytest

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

R, RHO, MU = 0.5e-6, 2500.0, 8.5e-3
M = 4 / 3 * math.pi * R**3 * RHO
I = 0.4 * M * R**2
C = 3 * math.pi * MU * 2 * R  # Stokes drag, N s/m
CR = math.pi * MU * (2 * R) ** 3  # Stokes rotational drag, N m s
TAU = M / C  # about 16 ns
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9, friction=0.3)
VDW = VanDerWaals.Params(hamaker=1.0e-22, cutoff=0.4e-9, outer_range=20e-9)
BOX = [8e-6] * 3


def _state(positions, velocities=None):
    n = len(positions)
    v = np.zeros((n, 3)) if velocities is None else np.array(velocities, float)
    return ParticleState(np.array(positions, float), v, np.zeros((n, 3)), [R] * n, [RHO] * n,
                         [0] * n)


def _advance_in_flow(dem, u_f, dt, steps, linearised=True):
    """Outer steps with F = c (u_f - v_n), T = -c_r w_n evaluated at each step's start."""
    s = dem.state
    track = []
    for _ in range(steps):
        f = C * (np.asarray(u_f) - s.velocity)
        t = -CR * s.angular_velocity
        if linearised:
            dem.advance(dt, f, t, np.full(len(s), C), np.full(len(s), CR))
        else:
            dem.advance(dt, f, t)
        track.append(s.position.copy())
    return np.array(track)


def test_linearised_drag_relaxes_to_the_terminal_velocity_exactly():
    """One sphere, force F and torque T held, drag c and c_r, from rest: v = F/c (1 - e^(-t/tau)),
    w = T/c_r (1 - e^(-t/tau_r)) (the exact solution; 1e-9 relative), in one outer step of 100
    tau_p and 640 sub-steps; x = F/c (t - tau (1 - e^(-t/tau))) within 1e-4 (mid-step drift)."""
    s = _state([[4e-6, 4e-6, 4e-6]])
    dem = DemSolver(s, [CONTACT], BOX, [True] * 3)
    F = np.array([[1e-12, -2e-12, 0.5e-12]])
    T = np.array([[0.0, 3e-19, 0.0]])
    dt = 100 * TAU
    dem.advance(dt, F, T, np.array([C]), np.array([CR]))
    assert dem.substeps > 100
    exact_v = F[0] / C * (1 - math.exp(-dt / TAU))
    tau_r = I / CR
    exact_w = T[0] / CR * (1 - math.exp(-dt / tau_r))
    np.testing.assert_allclose(s.velocity[0], exact_v, rtol=1e-9, atol=0)
    np.testing.assert_allclose(s.angular_velocity[0], exact_w, rtol=1e-9, atol=1e-30)
    exact_x = 4e-6 + F[0] / C * (dt - TAU * (1 - math.exp(-dt / TAU)))
    np.testing.assert_allclose(s.position[0], exact_x, rtol=1e-4)


def test_zero_drag_is_the_held_force_bitwise():
    pos = [[2e-6, 4e-6, 4e-6], [3.0e-6 + 1e-9, 4e-6, 4e-6]]
    runs = []
    for drag in (None, np.zeros(2)):
        s = _state(pos, [[1e-3, 0, 0], [-1e-3, 0, 0]])
        dem = DemSolver(s, [CONTACT, VDW], BOX, [True] * 3)
        for _ in range(3):
            f = np.array([[1e-11, 0, 0], [-1e-11, 0, 0]])
            dem.advance(1e-7, f, None, drag, drag)
        runs.append((s.position.copy(), s.velocity.copy(), s.angular_velocity.copy()))
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


@pytest.mark.parametrize("ratio", [10, 100])
def test_pair_driven_together_by_the_flow_neither_overshoots_nor_sticks(ratio):
    """Two spheres carried toward each other at +-u by the fluid (Stokes drag), spring-dashpot
    contact: at outer steps of 10 and 100 tau_p the overlap follows the resolved run (outer step
    one sub-step, 32 sub-steps per contact) within 2 % of its largest value, and settles where
    k delta = c u (the contact holds the drag; no overshoot). Held instead of linearised, the
    same outer step overshoots by about dt/tau_p: the pair is flung apart by many radii' worth
    of the equilibrium overlap."""
    u = 1e-3  # m/s: c u = 8e-11 N, delta = 80 pm at k = 1 N/m
    gap0 = 2e-9
    pos = [[4e-6 - R - gap0 / 2, 4e-6, 4e-6], [4e-6 + R + gap0 / 2, 4e-6, 4e-6]]
    T = 500 * TAU

    def overlap(track):
        return 2 * R - (track[:, 1, 0] - track[:, 0, 0])

    s = _state(pos)
    dem = DemSolver(s, [CONTACT], BOX, [True] * 3)
    dt_sub = dem.contact_time() / 32
    n_ref = round(T / dt_sub)
    uf = np.array([[u, 0, 0], [-u, 0, 0]])
    ref = overlap(_advance_in_flow(dem, uf, T / n_ref, n_ref))
    s = _state(pos)
    dem = DemSolver(s, [CONTACT], BOX, [True] * 3)
    n = round(T / (ratio * TAU))
    big = overlap(_advance_in_flow(dem, uf, T / n, n))
    at = np.interp(T / n * np.arange(1, n + 1), T / n_ref * np.arange(1, n_ref + 1), ref)
    assert np.max(ref) > 0.9 * C * u
    assert np.max(np.abs(big - at)) < 0.02 * np.max(ref)
    assert big[-1] == pytest.approx(C * u / 1.0, rel=0.01)  # k delta = c u
    assert np.max(big) < 1.05 * np.max(ref)
    s = _state(pos)
    dem = DemSolver(s, [CONTACT], BOX, [True] * 3)
    held = overlap(_advance_in_flow(dem, uf, T / n, min(n, 3), linearised=False))
    assert np.max(np.abs(held - at[:len(held)])) > 10 * np.max(ref)


@pytest.mark.parametrize("pull, parts", [(0.5, False), (2.0, True)])
def test_adhesive_pair_pulled_apart_by_the_flow(pull, parts):
    """Two spheres touching at the van der Waals cutoff, pulled apart by the fluid (drag c u on
    each) with 0.5 and 2 times the pull-off force A R*/(6 h0^2) (Hamaker, R* = R/2): at outer
    steps of 100 tau_p they stay stuck below it and part above it, as the resolved run does, and
    the parting speed is the fluid's (within 1 %)."""
    pull_off = 1.0e-22 * (R / 2) / (6 * 0.4e-9**2)
    u = pull * pull_off / C
    pos = [[4e-6 - R - 0.2e-9, 4e-6, 4e-6], [4e-6 + R + 0.2e-9, 4e-6, 4e-6]]
    uf = np.array([[-u, 0, 0], [u, 0, 0]])
    T = 400 * TAU
    gaps = []
    for ratio in (None, 100):
        s = _state(pos)
        dem = DemSolver(s, [CONTACT, VDW], BOX, [True] * 3)
        n = round(T / (dem.contact_time() / 32)) if ratio is None else round(T / (ratio * TAU))
        track = _advance_in_flow(dem, uf, T / n, n)
        gaps.append(track[-1, 1, 0] - track[-1, 0, 0] - 2 * R)
        if ratio is not None:
            speed = s.velocity[1, 0] - s.velocity[0, 0]
    ref, big = gaps
    if parts:
        assert ref > 5e-9 and big == pytest.approx(ref, rel=0.01)
        assert speed == pytest.approx(2 * u, rel=0.01)
    else:
        assert ref < 0.4e-9 and big < 0.4e-9


@pytest.mark.parametrize("parallel_from", [10**9, 1])
def test_the_contact_force_handed_to_the_fluid_is_the_mean_over_the_sub_steps(parallel_from):
    """A pair pressed together bounces apart within one outer step of 50 contact times, no load:
    the contact force ``mean_contact_force`` gives the fluid step (its lagged estimate of the next
    step's contacts) is the impulse over the step, m (v_end - v_start) / dt per sphere (velocity
    Verlet's kicks sum to it; round-off, 1e-12 of the change), not the last sub-step's force,
    which is zero once the spheres have parted. Serial and threaded loops alike."""
    pos = [[3e-6, 4e-6, 4e-6], [4e-6 - 2e-9, 4e-6, 4e-6]]  # 2 nm overlap
    s = _state(pos, [[0, 1e-4, 0], [0, 0, 0]])
    dem = DemSolver(s, [CONTACT], BOX, [True] * 3)
    dem.parallel_from = parallel_from
    dem.keep_mean = True  # as a fluid coupling sets it (model.assemble)
    v0 = s.velocity.copy()
    w0 = s.angular_velocity.copy()
    dt = 50 * math.pi * math.sqrt(M / 2 / CONTACT.normal_stiffness)
    dem.advance(dt, np.zeros((2, 3)), np.zeros((2, 3)))
    assert dem.substeps > 100
    fc, tc = dem.mean_contact_force()
    impulse = M * (s.velocity - v0) / dt
    assert np.linalg.norm(impulse[0]) > 0.0
    np.testing.assert_allclose(fc, impulse, rtol=0, atol=1e-12 * np.abs(impulse).max())
    spin = I * (s.angular_velocity - w0) / dt  # friction while they touched
    np.testing.assert_allclose(tc, spin, rtol=0, atol=1e-12 * np.abs(spin).max() + 1e-40)
    assert np.all(dem.contact_force()[0] == 0.0)  # parted: the last sub-step's is zero
