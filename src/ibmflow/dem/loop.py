"""Template of the compiled DEM loop; ``codegen`` appends the combined ``pair_force`` and compiles.

Sub-steps are velocity Verlet (kick-drift-kick). The forces of a sub-step are evaluated at the
new positions with velocities predicted to the end of the step, v + dt/2 a_old (second order
for the dashpot terms, where the half-step velocity alone is first order). Fixed particles do
not move; lateral-fixed ones keep only their flow-axis velocity component. The Verlet list
(pairs within the interaction reach plus a skin) is rebuilt when a particle has moved more than
half the skin; contact history is carried across rebuilds by pair key. At every eighth rebuild
(and the first) the spheres are renumbered in cell order, so that a sphere's neighbours lie
near it in memory whatever order the particles came in.

One sweep over the particles per sub-step does the closing kick of the previous sub-step and
the opening kick of this one (the same force, so the same numbers as two sweeps), the drift, the
predicted velocity, the largest speed and the wall forces (which start the force sums); then one
sweep over the pairs adds the pair forces.

This file is read as text by ``ibmflow.dem.codegen``; the names below are placeholders that the
generated module redefines.
"""

import math

import numpy as np
from numba import njit

from ibmflow.box import near, wall_gap
from ibmflow.dem.history import carry_history, remap_history
from ibmflow.particles.motion import FIXED, constrained
from ibmflow.particles.neighbours import neighbour_rows, sorted_neighbours

HAS_MODELS = False
pair_force = None
# renumber at every so many rebuilds: a rebuild comes when the fastest sphere has moved half
# the skin, so the cell order of the others changes little in between
RENUMBER_EVERY = 8

# The sweeps and the wall forces they call allocate nothing: compiled without numba's reference
# counting, which otherwise costs an atomic increment and decrement of each model's parameter
# array and of the history per pair, wall and model (numba's private option; ignored where it
# does not exist; tests/test_architecture.py checks that it took effect).
try:
    from numba.core.cpu import CPUTargetOptions

    NO_REFCOUNT = {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}
except ImportError:  # pragma: no cover
    NO_REFCOUNT = {}


@njit(cache=True, **NO_REFCOUNT)
def _wall_force(P, wl, h, ri, mass, vx, vy, vz, wx, wy, wz, wall_vel, wall_hist, k, dt):
    """Force and torque of wall wl (2 axis + side) at gap h on a sphere of radius ri moving at
    (vx, vy, vz), spinning at (wx, wy, wz)."""
    a = wl // 2
    sgn = 1.0 - 2.0 * (wl % 2)  # normal from the wall into the box
    nx = sgn if a == 0 else 0.0
    ny = sgn if a == 1 else 0.0
    nz = sgn if a == 2 else 0.0
    wx *= ri
    wy *= ri
    wz *= ri
    ux = vx - wall_vel[wl, 0] - (wy * nz - wz * ny)
    uy = vy - wall_vel[wl, 1] - (wz * nx - wx * nz)
    uz = vz - wall_vel[wl, 2] - (wx * ny - wy * nx)
    fx, fy, fz = pair_force(P, h, nx, ny, nz, ux, uy, uz, ri, mass, dt, wall_hist, k)
    return (fx, fy, fz,
            -ri * (ny * fz - nz * fy), -ri * (nz * fx - nx * fz), -ri * (nx * fy - ny * fx))


@njit(cache=True, **NO_REFCOUNT)
def _wall_forces(i, pos, vp, wp, radius, invm, P, lengths, walls, wall_vel, wall_hist, cut, dt,
                 fc, tc):
    """Set fc[i], tc[i] to the forces of the walls on sphere i (zero if none reaches it).

    The same as the wall part of ``_sweep``, which inlines it (a call with this many array
    arguments per particle costs more than the work). Sphere i's history with walls[w] is row
    i * len(walls) + w of wall_hist."""
    fx = fy = fz = tx = ty = tz = 0.0
    ri = radius[i]
    nw = walls.shape[0]
    for w in range(nw):
        wl = walls[w]
        a = wl // 2
        gap = wall_gap(pos[i, a], ri, lengths[a], wl)
        k = i * nw + w
        if gap > cut:
            for q in range(wall_hist.shape[1]):
                if wall_hist[k, q] != 0.0:
                    wall_hist[k, q] = 0.0
            continue
        gx, gy, gz, sx, sy, sz = _wall_force(P, wl, gap, ri, 1.0 / invm[i], vp[i, 0], vp[i, 1],
                                             vp[i, 2], wp[i, 0], wp[i, 1], wp[i, 2], wall_vel,
                                             wall_hist, k, dt)
        fx += gx
        fy += gy
        fz += gz
        tx += sx
        ty += sy
        tz += sz
    fc[i, 0] = fx
    fc[i, 1] = fy
    fc[i, 2] = fz
    tc[i, 0] = tx
    tc[i, 1] = ty
    tc[i, 2] = tz


