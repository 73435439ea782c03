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
