"""Seed parameters (SEED.md ch. 6): two glass spheres 10 nm apart attract, touch, and rest where
the contact spring balances the van der Waals force at the cutoff: k_n delta = A R_eff / (6 h0^2)
(seed eqs. 75, 95; R_eff = a/4 for equal spheres of diameter a)."""

import math

import numpy as np
import pytest

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

A_DIAM, RHO, K, E, HAM, H0 = 1e-6, 2500.0, 1.0, 0.9, 1e-22, 4e-10


def test_two_spheres_stick_at_the_spring_adhesion_balance():
    r, box = A_DIAM / 2, 4e-6
    s = ParticleState(np.array([[box / 2 - r - 5e-9, 2e-6, 2e-6], [box / 2 + r + 5e-9, 2e-6, 2e-6]]),
                      np.zeros((2, 3)), np.zeros((2, 3)), [r, r], [RHO, RHO], [0, 0])
    dem = DemSolver(s, [SpringDashpot.Params(normal_stiffness=K, restitution=E, friction=0.3),
                        VanDerWaals.Params(hamaker=HAM, cutoff=H0)], [box] * 3, [True] * 3)
    overlap_eq = HAM * (r / 2) / (6 * H0**2 * K)
    overlaps, touched = [], False
    for _ in range(600):
        dem.advance(50e-9)
        d = 2 * r - (s.position[1, 0] - s.position[0, 0])
        touched |= d > 0
        if touched:
            overlaps.append(d)
    assert touched
    dev = np.abs(np.array(overlaps) - overlap_eq)
    # no growing oscillation: the largest deviation of each block of 20 steps (1 us) never grows
    peaks = dev[: len(dev) // 20 * 20].reshape(-1, 20).max(axis=1)
    assert np.all(np.diff(peaks) <= 1e-12 * overlap_eq)
    # at rest at the analytic overlap, 1e-6 relative (decay time 2 m*/eta ~ 0.8 us, run 30 us)
    assert overlaps[-1] == pytest.approx(overlap_eq, rel=1e-6)
    assert np.abs(s.velocity).max() < 1e-9
