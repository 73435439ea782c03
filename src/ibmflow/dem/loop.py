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

This file and ``pairs.py`` (the pair sweeps) are read as text by ``ibmflow.dem.codegen``; the
names below are placeholders that the generated module redefines.
"""

import math

import numpy as np
from numba import njit, prange

from ibmflow.box import near, wall_gap
from ibmflow.dem.history import carry_history, remap_history
from ibmflow.particles.motion import FIXED, constrained
from ibmflow.particles.neighbours import neighbour_rows, sorted_neighbours

HAS_MODELS = False
pair_force = None
# renumber at every so many rebuilds (the cell order changes little in between)
RENUMBER_EVERY = 8

# The sweeps and the wall forces they call allocate nothing: compiled without numba's reference
# counting (an atomic increment and decrement of each model's parameters and history per pair,
# wall and model; numba's private option, ignored where it does not exist; checked by
# tests/test_architecture.py).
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
    arguments per particle costs more than the work). Sphere i's history with walls[w] is row i * len(walls) + w of wall_hist."""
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
    fc[i, 0], fc[i, 1], fc[i, 2] = fx, fy, fz
    tc[i, 0], tc[i, 1], tc[i, 2] = tx, ty, tz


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


def _sweep_spheres(close, dt, num, box, loads, P, wall_hist, cut, v2, gather, rows, cols, colpairs,
                   terms, active):
    """Closing kick (if ``close``), opening kick, drift, predicted velocity, wall forces; with
    ``gather``, each sphere first adds the last sub-step's pair terms (``gather_sphere``). Compiled
    twice: ``_sweep`` (serial), ``_sweep_threads`` (spheres in parallel, each on its own rows).

    aext, bext: external linear and angular accelerations, one row per sphere or one for all.
    relax: the half-step kick of dv/dt = a - gamma v as v <- E v + G a (E = exp(-gamma dt/2),
    G = (1 - E)/gamma; E = 1, G = dt/2 without drag), columns E, G for translation and rotation,
    one row per sphere or one for all. v2[i]: sphere i's squared drift speed. The arrays are
    unpacked first: taken from the records in a parallel loop, numba lost their writes."""
    pos, vel, omg, radius, invm, invi = num.x, num.v, num.w, num.radius, num.invm, num.invi
    constraint = num.constraint
    fc, tc, vp, wp, work, dxp = num.fc, num.tc, num.vp, num.wp, num.work, num.dxp
    lengths, periodic, walls, wall_vel = box
    flow_axis, aext, bext, relax = loads
    nw = walls.shape[0]
    es = 0 if aext.shape[0] == 1 else 1  # one row for all, or one per sphere
    qs = 0 if relax.shape[0] == 1 else 1
    imp = work.shape[1] > 2  # columns 2:8 only where a fluid step lags the contact force
    for i in prange(pos.shape[0]):
        if gather:
            gather_sphere(i, radius, fc, tc, rows, cols, colpairs, terms, active)
        con = constraint[i]
        wk = 0.0
        vv = 0.0
        if con == FIXED:
            for a in range(3):
                vp[i, a] = vel[i, a]
                wp[i, a] = omg[i, a]
            if HAS_MODELS:
                fc[i, 0] = fc[i, 1] = fc[i, 2] = 0.0
                tc[i, 0] = tc[i, 1] = tc[i, 2] = 0.0
        else:
            mi = invm[i]
            ii = invi[i]
            e = i * es
            q = i * qs
            ev, gv, ew, gw = relax[q, 0], relax[q, 1], relax[q, 2], relax[q, 3]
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
                vv += v * v
                if imp:  # the kicks' impulse (the fluid step's lagged contact force)
                    work[i, 2 + a] += (1.0 if close else 0.5) * fc[i, a]
                    work[i, 5 + a] += (1.0 if close else 0.5) * tc[i, a]
                # contact work, trapezoidal over each drift: (C_n + C_n+1) / 2 . dx_n
                if close:
                    wk += 0.5 * (fc[i, a] * dxp[i, a] + tc[i, a] * dxp[i, 3 + a])
                dxp[i, a] = dt * v
                dxp[i, 3 + a] = dt * w
                wk += 0.5 * (fc[i, a] * dxp[i, a] + tc[i, a] * dxp[i, 3 + a])
                x = pos[i, a] + dt * v
                la = lengths[a]
                if periodic[a] and (x < 0.0 or x >= la):
                    x -= la * math.floor(x / la)
                pos[i, a] = x
                vp[i, a] = constrained(ev * v + ga, con, a, flow_axis)
                wp[i, a] = ew * w + ta
            if HAS_MODELS:  # wall forces start the force sums (_wall_forces, inlined)
                fx = fy = fz = tx = ty = tz = 0.0
                ri = radius[i]
                for iw in range(nw):
                    wl = walls[iw]
                    ax = wl // 2
                    gap = wall_gap(pos[i, ax], ri, lengths[ax], wl)
                    k = i * nw + iw
                    if gap > cut:
                        for qh in range(wall_hist.shape[1]):
                            if wall_hist[k, qh] != 0.0:
                                wall_hist[k, qh] = 0.0
                        continue
                    gx, gy, gz, sx, sy, sz = _wall_force(P, wl, gap, ri, 1.0 / mi, vp[i, 0],
                                                         vp[i, 1], vp[i, 2], wp[i, 0], wp[i, 1],
                                                         wp[i, 2], wall_vel, wall_hist, k, dt)
                    fx += gx
                    fy += gy
                    fz += gz
                    work[i, 1] += dt * (gx * wall_vel[wl, 0] + gy * wall_vel[wl, 1]
                                        + gz * wall_vel[wl, 2])
                    tx += sx
                    ty += sy
                    tz += sz
                fc[i, 0] = fx
                fc[i, 1] = fy
                fc[i, 2] = fz
                tc[i, 0] = tx
                tc[i, 1] = ty
                tc[i, 2] = tz
            work[i, 0] += wk
        v2[i] = vv


