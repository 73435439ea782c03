"""The covered nodes of a particle as runs (ibmflow.forcing.solid) against a dense evaluation of
the same formula over the whole grid: the solid fractions of Kempe & Fröhlich (2012, eq. 32), the
inside-fluid integrals and the volume-fraction relaxation (seed eq. 68), near periodic seams, at
walls and in a periodic box shorter than a particle's box."""

import numpy as np
import pytest

from ibmflow.forcing import geometry as geo
from ibmflow.forcing import relaxation
from ibmflow.forcing import solid
from ibmflow.grid import Grid
from ibmflow.particles.state import ParticleState


def _grid(cells, lengths, periodic):
    return Grid(cells=tuple(cells), lengths=tuple(lengths), periodic=tuple(periodic))


def _state(position, radius):
    n = len(position)
    z = np.zeros((n, 3))
    return ParticleState(np.asarray(position, float), z, z.copy(), np.full(n, radius),
                         np.full(n, 2.0), np.zeros(n, np.int64))


def _dense_alpha(g, centre, radius, c):
    """alpha on every interior node of component c (ghosted array), from the corners of each
    node's control volume, the sphere at its nearest periodic image."""
    h = np.array(g.spacing)
    L = np.array(g.lengths)
    shape = tuple(n + 2 for n in g.cells)
    out = np.zeros(shape)
    axes = []
    for a in range(3):
        top = g.cells[a] - (1 if (c == a and not g.periodic[a]) else 0)
        idx = np.arange(1, top + 1)
        x = (idx + geo.node_offset(c, a)) * h[a] - centre[a]
        if g.periodic[a]:
            x -= L[a] * np.round(x / L[a])
        axes.append((idx, x))
    (I, x), (J, y), (K, z) = axes
    X, Y, Z = np.meshgrid(x, y, z, indexing="ij")
    neg = np.zeros(X.shape)
    tot = np.zeros(X.shape)
    for dx in (-0.5, 0.5):
        for dy in (-0.5, 0.5):
            for dz in (-0.5, 0.5):
                phi = np.sqrt((X + dx * h[0])**2 + (Y + dy * h[1])**2 + (Z + dz * h[2])**2) - radius
                neg -= np.minimum(phi, 0.0)
                tot += np.abs(phi)
    out[np.ix_(I, J, K)] = np.where(tot > 0, neg / np.where(tot > 0, tot, 1.0), 1.0)
    return out


def _runs(g, st):
    h = min(g.spacing)
    B = geo.box_size(float(st.radius.max()), h, 3)
    origin = geo.box_origins(st.position, np.array(g.spacing), B)
    return solid.SolidRuns(st, origin, g, B), origin


def _scatter(g, sr, p, c, values):
    out = np.zeros(tuple(n + 2 for n in g.cells))
    for q in range(sr.rstart[3 * p + c], sr.rstart[3 * p + c + 1]):
        run = sr.runs[q]
        n0, n = run[solid.NODE], run[solid.LEN]
        out[run[solid.GI], run[solid.GJ], run[solid.GK]:run[solid.GK] + n] += values[n0:n0 + n]
    return out


CASES = {
    # a sphere across the periodic seams of x and z
    "periodic seam": (_grid((24, 24, 24), (1.0, 1.0, 1.0), (True, True, True)),
                      [[0.02, 0.5, 0.97]], 0.2),
    # a sphere 0.3 h from a wall of y (walls clip the runs; the wall-normal component has
    # one node fewer)
    "near a wall": (_grid((24, 20, 24), (1.2, 1.0, 1.2), (True, False, True)),
                    [[0.6, 0.2 + 0.3 / 20, 0.6]], 0.2),
    # d/L = 0.5 at 8 cells per diameter: the particle's box is longer than the domain
    "short periodic box": (_grid((16, 16, 16), (1.0, 1.0, 1.0), (True, True, True)),
                           [[0.51, 0.47, 0.503]], 0.25),
}


@pytest.mark.parametrize("case", CASES)
def test_runs_hold_every_partly_solid_node_once_with_its_fraction(case):
    g, pos, radius = CASES[case]
    st = _state(pos, radius)
    sr, _ = _runs(g, st)
    for c in range(3):
        dense = _dense_alpha(g, st.position[0], radius, c)
        got = _scatter(g, sr, 0, c, sr.frac)
        # the same formula evaluated from the box instead of the nearest image: round-off apart
        assert np.max(np.abs(got - dense)) < 1e-12, (case, c)
        ones = _scatter(g, sr, 0, c, np.ones(sr.nodes))
        assert np.all(ones[dense > 0] == 1.0)  # each covered node once


def test_fractions_sum_to_the_sphere_volume_at_second_order():
    """Kempe & Fröhlich's fractions (2012, eq. 32) sum to the sphere's volume with an error of
    second order in h: at 4.8, 9.6 and 19.2 cells per diameter each halving of h divides it by
    more than 3.5 (order > 1.8), and it is below 2 % at 9.6."""
    err = []
    for n in (12, 24, 48):
        g = _grid((n, n, n), (1.0, 1.0, 1.0), (True, True, True))
        sr, _ = _runs(g, _state([[0.02, 0.5, 0.97]], 0.2))
        vol = sr.frac[sr.nstart[0]:sr.nstart[1]].sum() * g.cell_volume  # component u
        err.append(abs(vol / (4 / 3 * np.pi * 0.2**3) - 1))
    assert err[1] < 0.02 and err[0] / err[1] > 3.5 and err[1] / err[2] > 3.5, err


