"""Cell-list candidate pairs equal the brute-force pair set (minimum image on periodic axes)."""

import numpy as np
from hypothesis import given, settings, strategies as st

from ibmflow.particles.neighbours import candidate_pairs


def brute(pos, r, lengths, periodic, cutoff):
    d = pos[:, None, :] - pos[None, :, :]
    for a in range(3):
        if periodic[a]:
            d[..., a] -= lengths[a] * np.round(d[..., a] / lengths[a])
    dist = np.sqrt((d**2).sum(-1))
    i, j = np.nonzero(np.triu(dist < r[:, None] + r[None, :] + cutoff, 1))
    return sorted(zip(i.tolist(), j.tolist()))


@settings(max_examples=40, deadline=None)
@given(n=st.integers(0, 60), seed=st.integers(0, 2**31), per=st.tuples(st.booleans(), st.booleans(), st.booleans()),
       box=st.tuples(st.floats(0.5, 6), st.floats(0.5, 6), st.floats(0.5, 6)),
       cutoff=st.floats(0, 0.5))
def test_matches_brute_force(n, seed, per, box, cutoff):
    rng = np.random.default_rng(seed)
    lengths = np.array(box)
    pos = rng.random((n, 3)) * lengths
    r = rng.uniform(0.05, 0.25, n)
    got = candidate_pairs(pos, r, lengths, np.array(per), cutoff)
    assert [tuple(p) for p in got.tolist()] == brute(pos, r, lengths, per, cutoff)


def test_sorted_keys_and_outside_box():
    rng = np.random.default_rng(1)
    lengths = np.array([4.0, 4.0, 4.0])
    pos = rng.random((300, 3)) * 5.0 - 0.5  # some sit outside the non-periodic walls
    r = np.full(300, 0.2)
    per = np.array([True, False, False])
    got = candidate_pairs(pos, r, lengths, per, 0.05)
    key = got[:, 0] * 300 + got[:, 1]
    assert np.all(np.diff(key) > 0)
    assert [tuple(p) for p in got.tolist()] == brute(pos, r, lengths, per, 0.05)


def test_rows_index_the_pairs_of_each_particle():
    from ibmflow.particles.neighbours import neighbour_rows, rows_of

    rng = np.random.default_rng(4)
    lengths = np.array([3.0, 5.0, 4.0])
    pos = rng.random((500, 3)) * lengths
    r = rng.uniform(0.05, 0.2, 500)
    per = np.array([True, True, False])
    pairs, rows = neighbour_rows(pos, r, lengths, per, 0.1)
    assert np.array_equal(rows, rows_of(pairs, 500))
    for i in (0, 17, 499):
        assert np.all(pairs[rows[i]:rows[i + 1], 0] == i)


def test_verlet_list_holds_every_pair_in_reach():
    # a hot gas with a floor: after each advance every pair within reach (and each contact) is
    # in the list, though the list is rebuilt only when the displacement bound says so
    from ibmflow.dem import DemSolver
    from ibmflow.interactions.spring_dashpot import SpringDashpot
    from ibmflow.interactions.van_der_waals import VanDerWaals
    from ibmflow.particles import ParticleState

    rng = np.random.default_rng(7)
    n, R = 300, 0.5e-6
    lengths = np.array([12e-6, 12e-6, 12e-6])
    idx = np.array(list(np.ndindex(7, 7, 7)))[:n]
    pos = (idx + 0.5) * 12e-6 / 7
    s = ParticleState(pos, rng.normal(0, 2.0, (n, 3)), np.zeros((n, 3)), np.full(n, R),
                      np.full(n, 2500.0), np.zeros(n, np.int64))
    models = [SpringDashpot.Params(normal_stiffness=1.0, restitution=0.8, friction=0.3),
              VanDerWaals.Params(hamaker=1e-22, cutoff=4e-10, outer_range=2e-8)]
    dem = DemSolver(s, models, lengths, [True, True, False], gravity=(0, 0, -1e5))
    r0, steps = dem.rebuilds, 0
    for _ in range(30):
        dem.advance(dem.contact_time() / 32 * 5)
        steps += dem.substeps
        listed = {tuple(p) for p in dem.pairs.tolist()}
        need = set(brute(s.position, s.radius, lengths, [True, True, False], dem.cut))
        assert need <= listed
    assert 0 < dem.rebuilds - r0 < steps / 2  # rebuilt, but not every sub-step
