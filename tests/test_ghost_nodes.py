"""The ghost-cell imposition (Tseng & Ferziger 2003; the seed's eqs. 47–52) against a dense
evaluation of the same rules on every node of the grid: nodes inside a sphere take its rigid
velocity, except ghost nodes (inside, with a neighbour outside), which take 2 u_IB - u_M, u_M
trilinear at the mirror point with stencil nodes inside the body replaced by u_IB; with an image
point at least l from the surface, u_IB + (|G - IB| / l)(u_IB - u_M), or the parabola through
u_IB, u_M and a second image point h farther out."""

import numpy as np
import pytest

from ibmflow.forcing import geometry as geo
from ibmflow.forcing import solid
from ibmflow.forcing.ghost_cell import GhostCell
from ibmflow.forcing.ghost_nodes import _is_ghost
from ibmflow.grid import Grid
from ibmflow.particles.state import ParticleState


def test_three_far_neighbours_decide_as_six():
    """Along each axis only the neighbour farther from the centre can be outside: the 3-test
    rule agrees with the 6-neighbour rule on random nodes near the surface (1e5 draws)."""
    rng = np.random.default_rng(3)
    h = np.array([0.1, 0.12, 0.09])
    r = 0.5
    for _ in range(100_000):
        x = rng.normal(size=3)
        x *= rng.uniform(r - 0.15, r) / np.linalg.norm(x)
        six = False
        for a in range(3):
            for sgn in (-1.0, 1.0):
                dn = 0.0
                for e in range(3):
                    xe = x[e] + (sgn * h[a] if e == a else 0.0)
                    dn += xe * xe
                six |= dn >= r * r
        assert _is_ghost(x, r, h) == six


def _trilinear(f, g, c, centre, radius, ub, xm):
    """f at xm, trilinear, a stencil node inside the sphere taking ub."""
    h = np.array(g.spacing)
    off = np.array([geo.node_offset(c, a) for a in range(3)])
    s = xm / h - off
    s0 = np.floor(s).astype(int)
    t = s - s0
    phim = 0.0
    for o in np.ndindex(2, 2, 2):
        U = s0 + np.array(o)
        w = np.prod([t[a] if o[a] else 1 - t[a] for a in range(3)])
        if np.linalg.norm((U + off) * h - centre) < radius:
            val = ub
        else:
            W = (U - 1) % np.array(g.cells) + 1
            val = f[W[0], W[1], W[2]]
        phim += w * val
    return phim


def _dense_targets(g, centre, radius, vel, omega, fields, layers=1, lmin=0.0, quadratic=False):
    """The imposed field of every component by the rules above, in numpy, periodic grid."""
    h = np.array(g.spacing)
    hm = h.max()
    L = np.array(g.lengths)
    out = []
    for c in range(3):
        f = fields[c]
        new = f.copy()
        idx = [np.arange(1, n + 1) for n in g.cells]
        pos = [(idx[a] + geo.node_offset(c, a)) * h[a] for a in range(3)]
        rel = [pos[a] - centre[a] - L[a] * np.round((pos[a] - centre[a]) / L[a]) for a in range(3)]
        X, Y, Z = np.meshgrid(*rel, indexing="ij")
        R = np.stack([X, Y, Z], -1)
        d = np.linalg.norm(R, axis=-1)
        inside = d < radius
        ghost = np.zeros_like(inside)
        for a in range(3):
            for sgn in range(-layers, layers + 1):
                Rn = R.copy()
                Rn[..., a] += sgn * h[a]
                ghost |= np.linalg.norm(Rn, axis=-1) >= radius
        ghost &= inside & (d > 0)
        rigid = vel[c] + np.cross(omega, R)[..., c]
        core = inside & ~ghost
        new[1:-1, 1:-1, 1:-1][core] = rigid[core]
        for I, J, K in zip(*np.nonzero(ghost)):
            x = R[I, J, K]
            dd = np.linalg.norm(x)
            xb = x * radius / dd
            ub = vel[c] + np.cross(omega, xb)[c]
            e = radius - dd
            ell = max(e, lmin)
            phis = [_trilinear(f, g, c, centre, radius, ub,
                               centre + x * (radius + ell + k * hm) / dd)
                    for k in range(2 if quadratic else 1)]
            if quadratic:  # the parabola through (0, u_IB), (ell, phi_0), (ell + h, phi_1) at -e
                l2 = ell + hm
                val = ((e + ell) * (e + l2) / (ell * l2) * ub - e * (e + l2) / (ell * hm) * phis[0]
                       + e * (e + ell) / (l2 * hm) * phis[1])
            else:
                val = ub + e / ell * (ub - phis[0])
            new[I + 1, J + 1, K + 1] = val
        out.append(new)
    return out