_sweep = njit(cache=True, **NO_REFCOUNT)(_sweep_spheres)
_sweep_threads = njit(cache=True, parallel=True, **NO_REFCOUNT)(_sweep_spheres)


@njit(cache=True)
def _kick(num, loads):
    """The closing half kick (``relax`` as in ``_sweep``); the last drift's work, the impulse."""
    vel, omg, fc, tc, invm, invi, constraint = num.v, num.w, num.fc, num.tc, num.invm, num.invi, \
        num.constraint
    work, dxp = num.work, num.dxp
    flow_axis, aext, bext, relax = loads
    es = 0 if aext.shape[0] == 1 else 1
    qs = 0 if relax.shape[0] == 1 else 1
    imp = work.shape[1] > 2
    for i in range(vel.shape[0]):
        con = constraint[i]
        if con == FIXED:
            continue
        e = i * es
        q = i * qs
        for a in range(3):
            work[i, 0] += 0.5 * (fc[i, a] * dxp[i, a] + tc[i, a] * dxp[i, 3 + a])
            if imp:
                work[i, 2 + a] += 0.5 * fc[i, a]
                work[i, 5 + a] += 0.5 * tc[i, a]
            dxp[i, a] = dxp[i, 3 + a] = 0.0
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
    perm, x, v, w, radius, invm, invi, constraint, fc, tc, vp, wp, work, dxp = num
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
    for a in (x, v, w, fc, tc, vp, wp, work, dxp):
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
def _check_list(dt, v2, num, loads, box, tracking, pairs, rows, hist, skin, cut):
    """The Verlet list's bookkeeping after a sweep: counters[0] counts the rebuilds, [1] those
    since the last renumbering; track[0] bounds the displacement since the last rebuild (sum of
    dt max|v|); past skin/2 the displacement is measured against ref_pos, and past it too the list
    is rebuilt. Returns the pairs, rows and history, and whether they are new."""
    wall_hist, ref_pos, counters, track = tracking
    v2max = 0.0
    for i in range(v2.shape[0]):
        v2max = max(v2max, v2[i])
    track[0] += dt * math.sqrt(v2max)
    if 2.0 * track[0] > skin:
        track[0] = _max_displacement(num.x, ref_pos, box.lengths, box.periodic)
        if 2.0 * track[0] > skin:
            counters[0] += 1
            counters[1] += 1
            renumber = counters[1] >= RENUMBER_EVERY
            if renumber:
                counters[1] = 0
            pairs, rows, hist = rebuild(renumber, num, loads, box, wall_hist, ref_pos, pairs, hist,
                                        cut + skin)
            track[0] = 0.0
            return pairs, rows, hist, True
    return pairs, rows, hist, False


