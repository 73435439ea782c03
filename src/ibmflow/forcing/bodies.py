"""Touching particles as rigid bodies of the implicit marker solve.

Past the explicit viscous limit the marker solve moves each particle with its loads over the
step, the DEM's contact force of the last step among them. Inside an aggregate those contact
forces are large and self-equilibrated, and the fluid balanced them: the solve's hydrodynamic
force on each sphere was minus its lagged contact force, the DEM then held that load and kept
its contacts as they were, and the pair relaxed by about 1 % per step whatever Δt
(docs/forcing.md, "The aggregate's marker solve, measured"). Here free particles whose
surfaces are closer than a set gap form one rigid body for the solve, as a rigid region of a
fluid moves with its mean motion (Sharma & Patankar 2005, JCP 205, 439): the body's velocity
and spin carry its momentum, the internal contact forces cancel in its loads, and each member's
own markers give the hydrodynamic force it then hands the DEM, whose contacts carry the
internal stress. A single particle is a body of one, and the algebra reduces to the
particle's own. With ``body_core`` k > 1 only the k-core of the touching pairs (Seidman 1983,
Social Networks 5, 269) and the particles touching it are rigid: contacts without rolling
resistance hold a sphere from three points (docs/forcing.md, "Which touching particles are
rigid").
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import breadth_first_order, connected_components

from ibmflow.box import minimum_image

# the solve's rigid motions per body, built per stage by the coupling: V, W the body's velocity
# and spin before the stage's impulse, V0, W0 at the step's start (about its mass centre), C
# its mobility rho_f M^-1 (nb, 6, 6: translation, rotation; zero for held velocities), K the
# masses over rho_f in the free directions, free6 those directions, label each particle's
# body, offset each particle's centre from its body's mass centre
StageMotion = namedtuple("StageMotion", "V W V0 W0 C K free6 label offset")

# label each particle's body, shared whether that body has other members too
Bodies = namedtuple("Bodies", "label count offset mass inertia pairs shared")


def contact_core(pairs, n, k):
    """The k-core of the contact graph (Seidman 1983): the particles left with at least k
    links among themselves once those with fewer are taken away, over and over; (n,) bool."""
    alive = np.ones(n, bool)
    while k > 1 and len(pairs):
        both = alive[pairs[:, 0]] & alive[pairs[:, 1]]
        deg = np.bincount(pairs[both].ravel(), minlength=n)
        weak = alive & (deg < k)
        if not weak.any():
            break
        alive &= ~weak
    return alive


def find_bodies(position, radius, joinable, pairs, gap, lengths, periodic, mass, inertia,
                core=1):
    """Bodies of the particles: the connected sets of ``joinable`` particles linked by
    ``pairs`` (particle indices) whose surface gap is below ``gap`` times the smaller radius,
    taken from the ``core``-core of those links (the particles left with at least ``core``
    touching neighbours among themselves) with the particles that touch it; every other
    particle a body of its own. ``mass`` and ``inertia`` (n,) per particle (with their virtual
    masses): offsets from the body's mass centre (unwrapped across periodic sides along the
    links), body mass (nb,) and inertia tensor about the centre (nb, 3, 3)."""
    n = len(position)
    pairs = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        d = minimum_image(position[j] - position[i], lengths, periodic)
        h = np.linalg.norm(d, axis=1) - radius[i] - radius[j]
        keep = (h < gap * np.minimum(radius[i], radius[j])) & joinable[i] & joinable[j] & (i != j)
        pairs = pairs[keep]
        alive = contact_core(pairs, n, core)
        # the core's links, and those of particles it holds by fewer (at its surface)
        pairs = pairs[alive[pairs[:, 0]] | alive[pairs[:, 1]]]
    count, label = n, np.arange(n)
    rel = np.zeros((n, 3))
    if len(pairs):
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                           shape=(n, n)).tocsr()
        count, label = connected_components(graph, directed=False)
        first = np.full(count, -1)
        first[label[::-1]] = np.arange(n)[::-1]
        for root in first[np.bincount(label, minlength=count) > 1]:
            order, pred = breadth_first_order(graph, root, directed=False)
            for k in order[1:]:  # along the links: each step well under half a period
                p = pred[k]
                rel[k] = rel[p] + minimum_image(position[k] - position[p], lengths, periodic)
    m = np.bincount(label, mass, count)
    centre = np.stack([np.bincount(label, mass * rel[:, a], count) for a in range(3)], 1)
    offset = rel - (centre / m[:, None])[label]
    o2 = np.sum(offset**2, axis=1)
    eye = np.eye(3)
    per = (inertia + mass * o2)[:, None, None] * eye - mass[:, None, None] * \
        offset[:, :, None] * offset[:, None, :]
    body_inertia = np.zeros((count, 3, 3))
    np.add.at(body_inertia, label, per)
    shared = (np.bincount(label, minlength=count) > 1)[label]
    return Bodies(label, count, offset, m, body_inertia, pairs, shared)


def body_sums(b: Bodies, force, torque):
    """Force and torque (about each body's mass centre) summed over the members, (nb, 3)."""
    f = np.stack([np.bincount(b.label, force[:, a], b.count) for a in range(3)], 1)
    tq = torque + np.cross(b.offset, force)
    t = np.stack([np.bincount(b.label, tq[:, a], b.count) for a in range(3)], 1)
    return f, t


def body_velocities(b: Bodies, mass, inertia, velocity, spin):
    """The bodies' velocity and spin from their members' momenta (nb, 3) each."""
    f, t = body_sums(b, mass[:, None] * velocity, inertia[:, None] * spin)
    return f / b.mass[:, None], np.linalg.solve(b.inertia, t[:, :, None])[:, :, 0]


def member_velocities(b: Bodies, V, W):
    """Each particle's velocity and spin in its body's rigid motion."""
    return V[b.label] + np.cross(W[b.label], b.offset), W[b.label].copy()
