"""Template of the compiled DEM loop; ``codegen`` appends the combined ``pair_force`` and compiles.

Sub-steps are velocity Verlet (kick-drift-kick). The forces of a sub-step are evaluated at the
new positions with velocities predicted to the end of the step, v + dt/2 a_old (second order
for the dashpot terms, where the half-step velocity alone is first order). Fixed particles do
not move; lateral-fixed ones keep only their flow-axis velocity component. The Verlet list
(pairs within the interaction reach plus a skin) is rebuilt when a particle has moved more than
half the skin; contact history is carried across rebuilds by pair key.

This file is read as text by ``ibmflow.dem.codegen``; the names below are placeholders that the
generated module redefines.
"""

import math

import numpy as np
from numba import njit

from ibmflow.dem.history import remap_history
from ibmflow.particles.neighbours import candidate_pairs, min_image

HAS_MODELS = False
pair_force = None


@njit(cache=True)
def evaluate(pos, vel, omg, radius, invm, P, lengths, periodic, walls, wall_vel, pairs, hist,
             wall_hist, cut, dt, fc, tc):
    """Contact forces and torques of every listed pair and every wall into fc, tc."""
    fc[:] = 0.0
    tc[:] = 0.0
    if not HAS_MODELS:
        return
    for m in range(pairs.shape[0]):
        i = pairs[m, 0]
        j = pairs[m, 1]
        wi = invm[i] + invm[j]
        if wi == 0.0:
            continue
        dx = min_image(pos[i, 0] - pos[j, 0], lengths[0], periodic[0])
        dy = min_image(pos[i, 1] - pos[j, 1], lengths[1], periodic[1])
        dz = min_image(pos[i, 2] - pos[j, 2], lengths[2], periodic[2])
        dist = math.sqrt(dx * dx + dy * dy + dz * dz)
        ri = radius[i]
        rj = radius[j]
        h = dist - ri - rj
        if h > cut:
            for q in range(hist.shape[1]):
                hist[m, q] = 0.0
            continue
        nx = dx / dist
        ny = dy / dist
        nz = dz / dist
        wx = ri * omg[i, 0] + rj * omg[j, 0]
        wy = ri * omg[i, 1] + rj * omg[j, 1]
        wz = ri * omg[i, 2] + rj * omg[j, 2]
        vx = vel[i, 0] - vel[j, 0] - (wy * nz - wz * ny)
        vy = vel[i, 1] - vel[j, 1] - (wz * nx - wx * nz)
        vz = vel[i, 2] - vel[j, 2] - (wx * ny - wy * nx)
        fx, fy, fz = pair_force(P, h, nx, ny, nz, vx, vy, vz, ri * rj / (ri + rj), 1.0 / wi, dt,
                                hist, m)
        fc[i, 0] += fx
        fc[i, 1] += fy
        fc[i, 2] += fz
        fc[j, 0] -= fx
        fc[j, 1] -= fy
        fc[j, 2] -= fz
        # torques -r n x F on both spheres (seed eq. 87)
        cx = ny * fz - nz * fy
        cy = nz * fx - nx * fz
        cz = nx * fy - ny * fx
        tc[i, 0] -= ri * cx
        tc[i, 1] -= ri * cy
        tc[i, 2] -= ri * cz
        tc[j, 0] -= rj * cx
        tc[j, 1] -= rj * cy
        tc[j, 2] -= rj * cz
    for w in range(walls.shape[0]):
        a = walls[w] // 2
        side = walls[w] % 2
        sgn = 1.0 - 2.0 * side  # normal from the wall into the box
        for i in range(pos.shape[0]):
            if invm[i] == 0.0:
                continue
            ri = radius[i]
            h = (pos[i, a] - ri) if side == 0 else (lengths[a] - pos[i, a] - ri)
            k = 6 * i + walls[w]
            if h > cut:
                for q in range(wall_hist.shape[1]):
                    wall_hist[k, q] = 0.0
                continue
            nx = sgn if a == 0 else 0.0
            ny = sgn if a == 1 else 0.0
            nz = sgn if a == 2 else 0.0
            wx = ri * omg[i, 0]
            wy = ri * omg[i, 1]
            wz = ri * omg[i, 2]
            vx = vel[i, 0] - wall_vel[walls[w], 0] - (wy * nz - wz * ny)
            vy = vel[i, 1] - wall_vel[walls[w], 1] - (wz * nx - wx * nz)
            vz = vel[i, 2] - wall_vel[walls[w], 2] - (wx * ny - wy * nx)
            fx, fy, fz = pair_force(P, h, nx, ny, nz, vx, vy, vz, ri, 1.0 / invm[i], dt,
                                    wall_hist, k)
            fc[i, 0] += fx
            fc[i, 1] += fy
            fc[i, 2] += fz
            tc[i, 0] -= ri * (ny * fz - nz * fy)
            tc[i, 1] -= ri * (nz * fx - nx * fz)
            tc[i, 2] -= ri * (nx * fy - ny * fx)


@njit(cache=True)
def _kick(vel, omg, fc, tc, fext, text, invm, invi, constraint, flow_axis, half_dt, out_v, out_w):
    for i in range(vel.shape[0]):
        if constraint[i] == 1:
            continue
        for a in range(3):
            out_v[i, a] = vel[i, a] + half_dt * (fc[i, a] + fext[i, a]) * invm[i]
            out_w[i, a] = omg[i, a] + half_dt * (tc[i, a] + text[i, a]) * invi[i]
        if constraint[i] == 2:
            for a in range(3):
                if a != flow_axis:
                    out_v[i, a] = 0.0


@njit(cache=True)
def advance(nsub, dt, pos, vel, omg, radius, invm, invi, constraint, flow_axis, fext, text, P,
            lengths, periodic, walls, wall_vel, pairs, hist, wall_hist, ref_pos, skin, cut,
            fc, tc, vp, wp):
    """nsub velocity-Verlet sub-steps of dt; returns the (possibly rebuilt) pairs and history."""
    n = pos.shape[0]
    for _ in range(nsub):
        _kick(vel, omg, fc, tc, fext, text, invm, invi, constraint, flow_axis, 0.5 * dt, vel, omg)
        for i in range(n):
            if constraint[i] == 1:
                continue
            for a in range(3):
                x = pos[i, a] + dt * vel[i, a]
                if periodic[a]:
                    x -= lengths[a] * math.floor(x / lengths[a])
                pos[i, a] = x
        if HAS_MODELS:
            d2max = 0.0
            for i in range(n):
                d2 = 0.0
                for a in range(3):
                    d = min_image(pos[i, a] - ref_pos[i, a], lengths[a], periodic[a])
                    d2 += d * d
                d2max = max(d2max, d2)
            if 4.0 * d2max > skin * skin:
                new = candidate_pairs(pos, radius, lengths, periodic, cut + skin)
                hist = remap_history(pairs, hist, new, n)
                pairs = new
                ref_pos[:] = pos
            vp[:] = vel
            wp[:] = omg
            _kick(vel, omg, fc, tc, fext, text, invm, invi, constraint, flow_axis, 0.5 * dt, vp, wp)
            evaluate(pos, vp, wp, radius, invm, P, lengths, periodic, walls, wall_vel, pairs, hist,
                     wall_hist, cut, dt, fc, tc)
        _kick(vel, omg, fc, tc, fext, text, invm, invi, constraint, flow_axis, 0.5 * dt, vel, omg)
    return pairs, hist
