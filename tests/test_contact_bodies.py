"""Touching particles as one rigid body of the implicit marker solve (``forcing.contact_bodies``,
ibmflow.forcing.bodies): the bodies' algebra, and the failure it removes, a contact's
self-stress that the lagged contact force let the fluid carry step after step."""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.guard import InstabilityError
from ibmflow.forcing.bodies import body_sums, body_velocities, find_bodies, member_velocities
from ibmflow.simulation import Simulation
from seed_glass import SEED_CONTACTS, SEED_FLUID

R = 0.5e-6


def test_bodies_link_touching_free_particles_across_a_periodic_side():
    """Three spheres in a chain through the periodic side at x = 0, a fourth apart, a fifth
    touching the chain but held: one body of three whose offsets are unwrapped along the links,
    with the parallel-axis inertia of three unit masses at -1, 0, 1 (I_yy = 3 I + 2)."""
    L = np.array([4.0, 4.0, 4.0])
    pos = np.array([[3.6, 1, 1], [0.6, 1, 1], [1.6, 1, 1], [2.0, 3, 3], [1.6, 1, 2.0]])
    r = np.full(5, 0.5)
    m, inertia = np.ones(5), np.full(5, 0.1)
    joinable = np.array([True, True, True, True, False])
    pairs = [[0, 1], [1, 2], [2, 3], [2, 4]]
    b = find_bodies(pos, r, joinable, pairs, 1e-3, L, [True] * 3, m, inertia)
    assert b.count == 3 and b.label[0] == b.label[1] == b.label[2]
    assert len({b.label[0], b.label[3], b.label[4]}) == 3
    np.testing.assert_allclose(b.offset[:3], [[-1, 0, 0], [0, 0, 0], [1, 0, 0]], atol=1e-12)
    k = b.label[0]
    np.testing.assert_allclose(b.inertia[k], np.diag([0.3, 2.3, 2.3]), atol=1e-12)
    assert b.mass[k] == 3.0
    # a rigid motion of the members is recovered exactly, and handed back to each member
    V, W = np.array([0.1, -0.2, 0.3]), np.array([0.5, 1.0, -2.0])
    vel = np.tile(V, (5, 1))
    vel[:3] += np.cross(W, b.offset[:3])
    spin = np.zeros((5, 3))
    spin[:3] = W
    Vb, Wb = body_velocities(b, m, inertia, vel, spin)
    np.testing.assert_allclose(Vb[k], V, atol=1e-12)
    np.testing.assert_allclose(Wb[k], W, atol=1e-12)
    v, w = member_velocities(b, Vb, Wb)
    np.testing.assert_allclose(v[:3], vel[:3], atol=1e-12)
    np.testing.assert_allclose(w[:3], spin[:3], atol=1e-12)
    # internal pair forces cancel in the body's force and torque (Newton's third law, the
    # force acting at the contact point between members 0 and 1)
    f, t = np.zeros((5, 3)), np.zeros((5, 3))
    F = np.array([0.0, 1.0, 2.0])
    c = 0.5 * (b.offset[0] + b.offset[1])
    f[0], f[1] = F, -F
    t[0], t[1] = np.cross(c - b.offset[0], F), np.cross(c - b.offset[1], -F)
    fb, tb = body_sums(b, f, t)
    np.testing.assert_allclose(fb[k], 0.0, atol=1e-15)
    np.testing.assert_allclose(tb[k], 0.0, atol=1e-15)


def test_only_particles_held_by_three_touching_neighbours_make_a_body_with_body_core_3():
    """A tetrahedron of four touching spheres (three neighbours each), a fifth sphere resting
    on two of them and a sixth hanging from the fifth: with body_core 3 the 3-core of the
    contact graph (Seidman 1983) is the tetrahedron; the fifth, touching it, moves with it,
    and the sixth, held only by the fifth, is a body of its own; with body_core 1 all six are
    one connected body."""
    s = 1.0  # unit spheres of diameter 1 touching at the tetrahedron's edges
    tet = np.array([[0, 0, 0], [s, 0, 0], [s / 2, s * 3**0.5 / 2, 0],
                    [s / 2, s * 3**0.5 / 6, s * (2 / 3) ** 0.5]])
    fifth = np.array([s / 2, -s * 3**0.5 / 2, 0.0])  # touches spheres 0 and 1
    sixth = fifth + [0.0, -s, 0.0]
    pos = np.vstack([tet, fifth, sixth]) + 2.0
    r = np.full(6, 0.5)
    m, inertia = np.ones(6), np.full(6, 0.1)
    pairs = [[a, b] for a in range(6) for b in range(a + 1, 6)]  # the Verlet list: all
    L, per = np.full(3, 10.0), [True] * 3
    b3 = find_bodies(pos, r, np.ones(6, bool), pairs, 1e-6, L, per, m, inertia, core=3)
    assert b3.count == 2 and len(set(b3.label[:5])) == 1 and b3.label[5] != b3.label[0]
    assert list(b3.shared) == [True] * 5 + [False]
    b1 = find_bodies(pos, r, np.ones(6, bool), pairs, 1e-6, L, per, m, inertia, core=1)
    assert b1.count == 1 and b1.shared.all()
    np.testing.assert_allclose(b1.mass, [6.0])


