"""Ghost-cell immersed boundary (Tseng & Ferziger 2003; Luo et al. 2016), as a discrete forcing.

Inside each sphere, a node with at least one fluid node among its six neighbours (the reach of the
second-order stencil) is a ghost node (Tseng & Ferziger 2003; one layer, where the seed's fig. 2-2
marks three). For a ghost node G the boundary point IB is its projection on the surface and the
mirror point M = 2 IB - G lies in the fluid; phi_M is interpolated trilinearly from the 8
surrounding nodes (the 3-D form of the seed's bilinear eqs. 47–51), where a node of that stencil that is
itself inside the body is replaced by the boundary value (the reduced stencil of seed fig. 2-3),
and phi_G = 2 phi_IB - phi_M (52). Deeper nodes take the rigid-body velocity. The values are imposed
on the predicted velocity before the projection (Fadlun et al. 2000), and the impulse follows from
the momentum balance of the forced fluid (see ibmflow.forcing.base).
"""

from __future__ import annotations

from typing import Literal

import numba as nb
import numpy as np
from numba import prange
from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.geometry import add_moment, node_offset, rigid_velocity, wrap_index
from ibmflow.forcing.solid import GI, GJ, GK, LEN, RI, RJ, RK, flat


@nb.njit(cache=True, nogil=True)
def _upper(c, a, cells, periodic):
    return cells[a] - (1 if (c == a and not periodic[a]) else 0)


@nb.njit(cache=True, nogil=True, parallel=True)
def build_nodes(position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
                count_only, start, gstart, node, comp, rel, ghost, rib, sten, sw, sin):
    """Classify the covered nodes inside each sphere (``ibmflow.forcing.solid`` runs), particles
    in parallel; with count_only return the numbers of forced and of ghost nodes per particle,
    else fill the arrays from each particle's offsets ``start`` and ``gstart``. Indices are flat
    (C order) into a ghosted field of ``shape``; ghost[n] is node n's row in the ghost arrays
    (rib the boundary point relative to the centre, the mirror point's trilinear stencil), -1
    for an interior node."""
    counts = np.zeros((position.shape[0], 2), dtype=np.int64)
    for p in prange(position.shape[0]):
        n, g = _particle_nodes(p, position, radius, origin, spacing, periodic, cells, shape,
                               rstart, runs, count_only, start[p] if not count_only else 0,
                               gstart[p] if not count_only else 0, node, comp, rel, ghost, rib,
                               sten, sw, sin)
        counts[p, 0] = n
        counts[p, 1] = g
    return counts


@nb.njit(cache=True, nogil=True)
def _particle_nodes(p, position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
                    count_only, n, g, node, comp, rel, ghost, rib, sten, sw, sin):
    n0, g0 = n, g
    x = np.empty(3)
    s0 = np.empty(3, dtype=np.int64)
    t = np.empty(3)
    ia = np.empty(3, dtype=np.int64)
    r = radius[p]
    for c in range(3):
        for q in range(rstart[3 * p + c], rstart[3 * p + c + 1]):
            run = runs[q]
            x[0] = (origin[p, c, 0] + run[RI] + node_offset(c, 0)) * spacing[0] - position[p, 0]
            x[1] = (origin[p, c, 1] + run[RJ] + node_offset(c, 1)) * spacing[1] - position[p, 1]
            first = (run[GI] * shape[1] + run[GJ]) * shape[2] + run[GK]
            for tt in range(run[LEN]):
                x[2] = (origin[p, c, 2] + run[RK] + tt + node_offset(c, 2)) * spacing[2] \
                    - position[p, 2]
                d = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
                if d >= r:
                    continue
                is_ghost = False
                for a in range(3):
                    for sgn in (-1.0, 1.0):
                        dn = 0.0
                        for e in range(3):
                            xe = x[e] + (sgn * spacing[a] if e == a else 0.0)
                            dn += xe * xe
                        if dn >= r * r:
                            is_ghost = True
                is_ghost = is_ghost and d != 0.0
                if not count_only:
                    node[n] = first + tt
                    for a in range(3):
                        rel[n, a] = x[a]
                    comp[n] = c
                    ghost[n] = g if is_ghost else -1
                    if is_ghost:
                        depth = r - d
                        for a in range(3):
                            rib[g, a] = x[a] * r / d
                        # mirror point, absolute (unwrapped) coordinates
                        for a in range(3):
                            xm = position[p, a] + x[a] * (r + depth) / d
                            s = xm / spacing[a] - node_offset(c, a)
                            s0[a] = int(np.floor(s))
                            t[a] = s - s0[a]
                        m = 0
                        for di in range(2):
                            for dj in range(2):
                                for dk in range(2):
                                    o = (di, dj, dk)
                                    wgt = 1.0
                                    dd = 0.0
                                    valid = True
                                    for a in range(3):
                                        Ua = s0[a] + o[a]
                                        wgt *= t[a] if o[a] == 1 else 1.0 - t[a]
                                        xa = (Ua + node_offset(c, a)) * spacing[a] - position[p, a]
                                        dd += xa * xa
                                        ia[a] = wrap_index(Ua, cells[a], periodic[a],
                                                           _upper(c, a, cells, periodic))
                                        if ia[a] < 0:
                                            valid = False
                                            ia[a] = 1
                                    sten[g, m] = (ia[0] * shape[1] + ia[1]) * shape[2] + ia[2]
                                    sw[g, m] = wgt
                                    # inside the body or outside the domain: boundary value
                                    sin[g, m] = (np.sqrt(dd) < r) or not valid
                                    m += 1
                n += 1
                if is_ghost:
                    g += 1
    return n - n0, g - g0