@pytest.mark.parametrize("case", CASES)
def test_inside_momentum_and_relaxation_match_the_dense_sums(case):
    g, pos, radius = CASES[case]
    st = _state(pos, radius)
    st.velocity[:] = [[0.3, -0.2, 0.1]]
    st.angular_velocity[:] = [[0.5, 1.5, -0.7]]
    sr, origin = _runs(g, st)
    rng = np.random.default_rng(4)
    shape = tuple(n + 2 for n in g.cells)
    fields = tuple(rng.standard_normal(shape) for _ in range(3))
    h = np.array(g.spacing)
    L = np.array(g.lengths)
    dV = g.cell_volume

    def rel(c):
        out = []
        for a in range(3):
            x = (np.arange(shape[a]) + geo.node_offset(c, a)) * h[a] - st.position[0, a]
            if g.periodic[a]:
                x -= L[a] * np.round(x / L[a])
            out.append(x)
        return np.meshgrid(*out, indexing="ij")

    alpha = [_dense_alpha(g, st.position[0], radius, c) for c in range(3)]
    lin, ang = np.zeros((1, 3)), np.zeros((1, 3))
    views, sh = solid.flat(fields)
    solid.inside_momentum(*views, sh, st.position, origin, h, sr.rstart, sr.runs, sr.frac, lin,
                          ang)
    want_lin = np.array([np.sum(alpha[c] * fields[c]) * dV for c in range(3)])
    want_ang = np.zeros(3)
    for c in range(3):
        R = rel(c)
        val = alpha[c] * fields[c] * dV
        e = np.zeros(3)
        e[c] = 1.0
        r3 = np.stack(R, -1).reshape(-1, 3)
        want_ang += np.cross(r3, e).T @ val.reshape(-1)
    assert np.allclose(lin[0], want_lin, rtol=1e-12, atol=1e-14)
    assert np.allclose(ang[0], want_ang, rtol=1e-12, atol=1e-14)

    # relaxation U <- U + beta (u_s - U), beta = 1 - (1 - alpha)^ratio, and its impulse
    # (the exponent as the fifth power of a unit rate, as in the last RK3 stage)
    ratio = 0.37
    rates, logs = np.empty(sr.nodes), np.empty(sr.nodes)
    relaxation.open_rates(sr.frac, ratio / 5, rates, logs)
    before = [f.copy() for f in fields]
    force, torque = np.zeros((1, 3)), np.zeros((1, 3))
    relaxation.relax_runs(*views, sh, np.array([0]), st.velocity, st.angular_velocity,
                          st.position, origin, h, sr.rstart, sr.runs, rates, logs, 5,
                          relaxation.SPLIT, np.empty(0), *views, dV, force, torque)
    want_f, want_t = np.zeros(3), np.zeros(3)
    for c in range(3):
        R = rel(c)
        r3 = np.stack(R, -1)
        us = (st.velocity[0] + np.cross(st.angular_velocity[0], r3))[..., c]
        beta = 1.0 - (1.0 - alpha[c])**ratio
        df = beta * (us - before[c])
        interior = alpha[c] > 0
        assert np.allclose(fields[c][interior], (before[c] + df)[interior], rtol=1e-12,
                           atol=1e-12)
        assert np.array_equal(fields[c][~interior], before[c][~interior])
        e = np.zeros(3)
        e[c] = 1.0
        want_f[c] = np.sum(df[interior]) * dV
        want_t += np.cross(r3[interior], e).T @ (df[interior] * dV)
    assert np.allclose(force[0], want_f, rtol=1e-11, atol=1e-13)
    assert np.allclose(torque[0], want_t, rtol=1e-11, atol=1e-13)

    # the exponential Euler step from the stage's start u0 (ibmflow.forcing.relaxation):
    # U = u_s + e^-x (u0 - u_s) + phi_1(x) (u* - u0), x = -ratio ln(1 - alpha), gathered per node
    # with u0 gathered per node, and read from the start's fields in place: the same values
    start = tuple(rng.standard_normal(shape) for _ in range(3))
    u0 = np.empty(sr.nodes)
    start_views = solid.flat(start)[0]
    relaxation.gather_runs(*start_views, sh, 1, sr.rstart, sr.runs, u0)
    results = []
    for mode in (relaxation.FROM_GATHERED, relaxation.FROM_FIELDS):
        for f, b in zip(fields, before):
            f[...] = b
        relaxation.relax_runs(*views, sh, np.array([0]), st.velocity, st.angular_velocity,
                              st.position, origin, h, sr.rstart, sr.runs, rates, logs, 5, mode,
                              u0, *start_views, dV, force, torque)
        results.append(([f.copy() for f in fields], force.copy(), torque.copy()))
    for a, b in zip(results[0][0] + list(results[0][1:]), results[1][0] + list(results[1][1:])):
        assert np.array_equal(a, b)
    for c in range(3):
        us = (st.velocity[0] + np.cross(st.angular_velocity[0], np.stack(rel(c), -1)))[..., c]
        interior = (alpha[c] > 0) & (alpha[c] < 1)
        x = -ratio * np.log1p(-alpha[c][interior])
        want = us[interior] + np.exp(-x) * (start[c][interior] - us[interior]) \
            - np.expm1(-x) / x * (before[c][interior] - start[c][interior])
        assert np.allclose(fields[c][interior], want, rtol=1e-11, atol=1e-12)
        solid_ = alpha[c] == 1
        assert np.allclose(fields[c][solid_], us[solid_], rtol=1e-12, atol=1e-12)


