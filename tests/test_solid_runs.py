"""The covered nodes of a particle as runs (ibmflow.forcing.solid) against a dense evaluation of
the same formula over the whole grid: the solid fractions of Kempe & Fröhlich (2012, eq. 32), the
inside-fluid integrals and the volume-fraction relaxation (seed eq. 68), near periodic seams, at
walls and in a periodic box shorter than a particle's box."""

import numpy as np
import pytest

from ibmflow.forcing import geometry as geo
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
    ratio = 0.37
    logs = np.empty(sr.nodes)
    solid.open_logs(sr.frac, logs)
    before = [f.copy() for f in fields]
    force, torque = np.zeros((1, 3)), np.zeros((1, 3))
    solid.relax_runs(*views, sh, np.array([0]), st.velocity, st.angular_velocity, st.position,
                     origin, h, sr.rstart, sr.runs, logs, ratio, dV, force, torque)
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