@njit(cache=True)
def _gather(spheres, num):
    pos_u, vel_u, omg_u, _, _ = spheres
    perm, x, v, w = num.perm, num.x, num.v, num.w
    for k in range(x.shape[0]):
        x[k], v[k], w[k] = pos_u[perm[k]], vel_u[perm[k]], omg_u[perm[k]]


@njit(cache=True)
def _scatter(spheres, num):
    pos_u, vel_u, omg_u, fc_u, tc_u = spheres
    perm, x, v, w, fc, tc = num.perm, num.x, num.v, num.w, num.fc, num.tc
    for k in range(x.shape[0]):
        pos_u[perm[k]], vel_u[perm[k]], omg_u[perm[k]] = x[k], v[k], w[k]
        fc_u[perm[k]], tc_u[perm[k]] = fc[k], tc[k]


@njit(cache=True)
def advance(nsub, dt, spheres, num, box, loads, tracking, P, pairs, rows, hist, skin, cut):
    """nsub velocity-Verlet sub-steps of dt; returns the (possibly rebuilt) pairs, rows, history.

    The sub-steps run on copies numbered in cell order (``num``: x, v, w, fc, tc and the
    per-sphere constants; particle perm[k] is number k), gathered from the ``spheres`` at the
    start and scattered back with the contact forces at the end; the list is checked after
    every sweep (``_check_list``)."""
    _gather(spheres, num)
    wall_hist = tracking.wall_hist
    v2 = np.empty(num.x.shape[0])
    z2 = np.zeros((0, 6))
    z1 = np.zeros(0, np.uint8)
    for step in range(nsub):
        _sweep(step > 0, dt, num, box, loads, P, wall_hist, cut, v2, False, rows, rows, rows, z2,
               z1)  # nothing to gather: the pair sweep adds its forces itself
        if HAS_MODELS:
            pairs, rows, hist, _ = _check_list(dt, v2, num, loads, box, tracking, pairs, rows,
                                               hist, skin, cut)
            _pair_forces(num, num.vp, num.wp, box, P, pairs, rows, hist, cut, dt)
    _kick(num, loads)
    _scatter(spheres, num)
    return pairs, rows, hist


@njit(cache=True)
def advance_threads(nsub, dt, spheres, num, box, loads, tracking, P, pairs, rows, hist, skin,
                    cut):
    """``advance`` with the pairs and the sweep in parallel, the same trajectories to the bit:
    every pair's terms (``_pair_terms``), then in the next sub-step's sweep each sphere
    gathers its own (``_sweep_threads``). For a loop with interaction models."""
    _gather(spheres, num)
    wall_hist = tracking.wall_hist
    v2 = np.empty(num.x.shape[0])
    cols, colpairs = columns(pairs, num.x.shape[0])
    terms = np.empty((pairs.shape[0], 6))
    active = np.empty(pairs.shape[0], np.uint8)
    for step in range(nsub):
        _sweep_threads(step > 0, dt, num, box, loads, P, wall_hist, cut, v2, step > 0, rows,
                       cols, colpairs, terms, active)
        pairs, rows, hist, new = _check_list(dt, v2, num, loads, box, tracking, pairs, rows,
                                             hist, skin, cut)
        if new:
            cols, colpairs = columns(pairs, num.x.shape[0])
            terms = np.empty((pairs.shape[0], 6))
            active = np.empty(pairs.shape[0], np.uint8)
        _pair_terms(num, num.vp, num.wp, box, P, pairs, rows, hist, cut, dt, terms, active)
    if nsub > 0:
        _gather_pairs(num, rows, cols, colpairs, terms, active)
    _kick(num, loads)
    _scatter(spheres, num)
    return pairs, rows, hist