@njit(cache=True, **NO_REFCOUNT)
def _pair_forces(num, vel, omg, box, P, pairs, rows, hist, cut, dt):
    """Add the force and torque of every listed pair within reach to num.fc, num.tc, at the
    velocities ``vel``, ``omg`` (the current ones, or those predicted to the sub-step's end).

    The pairs of sphere i are pairs[rows[i]:rows[i + 1]] (a half list, j > i); i's sums are
    kept in registers over its row."""
    pos, radius, invm, fc, tc = num.x, num.radius, num.invm, num.fc, num.tc
    lengths, periodic = box.lengths, box.periodic
    lx, ly, lz = lengths[0], lengths[1], lengths[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    nh = hist.shape[1]
    for i in range(pos.shape[0]):
        m0 = rows[i]
        m1 = rows[i + 1]
        if m0 == m1:
            continue
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        uxi, uyi, uzi = vel[i, 0], vel[i, 1], vel[i, 2]
        ri = radius[i]
        oxi, oyi, ozi = ri * omg[i, 0], ri * omg[i, 1], ri * omg[i, 2]
        mi = invm[i]
        sfx = sfy = sfz = 0.0
        scx = scy = scz = 0.0
        for m in range(m0, m1):
            j = pairs[m, 1]
            wi = mi + invm[j]
            if wi == 0.0:
                continue
            dx = near(xi - pos[j, 0], lx, px)
            dy = near(yi - pos[j, 1], ly, py)
            dz = near(zi - pos[j, 2], lz, pz)
            rj = radius[j]
            reach = ri + rj + cut
            d2 = dx * dx + dy * dy + dz * dz
            if d2 > reach * reach:
                for q in range(nh):
                    hist[m, q] = 0.0
                continue
            dist = math.sqrt(d2)
            inv = 1.0 / dist
            nx = dx * inv
            ny = dy * inv
            nz = dz * inv
            wx = oxi + rj * omg[j, 0]
            wy = oyi + rj * omg[j, 1]
            wz = ozi + rj * omg[j, 2]
            vx = uxi - vel[j, 0] - (wy * nz - wz * ny)
            vy = uyi - vel[j, 1] - (wz * nx - wx * nz)
            vz = uzi - vel[j, 2] - (wx * ny - wy * nx)
            fx, fy, fz = pair_force(P, dist - ri - rj, nx, ny, nz, vx, vy, vz,
                                    ri * rj / (ri + rj), 1.0 / wi, dt, hist, m)
            sfx += fx
            sfy += fy
            sfz += fz
            fc[j, 0] -= fx
            fc[j, 1] -= fy
            fc[j, 2] -= fz
            # torques -r n x F on both spheres (seed eq. 87)
            cx = ny * fz - nz * fy
            cy = nz * fx - nx * fz
            cz = nx * fy - ny * fx
            scx += cx
            scy += cy
            scz += cz
            tc[j, 0] -= rj * cx
            tc[j, 1] -= rj * cy
            tc[j, 2] -= rj * cz
        fc[i, 0] += sfx
        fc[i, 1] += sfy
        fc[i, 2] += sfz
        tc[i, 0] -= ri * scx
        tc[i, 1] -= ri * scy
        tc[i, 2] -= ri * scz


@njit(cache=True)
def evaluate(num, box, P, pairs, rows, hist, wall_hist, cut, dt):
    """Contact forces and torques of every wall and every listed pair into num.fc, num.tc
    (records: ``ibmflow.dem.records``)."""
    pos, vel, omg, radius, invm, fc, tc = num.x, num.v, num.w, num.radius, num.invm, num.fc, num.tc
    lengths, periodic, walls, wall_vel = box
    fc[:] = 0.0
    tc[:] = 0.0
    if not HAS_MODELS:
        return
    for i in range(pos.shape[0]):
        if invm[i] != 0.0:
            _wall_forces(i, pos, vel, omg, radius, invm, P, lengths, walls, wall_vel, wall_hist,
                         cut, dt, fc, tc)
    _pair_forces(num, vel, omg, box, P, pairs, rows, hist, cut, dt)


@njit(cache=True, **NO_REFCOUNT)
def _sweep(close, dt, num, box, loads, P, wall_hist, cut):
    """Closing kick (if ``close``), opening kick, drift, predicted velocity, wall forces.

    aext, bext: external linear and angular accelerations, one row per sphere or one for all.
    relax: the half-step kick of dv/dt = a - gamma v as v <- E v + G a (E = exp(-gamma dt/2),
    G = (1 - E)/gamma; E = 1, G = dt/2 without drag), columns E, G for translation and for
    rotation, one row per sphere or one for all. Returns the largest squared drift speed."""
    pos, vel, omg, radius, invm, invi, constraint = num.x, num.v, num.w, num.radius, num.invm, \
        num.invi, num.constraint
    fc, tc, vp, wp = num.fc, num.tc, num.vp, num.wp
    lengths, periodic, walls, wall_vel = box
    flow_axis, aext, bext, relax = loads
    v2max = 0.0
    nw = walls.shape[0]
    one = aext.shape[0] == 1
    onerel = relax.shape[0] == 1
    for i in range(pos.shape[0]):
        con = constraint[i]
        if con == FIXED:
            for a in range(3):
                vp[i, a] = vel[i, a]
                wp[i, a] = omg[i, a]
            if HAS_MODELS:
                fc[i, 0] = fc[i, 1] = fc[i, 2] = 0.0
                tc[i, 0] = tc[i, 1] = tc[i, 2] = 0.0
            continue
        mi = invm[i]
        ii = invi[i]
        e = 0 if one else i
        q = 0 if onerel else i
        ev, gv, ew, gw = relax[q, 0], relax[q, 1], relax[q, 2], relax[q, 3]
        v2 = 0.0
        for a in range(3):
            ga = gv * (fc[i, a] * mi + aext[e, a])
            ta = gw * (tc[i, a] * ii + bext[e, a])
            v = vel[i, a]
            w = omg[i, a]
            if close:
                v = constrained(ev * v + ga, con, a, flow_axis)
                w = ew * w + ta
            v = constrained(ev * v + ga, con, a, flow_axis)
            w = ew * w + ta
            vel[i, a] = v
            omg[i, a] = w
            v2 += v * v
            x = pos[i, a] + dt * v
            la = lengths[a]
            if periodic[a] and (x < 0.0 or x >= la):
                x -= la * math.floor(x / la)
            pos[i, a] = x
            vp[i, a] = constrained(ev * v + ga, con, a, flow_axis)
            wp[i, a] = ew * w + ta
        v2max = max(v2max, v2)
        if HAS_MODELS:  # wall forces start the force sums (_wall_forces, inlined)
            fx = fy = fz = tx = ty = tz = 0.0
            ri = radius[i]
            for w in range(nw):
                wl = walls[w]
                a = wl // 2
                gap = wall_gap(pos[i, a], ri, lengths[a], wl)
                k = i * nw + w
                if gap > cut:
                    for q in range(wall_hist.shape[1]):
                        if wall_hist[k, q] != 0.0:
                            wall_hist[k, q] = 0.0
                    continue
                gx, gy, gz, sx, sy, sz = _wall_force(P, wl, gap, ri, 1.0 / mi, vp[i, 0],
                                                     vp[i, 1], vp[i, 2], wp[i, 0], wp[i, 1],
                                                     wp[i, 2], wall_vel, wall_hist, k, dt)
                fx += gx
                fy += gy
                fz += gz
                tx += sx
                ty += sy
                tz += sz
            fc[i, 0] = fx
            fc[i, 1] = fy
            fc[i, 2] = fz
            tc[i, 0] = tx
            tc[i, 1] = ty
            tc[i, 2] = tz
    return v2max


@njit(cache=True)
def _kick(num, loads):
    """The closing half kick (``relax`` as in ``_sweep``)."""
    vel, omg, fc, tc, invm, invi, constraint = num.v, num.w, num.fc, num.tc, num.invm, num.invi, \
        num.constraint
    flow_axis, aext, bext, relax = loads
    one = aext.shape[0] == 1
    onerel = relax.shape[0] == 1
    for i in range(vel.shape[0]):
        con = constraint[i]
        if con == FIXED:
            continue
        e = 0 if one else i
        q = 0 if onerel else i
        for a in range(3):
            v = relax[q, 0] * vel[i, a] + relax[q, 1] * (fc[i, a] * invm[i] + aext[e, a])
            vel[i, a] = constrained(v, con, a, flow_axis)
            omg[i, a] = relax[q, 2] * omg[i, a] + relax[q, 3] * (tc[i, a] * invi[i] + bext[e, a])


@njit(cache=True)
def _max_displacement(pos, ref_pos, lengths, periodic):
    d2max = 0.0
    for i in range(pos.shape[0]):
        d2 = 0.0
        for a in range(3):
            d = near(pos[i, a] - ref_pos[i, a], lengths[a], periodic[a])
            d2 += d * d
        d2max = max(d2max, d2)
    return math.sqrt(d2max)


@njit(cache=True)
def _permute(a, order):
    """a[s] = a[order[s]] along the first axis, in place."""
    tmp = a.copy()
    for s in range(order.shape[0]):
        a[s] = tmp[order[s]]


@njit(cache=True)
def rebuild(renumber, num, loads, box, wall_hist, ref_pos, pairs, hist, reach):
    """New Verlet list; with ``renumber``, the spheres renumbered in cell order first (so that
    neighbours are near in memory): every per-sphere array is permuted alike, perm (number ->
    particle) with them, and the contact history follows its pairs. Returns the pairs, rows
    and history."""
    perm, x, v, w, radius, invm, invi, constraint, fc, tc, vp, wp = num
    flow_axis, aext, bext, relax = loads
    lengths, periodic = box.lengths, box.periodic
    n = x.shape[0]
    if not renumber:
        new, rows = neighbour_rows(x, radius, lengths, periodic, reach)
        hist = remap_history(pairs, hist, new, n)
        ref_pos[:] = x
        return new, rows, hist
    new, rows, order = sorted_neighbours(x, radius, lengths, periodic, reach)
    rel = np.empty(n, np.int64)
    for s in range(n):
        rel[order[s]] = s
    hist = carry_history(pairs, hist, rel, new, n)
    for a in (x, v, w, fc, tc, vp, wp):
        _permute(a, order)
    for a in (radius, invm, invi):
        _permute(a, order)
    _permute(constraint, order)
    _permute(perm, order)
    for a in (aext, bext, relax):  # rows per sphere (one row: the same for all)
        if a.shape[0] == n:
            _permute(a, order)
    if wall_hist.size > 0:
        _permute(wall_hist.reshape((n, wall_hist.size // n)), order)
    ref_pos[:] = x
    return new, rows, hist


@njit(cache=True)
def advance(nsub, dt, spheres, num, box, loads, tracking, P, pairs, rows, hist, skin, cut):
    """nsub velocity-Verlet sub-steps of dt; returns the (possibly rebuilt) pairs, rows, history.

    The sub-steps run on copies numbered in cell order (``num``: x, v, w, fc, tc and the
    per-sphere constants; particle perm[k] is number k), gathered from the ``spheres`` at the
    start and scattered back with the contact forces at the end. counters[0] counts the
    neighbour-list rebuilds, counters[1] those since the last renumbering. track[0] bounds the
    largest displacement since the last rebuild (sum of dt max|v| over the steps); only when it
    passes skin/2 is the displacement measured against ref_pos, and the list rebuilt if that
    passes too (the same steps as measuring every step)."""
    pos_u, vel_u, omg_u, fc_u, tc_u = spheres
    perm, x, v, w, radius, invm, invi, constraint, fc, tc, vp, wp = num
    lengths, periodic = box.lengths, box.periodic
    wall_hist, ref_pos, counters, track = tracking
    for k in range(x.shape[0]):
        x[k], v[k], w[k] = pos_u[perm[k]], vel_u[perm[k]], omg_u[perm[k]]
    for step in range(nsub):
        v2max = _sweep(step > 0, dt, num, box, loads, P, wall_hist, cut)
        if HAS_MODELS:
            track[0] += dt * math.sqrt(v2max)
            if 2.0 * track[0] > skin:
                track[0] = _max_displacement(x, ref_pos, lengths, periodic)
                if 2.0 * track[0] > skin:
                    counters[0] += 1
                    counters[1] += 1
                    renumber = counters[1] >= RENUMBER_EVERY
                    if renumber:
                        counters[1] = 0
                    pairs, rows, hist = rebuild(renumber, num, loads, box, wall_hist, ref_pos,
                                                pairs, hist, cut + skin)
                    track[0] = 0.0
            _pair_forces(num, vp, wp, box, P, pairs, rows, hist, cut, dt)
    _kick(num, loads)
    for k in range(x.shape[0]):
        pos_u[perm[k]], vel_u[perm[k]], omg_u[perm[k]] = x[k], v[k], w[k]
        fc_u[perm[k]], tc_u[perm[k]] = fc[k], tc[k]
    return pairs, rows, hist
