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


@nb.njit(cache=True, nogil=True)
def _upper(c, a, cells, periodic):
    return cells[a] - (1 if (c == a and not periodic[a]) else 0)


@nb.njit(cache=True, nogil=True, parallel=True)
def build_nodes(position, radius, origin, spacing, periodic, cells, B, count_only, start,
                node, comp, part, rel, rib, sten, sw, sin):
    """Classify box nodes, particles in parallel; with count_only return the number of forced
    nodes per particle, else fill the arrays from each particle's ``start`` offset.

    rib[n] is the boundary point relative to the centre (zero for interior nodes, whose sw is -1).
    """
    counts = np.zeros(position.shape[0], dtype=np.int64)
    for p in prange(position.shape[0]):
        counts[p] = _particle_nodes(p, position, radius, origin, spacing, periodic, cells, B,
                                    count_only, start[p] if not count_only else 0,
                                    node, comp, part, rel, rib, sten, sw, sin)
    return counts


@nb.njit(cache=True, nogil=True)
def _particle_nodes(p, position, radius, origin, spacing, periodic, cells, B, count_only, n,
                    node, comp, part, rel, rib, sten, sw, sin):
    n0 = n
    x = np.empty(3)
    idx = np.empty(3, dtype=np.int64)
    s0 = np.empty(3, dtype=np.int64)
    t = np.empty(3)
    r = radius[p]
    for c in range(3):
        for i in range(B):
            for j in range(B):
                for k in range(B):
                    b = (i, j, k)
                    ok = True
                    for a in range(3):
                        U = origin[p, c, a] + b[a]
                        x[a] = (U + node_offset(c, a)) * spacing[a] - position[p, a]
                        idx[a] = wrap_index(U, cells[a], periodic[a], _upper(c, a, cells, periodic))
                        if idx[a] < 0:
                            ok = False
                    d = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
                    if not ok or d >= r:
                        continue
                    if not count_only:
                        for a in range(3):
                            node[n, a] = idx[a]
                            rel[n, a] = x[a]
                        comp[n] = c
                        part[n] = p
                        depth = r - d
                        ghost = False
                        for a in range(3):
                            for sgn in (-1.0, 1.0):
                                dn = 0.0
                                for e in range(3):
                                    xe = x[e] + (sgn * spacing[a] if e == a else 0.0)
                                    dn += xe * xe
                                if dn >= r * r:
                                    ghost = True
                        if not ghost or d == 0.0:
                            sw[n, 0] = -1.0  # interior node: rigid-body velocity
                        else:
                            for a in range(3):
                                rib[n, a] = x[a] * r / d
                            # mirror point, absolute (unwrapped) coordinates
                            m = 0
                            for a in range(3):
                                xm = position[p, a] + x[a] * (r + depth) / d
                                s = xm / spacing[a] - node_offset(c, a)
                                s0[a] = int(np.floor(s))
                                t[a] = s - s0[a]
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
                                            ia = wrap_index(Ua, cells[a], periodic[a],
                                                            _upper(c, a, cells, periodic))
                                            if ia < 0:
                                                valid = False
                                                ia = 1
                                            sten[n, m, a] = ia
                                        sw[n, m] = wgt
                                        # inside the body or outside the domain: boundary value
                                        sin[n, m] = (np.sqrt(dd) < r) or not valid
                                        m += 1
                    n += 1
    return n - n0


@nb.njit(cache=True, nogil=True)
def impose(u, v, w, node, comp, part, rel, rib, sten, sw, sin, velocity, omega, dV, force, torque):
    """Set ghost and interior values; accumulate the impulse given to the fluid per particle."""
    nn = node.shape[0]
    target = np.empty(nn)
    for n in range(nn):
        c = comp[n]
        p = part[n]
        f = u if c == 0 else (v if c == 1 else w)
        x = rel[n] if sw[n, 0] < 0.0 else rib[n]
        ub = rigid_velocity(c, p, velocity, omega, x[0], x[1], x[2])
        if sw[n, 0] < 0.0:
            target[n] = ub
        else:
            phim = 0.0
            for m in range(8):
                val = ub if sin[n, m] else f[sten[n, m, 0], sten[n, m, 1], sten[n, m, 2]]
                phim += sw[n, m] * val
            target[n] = 2.0 * ub - phim  # seed eq. 52
    for n in range(nn):
        c = comp[n]
        p = part[n]
        f = u if c == 0 else (v if c == 1 else w)
        I, J, K = node[n, 0], node[n, 1], node[n, 2]
        val = (target[n] - f[I, J, K]) * dV
        f[I, J, K] = target[n]
        force[p, c] += val
        add_moment(torque[p], c, rel[n, 0], rel[n, 1], rel[n, 2], val)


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
        args = (state.position, state.radius, origin, np.array(g.spacing), np.array(g.periodic),
                np.array(g.cells), B)
        z3i, z1i, z3, z8 = (np.zeros((0, 3), np.int64), np.zeros(0, np.int64), np.zeros((0, 3)),
                            np.zeros((0, 8)))
        counts = build_nodes(*args, True, z1i, z3i, z1i, z1i, z3, z3,
                             np.zeros((0, 8, 3), np.int64), z8, np.zeros((0, 8), np.bool_))
        start = np.concatenate(([0], np.cumsum(counts)[:-1])).astype(np.int64)
        n = int(counts.sum())
        self.node = np.zeros((n, 3), np.int64)
        self.comp = np.zeros(n, np.int64)
        self.part = np.zeros(n, np.int64)
        self.rel = np.zeros((n, 3))
        self.rib = np.zeros((n, 3))
        self.sten = np.zeros((n, 8, 3), np.int64)
        self.sw = np.zeros((n, 8))
        self.sin = np.zeros((n, 8), np.bool_)
        build_nodes(*args, False, start, self.node, self.comp, self.part, self.rel, self.rib,
                    self.sten, self.sw, self.sin)

    def apply(self, fields, state, adt, groups):
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        impose(*fields, self.node, self.comp, self.part, self.rel, self.rib, self.sten, self.sw,
               self.sin, state.velocity, state.angular_velocity, self.grid.cell_volume, force, torque)
        return self.rho_f * force / adt, self.rho_f * torque / adt
