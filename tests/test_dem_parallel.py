"""The DEM pair loop on several threads (dem/pairs.py: rows in parallel, then every sphere gathers
its terms in the serial order) gives the serial loop's trajectories to the bit."""

import numba
import numpy as np
import pytest

from ibmflow.dem import DemSolver
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState

R = 0.5e-6
CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9, friction=0.3)
VDW = VanDerWaals.Params(hamaker=1e-21, cutoff=4e-10, outer_range=1e-8)


def _spheres(n, seed):
    """n spheres jittered on a loose lattice in a 6 um box, moving at random (pairs form, part and
    re-form; the list is rebuilt and renumbered), one fixed and one lateral-fixed."""
    rng = np.random.default_rng(seed)
    m = int(np.ceil(n ** (1 / 3)))
    idx = np.array(list(np.ndindex(m, m, m)))[:n]
    pos = (idx + 0.5) * (6e-6 / m) + rng.uniform(-0.1, 0.1, (n, 3)) * 1e-6
    con = np.zeros(n, np.int64)
    con[0], con[1] = 1, 2
    return ParticleState(pos, rng.normal(0, 0.3, (n, 3)), rng.normal(0, 1e5, (n, 3)),
                         np.full(n, R), np.full(n, 2500.0), con)


def _run(threads, models):
    numba.set_num_threads(threads)
    s = _spheres(150, 3)
    dem = DemSolver(s, models, [6e-6] * 3, [True, True, False], gravity=(0, 0, -1e6))
    dem.parallel_from = 0  # the parallel sweep even for these few spheres
    for _ in range(30):
        dem.advance(2e-8)
    return dem


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
@pytest.mark.parametrize("models", [[CONTACT], [CONTACT, VDW]], ids=["contact", "contact+vdW"])
def test_two_threads_give_the_serial_trajectories_to_the_bit(models):
    before = numba.get_num_threads()
    try:
        one = _run(1, models)
        two = _run(2, models)
    finally:
        numba.set_num_threads(before)
    assert one.rebuilds > 1 and len(one.pairs) > 0 and np.any(one.hist != 0)
    assert one.substeps == two.substeps
    for k, v in one.state_dict().items():
        assert np.array_equal(v, two.state_dict()[k]), k
