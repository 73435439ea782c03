"""``viscous_preconditioner: reference``: one sphere's dense least-squares commutator for every
particle of the scene's radius (``forcing/marker_reference.py``)."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from ibmflow.forcing.marker_reference import (BINS_PER_OCTAVE, EIGEN_FLOOR, binned,
                                              reference_matrices)
from ibmflow.forcing.markers import sphere_markers

sys.path.insert(0, str(Path(__file__).parent))
from test_large_dt import EXAMPLES, ZH, _drag  # noqa: E402


def test_the_matrices_are_symmetric_positive_and_a_restart_rebuilds_them_bitwise():
    """The commutator M^+ B M^+ (B = (dV/h^3) S (1 - cn L) S^T) is symmetric and positive
    definite, and its spread of eigenvalues is bounded by M^+'s floor; cn is binned, so two
    values in one bin give the same bits."""
    h = 0.1
    dirs = sphere_markers(120)
    r = np.full(len(dirs), 0.315)
    cn = 30.0 * h**2
    assert binned(cn) == binned(cn * (1 + 0.1 / BINS_PER_OCTAVE))
    mats = reference_matrices(dirs, r, 0.9, (h, h, h), 1, binned(cn))
    again = reference_matrices(dirs, r, 0.9, (h, h, h), 1, binned(cn * 1.01))
    for m, m2 in zip(mats, again):
        assert np.array_equal(m, m2)
        assert np.allclose(m, m.T, atol=1e-12 * np.abs(m).max())
        assert np.linalg.eigvalsh(0.5 * (m + m.T)).min() > 0.0
    lam = np.linalg.eigvalsh(reference_matrices(dirs, r, 0.9, (h, h, h), 1, 0.0)[0])
    assert lam.max() / lam.min() <= 1.0 / EIGEN_FLOOR * (1 + 1e-9)


@pytest.mark.parametrize("factor", [pytest.param(10, marks=pytest.mark.slow), 100])
def test_the_reference_preconditioner_gives_the_fixed_sphere_drag(factor):
    """Zick & Homsy's array (phi = 0.064, 8 cells per diameter) with Crank–Nicolson
    at 10 and 100 x 0.9 of the explicit viscous limit: K with the reference preconditioner is
    within 0.1 % of each particle's own (both solve the same system to viscous_tolerance 1e-3;
    measured 1e-5)."""
    from ibmflow.config.loader import load_scene
    from ibmflow.fluid.timestepper import viscous_dt_limit
    from ibmflow.simulation import Simulation

    sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ZH), 1)
    dt = factor * 0.9 * viscous_dt_limit(sim.grid, sim.scene.fluid.nu)
    sets = ["time.viscous=crank_nicolson", f"time.dt={dt}"]
    k_own, _, _ = _drag(sets)
    k_ref, _, ref = _drag(sets + ["forcing.viscous_preconditioner=reference"])
    assert getattr(ref.forcing.scheme, "_reference_preconditioner", None) is not None
    assert k_ref == pytest.approx(k_own, rel=1e-3)


def test_two_radii_take_each_particles_own_preconditioner_and_say_so():
    from ibmflow.forcing.marker_reference import ReferencePreconditioner

    start = np.array([0, 3, 6])
    assert ReferencePreconditioner.fits(start, np.array([1.0] * 6))
    assert not ReferencePreconditioner.fits(start, np.array([1.0] * 3 + [2.0] * 3))
    assert not ReferencePreconditioner.fits(np.array([0, 3, 7]), np.ones(7))