@nb.njit(cache=True, nogil=True, parallel=True)
def ghost_targets(u, v, w, start, comp, rel, ghost, rib, sten, sw, sin, velocity, omega, target):
    """The value every forced node takes, from the field before any is set: the rigid velocity
    inside, 2 u_IB - u_M at ghost nodes (seed eq. 52); particles in parallel (reads only)."""
    for p in prange(start.shape[0] - 1):
        for n in range(start[p], start[p + 1]):
            c = comp[n]
            f = u if c == 0 else (v if c == 1 else w)
            gi = ghost[n]
            if gi < 0:
                target[n] = rigid_velocity(c, p, velocity, omega, rel[n, 0], rel[n, 1], rel[n, 2])
            else:
                ub = rigid_velocity(c, p, velocity, omega, rib[gi, 0], rib[gi, 1], rib[gi, 2])
                phim = 0.0
                for m in range(8):
                    val = ub if sin[gi, m] else f[sten[gi, m]]
                    phim += sw[gi, m] * val
                target[n] = 2.0 * ub - phim


@nb.njit(cache=True, nogil=True, parallel=True)
def impose(u, v, w, members, start, node, comp, rel, target, dV, force, torque):
    """Set the forced nodes of ``members`` (no two share a node); the impulse given to the
    fluid per particle."""
    for mm in prange(members.shape[0]):
        p = members[mm]
        fs = np.zeros(3)
        ts = np.zeros(3)
        for n in range(start[p], start[p + 1]):
            c = comp[n]
            f = u if c == 0 else (v if c == 1 else w)
            i = node[n]
            val = (target[n] - f[i]) * dV
            f[i] = target[n]
            fs[c] += val
            add_moment(ts, c, rel[n, 0], rel[n, 1], rel[n, 2], val)
        for e in range(3):
            force[p, e] = fs[e]
            torque[p, e] = ts[e]


class GhostCell(ForcingScheme):
    stage = "pre_projection"
    margin = 3
    # interior and ghost nodes are overwritten every stage, so the pressure there never settles:
    # accumulated as increments it grew without bound at small dt (a settling sphere blew up at
    # a quarter of the default dt); the full pressure of each stage is solved for instead
    incremental_pressure = False

    class Params(CouplingParams):
        kind: Literal["ghost_cell"] = "ghost_cell"

    def update_geometry(self, state, origin, solid, B) -> None:
        g = self.grid
        shape = np.array(g.shape, np.int64)
        args = (state.position, state.radius, origin, np.array(g.spacing), np.array(g.periodic),
                np.array(g.cells), shape, solid.rstart, solid.runs)
        z1i = np.zeros(0, np.int64)
        z3, z8i, z8, z8b = (np.zeros((0, 3)), np.zeros((0, 8), np.int64), np.zeros((0, 8)),
                            np.zeros((0, 8), np.bool_))
        counts = build_nodes(*args, True, z1i, z1i, z1i, z1i, z3, z1i, z3, z8i, z8, z8b)
        self.start = np.concatenate(([0], np.cumsum(counts[:, 0]))).astype(np.int64)
        gstart = np.concatenate(([0], np.cumsum(counts[:, 1]))).astype(np.int64)
        n, ng = int(self.start[-1]), int(gstart[-1])
        self.node = np.empty(n, np.int64)
        self.comp = np.empty(n, np.int64)
        self.rel = np.empty((n, 3))
        self.ghost = np.empty(n, np.int64)
        self.target = np.empty(n)
        self.rib = np.empty((ng, 3))
        self.sten = np.empty((ng, 8), np.int64)
        self.sw = np.empty((ng, 8))
        self.sin = np.empty((ng, 8), np.bool_)
        build_nodes(*args, False, self.start, gstart, self.node, self.comp, self.rel, self.ghost,
                    self.rib, self.sten, self.sw, self.sin)

    def apply(self, fields, state, adt, groups):
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        views, _ = flat(fields)
        ghost_targets(*views, self.start, self.comp, self.rel, self.ghost, self.rib, self.sten,
                      self.sw, self.sin, state.velocity, state.angular_velocity, self.target)
        for members in groups:
            impose(*views, members, self.start, self.node, self.comp, self.rel, self.target,
                   self.grid.cell_volume, fp, tp)
            force[members] = fp[members]
            torque[members] = tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