def _pair_scene(tmp_path, bodies):
    """Two glass spheres of 1 um pressed together by 2 nm (a two-sphere packing, taken as an
    aggregate) at the centre of a periodic 4 um box of the seed's fluid at rest, 5 cells per
    diameter, spring-dashpot and van der Waals, 20 steps of 50 us (about 5e4 times the
    explicit viscous limit)."""
    import h5py

    packing = tmp_path / "pair.h5"
    with h5py.File(packing, "w") as f:
        far = [[2e-6, 2e-6 + s, 2e-6] for s in (-2.5e-6, 2.5e-6)] + \
            [[2e-6, 2e-6, 2e-6 + s] for s in (-2.5e-6, 2.5e-6)]  # outside the cut: its extent
        f["position"] = np.array([[1.5e-6, 2e-6, 2e-6], [2.5e-6 - 2e-9, 2e-6, 2e-6]] + far)
        f["radius"] = np.full(6, R)
    d = {"domain": {"lengths": ["4 um"] * 3, "cells": 20},
         "fluid": SEED_FLUID,
         "particles": {"groups": [{"kind": "aggregate", "packing": str(packing),
                                   "outer_diameter": "1.99 um", "density": "2.5 g/cm^3",
                                   "overlap_tolerance": "3 nm"}]},
         "interactions": SEED_CONTACTS,
         "dem": {"max_substeps": 10**6},
         "forcing": {"kind": "direct_forcing", "solver": "cg", "retraction": 0.4,
                     "contact_bodies": 0.01 if bodies else None},
         "time": {"dt": "50 us", "steps": 20, "viscous": "backward_euler", "scheme": "euler"}}
    return load_scene(d)


@pytest.mark.parametrize("bodies", [True, False])
def test_a_compressed_contact_relaxes_in_the_fluid_within_a_few_steps(tmp_path, bodies):
    """A touching pair pressed together by 2 nm (contact force k delta = 2e-9 N) in fluid at
    rest: the contact relaxes in about c / k = 3 pi mu d / k = 0.08 us (the drag over the
    stiffness) to van der Waals equilibrium, 600 times within one step of 50 us. So after 20
    steps the mean contact force on each sphere must be below 1e-4 of its start, and the spheres
    and the fluid still (below 1e-6 of the speed 2e-9 N / c = 25 mm/s the released contact gives
    a sphere). Each sphere alone in the marker solve, with its last contact force as a known
    load, the fluid balanced that load instead and the pair stayed pressed, the force decaying
    about 1 % per step (docs/forcing.md, "The aggregate's marker solve, measured"); as one body
    its internal force cancels in the solve and only the contacts hold it."""
    sim = Simulation(_pair_scene(tmp_path, bodies), 2)
    f0 = np.linalg.norm(sim.dem.mean_contact_force()[0], axis=1)
    assert f0.min() > 1e-9
    try:
        sim.run()
    except InstabilityError:  # each alone the marker solve also fails here (residual ~0.5)
        assert not bodies
        return
    f = np.linalg.norm(sim.dem.mean_contact_force()[0], axis=1)
    speed = 2e-9 / (3 * np.pi * 8.5e-3 * 2 * R)
    umax = max(np.abs(u).max() for u in sim.fluid.velocity)
    vmax = np.abs(sim.particles.velocity).max()
    relaxed = f.max() < 1e-4 * f0.min() and max(umax, vmax) < 1e-6 * speed
    print("contact force / start", f / f0, "fluid, sphere speed / 25 mm/s", umax / speed,
          vmax / speed)
    assert relaxed == bodies, (f / f0, umax / speed, vmax / speed)


@pytest.mark.parametrize("sets, says", [
    (["forcing.solver=passes"], "solver: cg (this scene: passes)"),
    (["time.viscous=explicit", "time.dt=auto"], "an implicit time.viscous"),
    (["interactions=[]"], "interactions (a DEM)")])
def test_contact_bodies_where_they_cannot_act_are_refused_naming_what_is_missing(tmp_path, sets,
                                                                                 says):
    """Bodies exist only in the implicit marker solve with a DEM: a scene that sets
    contact_bodies without it is refused at forcing.contact_bodies, naming what it lacks."""
    from ibmflow.config.loader import ConfigError

    scene = _pair_scene(tmp_path, True)
    with pytest.raises(ConfigError) as exc:
        load_scene(scene.model_dump(mode="json"), sets)
    msgs = dict(exc.value.errors)
    assert says in msgs["forcing.contact_bodies"], msgs


def test_body_core_without_contact_bodies_is_refused_naming_both_fields(tmp_path):
    """body_core counts touching neighbours inside a body: without contact_bodies there are no
    bodies, and the scene is refused at forcing.body_core, naming contact_bodies."""
    from ibmflow.config.loader import ConfigError

    scene = _pair_scene(tmp_path, False)
    with pytest.raises(ConfigError) as exc:
        load_scene(scene.model_dump(mode="json"), ["forcing.body_core=3"])
    msgs = dict(exc.value.errors)
    assert "forcing.contact_bodies" in msgs["forcing.body_core"], msgs