def test_stage_powers_of_the_unit_rate_keep_expm1_precision():
    """expm1(n x) from expm1(x) by E(a + b) = E(a) + E(b) + E(a) E(b): relative error at round-off
    level for the RK3 powers 8, 2, 5 (and others), from x = -40 down to 1e-14, where 1 - q^n
    computed from q = exp(x) would lose all digits (reference: math.expm1)."""
    import math

    for n in (1, 2, 5, 8, 15, 16):
        for x in (-40.0, -3.1, -0.7, -1e-3, -2.3e-8, -1e-14):
            got = relaxation._expm1_times(math.expm1(x), n)
            want = math.expm1(n * x)
            assert abs(got - want) <= 1e-14 * abs(want) * n, (n, x, got, want)
    assert relaxation._expm1_times(-1.0, 8) == -1.0  # a solid node: beta = 1 exactly
    assert relaxation._expm1_times(0.0, 5) == 0.0


@pytest.mark.parametrize("case", CASES)
def test_counted_runs_are_the_filled_ones(case):
    """The count pass finds each row's span from its roots and counts runs and nodes without
    visiting them; the fill pass walks the nodes. Every run must start where the last ended,
    and each particle's component must end at the counted offset (an empty buffer is not
    zeroed, so a mismatch would leave garbage)."""
    g, pos, radius = CASES[case]
    sr, _ = _runs(g, _state(pos, radius))
    for task in range(3):
        rows = sr.runs[sr.rstart[task]:sr.rstart[task + 1]]
        assert np.all(rows[:, solid.LEN] > 0)
        starts = sr.nstart[task] + np.concatenate(([0], np.cumsum(rows[:, solid.LEN])[:-1]))
        assert np.array_equal(rows[:, solid.NODE], starts), (case, task)
        assert starts[-1] + rows[-1, solid.LEN] == sr.nstart[task + 1]


def test_row_span_is_the_scan_of_its_nodes():
    """The first and last node of a row within reach of the sphere, from the roots and a
    correction, against the scan it replaces, on random rows (including rows that only touch
    the reach and rows clipped by the box)."""
    rng = np.random.default_rng(7)
    for _ in range(5000):
        hz = rng.uniform(0.05, 0.2)
        near2 = rng.uniform(0.1, 1.0)
        rho2 = near2 * rng.uniform(0.0, 1.05)
        oz = -rng.uniform(0.0, 2.0)
        lo, hi = int(rng.integers(0, 4)), int(rng.integers(8, 30))
        ks = [k for k in range(lo, hi + 1) if rho2 + (oz + k * hz) ** 2 <= near2]
        want = (ks[0], ks[-1]) if ks else (-1, -1)
        assert solid._span(rho2, oz, hz, near2, lo, hi) == want


def test_workspace_hands_out_kept_buffers():
    """A smaller or equal request reuses the kept buffer (no fresh pages); a larger one grows it;
    another dtype gets its own."""
    from ibmflow.workspace import Workspace

    work = Workspace()
    a = work.take("x", (10, 3))
    b = work.take("x", 25)
    assert np.shares_memory(a, b) and b.shape == (25,)
    c = work.take("x", 1000)
    assert not np.shares_memory(a, c) and c.shape == (1000,)
    d = work.take("x", (2, 2), np.int64)
    assert d.dtype == np.int64 and not np.shares_memory(c, d)


def test_prefetch_changes_no_result():
    """The cache hint compiles for 1-D arrays of any dtype and leaves every value as it was; a
    2-D array is refused at typing."""
    import numba as nb

    from ibmflow.prefetch import prefetch

    @nb.njit
    def total(a, ahead):
        s = a.dtype.type(0)
        for i in range(a.size):
            if i + ahead < a.size:
                prefetch(a, i + ahead)
            s += a[i]
        return s

    x = np.random.default_rng(1).normal(size=1000)
    assert total(x, 4) == total(x, 0) == total(x, 10**6)  # the same sum, in the same order
    assert abs(total(x, 0) - x.sum()) < 1e-9
    assert total(np.arange(10, dtype=np.int64), 2) == 45

    @nb.njit
    def two_d(a):
        prefetch(a, 0)

    with pytest.raises(nb.core.errors.TypingError):
        two_d(np.zeros((2, 2)))