@pytest.mark.parametrize("centre, layers, image, extrapolation", [
    ([0.51, 0.47, 0.503], 1, 0.0, "linear"), ([0.03, 0.5, 0.96], 1, 0.0, "linear"),
    ([0.51, 0.47, 0.503], 2, 0.0, "linear"), ([0.03, 0.5, 0.96], 3, 0.0, "linear"),
    ([0.51, 0.47, 0.503], 1, 1.75, "linear"), ([0.03, 0.5, 0.96], 2, 1.75, "linear"),
    ([0.51, 0.47, 0.503], 1, 1.75, "quadratic"), ([0.03, 0.5, 0.96], 2, 2.0, "quadratic"),
    ([0.51, 0.47, 0.503], 3, 1.75, "quadratic")])
def test_imposed_field_and_impulse_match_a_dense_evaluation(centre, layers, image,
                                                            extrapolation):
    """Every node's value after the imposition, at the domain's centre and across two periodic
    seams, within round-off (1e-12 of the field's scale); the impulse is the field's change
    summed (the momentum given to the fluid) and its moment. ``layers``: ghost nodes are the
    nodes inside with a node outside within that many nodes along an axis; ``image``: the image
    point's least distance from the surface in grid spacings (0: the mirror point);
    ``extrapolation``: the line through u_IB and the image point, or the parabola through them
    and a second point a grid spacing farther out."""
    g = Grid(cells=(20, 20, 20), lengths=(1.0, 1.0, 1.0), periodic=(True, True, True))
    radius = 0.2
    n = 1
    st = ParticleState(np.array([centre], float), np.array([[0.3, -0.2, 0.1]]),
                       np.array([[1.1, 0.4, -0.7]]), np.full(n, radius), np.full(n, 2.0),
                       np.zeros(n, np.int64))
    scheme = GhostCell(GhostCell.Params(layers=layers, image_distance=image,
                                        extrapolation=extrapolation), g, 1.0)
    scheme.set_fluid(1e-3)
    B = geo.box_size(radius, 0.05, scheme.margin)
    origin = geo.box_origins(st.position, np.array(g.spacing), B)
    sr = solid.SolidRuns(st, origin, g, B)
    scheme.update_geometry(st, origin, sr, B)
    rng = np.random.default_rng(0)
    fields = [rng.normal(size=tuple(c + 2 for c in g.cells)) for _ in range(3)]
    want = _dense_targets(g, st.position[0], radius, st.velocity[0], st.angular_velocity[0],
                          fields, layers, image * max(g.spacing), extrapolation == "quadratic")
    before = [f.copy() for f in fields]
    adt = 0.5
    force, torque = scheme.apply(fields, st, adt, [np.array([0])])
    for c in range(3):
        assert np.max(np.abs(fields[c] - want[c])[1:-1, 1:-1, 1:-1]) < 1e-12, c
    dV = g.cell_volume
    change = [(fields[c] - before[c])[1:-1, 1:-1, 1:-1] * dV for c in range(3)]
    assert np.allclose(force[0] * adt, [ch.sum() for ch in change], rtol=1e-12, atol=1e-14)
    h = np.array(g.spacing)
    L = np.array(g.lengths)
    mom = np.zeros(3)
    for c in range(3):
        pos = [(np.arange(1, m + 1) + geo.node_offset(c, a)) * h[a] for a, m in enumerate(g.cells)]
        rel = [p - centre[a] - L[a] * np.round((p - centre[a]) / L[a]) for a, p in enumerate(pos)]
        R = np.stack(np.meshgrid(*rel, indexing="ij"), -1).reshape(-1, 3)
        e = np.zeros(3)
        e[c] = 1.0
        mom += np.cross(R, e).T @ change[c].reshape(-1)
    assert np.allclose(torque[0] * adt, mom, rtol=1e-10, atol=1e-13)


def test_quadratic_extrapolation_needs_an_image_point_in_the_fluid():
    """The parabola's points must have no stencil node replaced by the boundary value: an image
    distance under 1.75 grid spacings is refused, naming the field and the bound."""
    from pathlib import Path

    from ibmflow.config.loader import ConfigError, load_scene

    scene = Path(__file__).parents[1] / "examples" / "duct_lift.yaml"
    sets = ["forcing={kind: ghost_cell, extrapolation: quadratic, image_distance: 1.0}"]
    with pytest.raises(ConfigError) as exc:
        load_scene(scene, sets)
    text = exc.value.format()
    assert "forcing.image_distance" in text and "1.75" in text
    load_scene(scene, ["forcing={kind: ghost_cell, extrapolation: quadratic, "
                       "image_distance: 1.75}"])
