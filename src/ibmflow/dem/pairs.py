"""The pair sweeps of the compiled DEM loop (a template joined after ``loop.py`` by
``ibmflow.dem.codegen``; ``pair_force`` is the generated sum over the models).

Serial (one thread): one pass over the half Verlet list, sphere i's sums in registers over its
row. Parallel: the rows in parallel write every pair's force and torque arm into one array
(each pair and its history belong to one row), then every sphere gathers its terms in the
serial loop's order, so the forces, and the trajectories, are the serial loop's to the bit at
any thread count.
"""

import math

import numpy as np
from numba import njit, prange

from ibmflow.box import near
from ibmflow.dem.loop import NO_REFCOUNT

pair_force = None


@njit(cache=True, **NO_REFCOUNT)
def _pair_forces(num, vel, omg, box, P, pairs, rows, hist, cut, dt):
    """Add the force and torque of every listed pair within reach to num.fc, num.tc, at the
    velocities ``vel``, ``omg`` (the current ones, or those predicted to the sub-step's end).

    The pairs of sphere i are pairs[rows[i]:rows[i + 1]] (a half list, j > i); i's sums
    are kept in registers over its row."""
    pos, radius, invm, fc, tc = num.x, num.radius, num.invm, num.fc, num.tc
    lengths, periodic = box.lengths, box.periodic
    lx, ly, lz = lengths[0], lengths[1], lengths[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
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
                for q in range(hist.shape[1]):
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


@njit(cache=True, parallel=True, **NO_REFCOUNT)
def _pair_terms(num, vel, omg, box, P, pairs, rows, hist, cut, dt, terms, active):
    """The pair loop of ``_pair_forces`` with rows in parallel (each pair and its history are
    touched by one row only): every listed pair's force and n x F into terms[m], active[m] = 1
    where it was evaluated. ``_gather_pairs`` then sums them per sphere in the serial order.
    The contact is written out as in ``_pair_forces`` (a shared inlined helper added 10 s of
    compilation per combination of models); tests/test_dem_parallel.py holds the two to the
    bit."""
    pos, radius, invm = num.x, num.radius, num.invm
    lengths, periodic = box.lengths, box.periodic
    lx, ly, lz = lengths[0], lengths[1], lengths[2]
    px, py, pz = periodic[0], periodic[1], periodic[2]
    for i in prange(pos.shape[0]):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        uxi, uyi, uzi = vel[i, 0], vel[i, 1], vel[i, 2]
        ri = radius[i]
        oxi, oyi, ozi = ri * omg[i, 0], ri * omg[i, 1], ri * omg[i, 2]
        mi = invm[i]
        for m in range(rows[i], rows[i + 1]):
            active[m] = 0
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
                for q in range(hist.shape[1]):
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
            active[m] = 1
            terms[m, 0] = fx
            terms[m, 1] = fy
            terms[m, 2] = fz
            terms[m, 3] = ny * fz - nz * fy
            terms[m, 4] = nz * fx - nx * fz
            terms[m, 5] = nx * fy - ny * fx


@njit(cache=True, inline="always")
def _row_sum(j, rows, terms, active, fc, tc, rg):
    """Sphere j's own row of the half list, summed in list order and added once (as the serial
    loop adds it when it reaches row j)."""
    g0 = rows[j]
    g1 = rows[j + 1]
    if g1 > g0:  # (one exit: inlined into parallel loops)
        sfx = sfy = sfz = 0.0
        scx = scy = scz = 0.0
        for mg in range(g0, g1):
            if active[mg]:
                sfx += terms[mg, 0]
                sfy += terms[mg, 1]
                sfz += terms[mg, 2]
                scx += terms[mg, 3]
                scy += terms[mg, 4]
                scz += terms[mg, 5]
        fc[j, 0] += sfx
        fc[j, 1] += sfy
        fc[j, 2] += sfz
        tc[j, 0] -= rg * scx
        tc[j, 1] -= rg * scy
        tc[j, 2] -= rg * scz


@njit(cache=True, inline="always")
def gather_sphere(j, radius, fc, tc, rows, cols, colpairs, terms, active):
    """Add sphere j's pair terms to fc[j], tc[j] in the order the serial loop adds them: the
    pairs (i, j), i < j, in list order, then its own row's sum. The arrays come unpacked: taken
    from the record inside a parallel loop, numba lost their writes."""
    rg = radius[j]
    for qg in range(cols[j], cols[j + 1]):
        mg = colpairs[qg]
        if active[mg]:
            fc[j, 0] -= terms[mg, 0]
            fc[j, 1] -= terms[mg, 1]
            fc[j, 2] -= terms[mg, 2]
            tc[j, 0] -= rg * terms[mg, 3]
            tc[j, 1] -= rg * terms[mg, 4]
            tc[j, 2] -= rg * terms[mg, 5]
    _row_sum(j, rows, terms, active, fc, tc, rg)


@njit(cache=True, parallel=True, **NO_REFCOUNT)
def _gather_pairs(num, rows, cols, colpairs, terms, active):
    """Every sphere's pair terms into num.fc, num.tc (``gather_sphere``), spheres in parallel:
    the serial loop's forces to the bit, whatever the thread count."""
    radius, fc, tc = num.radius, num.fc, num.tc
    for j in prange(radius.shape[0]):
        gather_sphere(j, radius, fc, tc, rows, cols, colpairs, terms, active)


@njit(cache=True)
def columns(pairs, n):
    """The list by its second sphere: colpairs[cols[j]:cols[j + 1]] are the pairs (i, j), in
    list order."""
    cols = np.zeros(n + 1, np.int64)
    for m in range(pairs.shape[0]):
        cols[pairs[m, 1] + 1] += 1
    for j in range(n):
        cols[j + 1] += cols[j]
    fill = cols[:-1].copy()
    colpairs = np.empty(pairs.shape[0], np.int64)
    for m in range(pairs.shape[0]):
        j = pairs[m, 1]
        colpairs[fill[j]] = m
        fill[j] += 1
    return cols, colpairs
