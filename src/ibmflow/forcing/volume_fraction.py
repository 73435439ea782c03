"""Volume-fraction immersed boundary (Kajishima et al. 2001; the seed's method, eqs. 59–71).

Each node carries the solid volume fraction alpha of its control volume; after the projection the
composite velocity is relaxed to U = (1 - alpha) u_f + alpha u_s (59), u_s = u_p + omega x r (60),
i.e. the forcing f = alpha (u_s - U_hat) / dt (63) is added after the projection (68). The particle
moves by the volume integral of that forcing (70)–(71) plus the change of the fluid momentum in its
volume (see ibmflow.forcing.base). No interpolation kernel is needed.

Applied as written in every Runge–Kutta stage, the relaxation compounds: a node of fraction alpha
keeps (1 - alpha)^m of its slip after m stages, so the smaller dt, the more of each partly solid
node turns solid, and the effective sphere grows with 1/dt (a settling sphere ran 4.9 % slower at a
quarter of the step). Here the relaxation has a fixed rate instead: over a stage of length a dt
the slip is multiplied by (1 - alpha)^(a dt / tau), tau = ``relaxation_time``, which is eq. 63
exactly when a dt = tau. The default tau = h^2 / 24 nu puts a fixed sphere's Stokes drag on a
cubic array within 0.5 % of Zick & Homsy (1982) at 16 cells per diameter (2.7 % at 8), and the
drag then moves by 0.23 % from the explicit limit to a quarter of it. Fully solid nodes
(alpha = 1) take the rigid velocity in every stage at any dt.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numba as nb
import numpy as np
from numba import prange
from pydantic import Field

from ibmflow.config.base import Time
from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.geometry import add_moment, node_offset, rigid_velocity, wrap_index

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(cache=True, nogil=True)
def _particle_nodes(p, position, origin, spacing, periodic, cells, B, alpha, n, fill,
                    node, comp, frac, rel):
    """The box nodes of particle p with alpha > 0 (count, or fill from offset n)."""
    n0 = n
    for c in range(3):
        for i in range(B):
            I = wrap_index(origin[p, c, 0] + i, cells[0], periodic[0],
                           cells[0] - (1 if (c == 0 and not periodic[0]) else 0))
            if I < 0:
                continue
            for j in range(B):
                J = wrap_index(origin[p, c, 1] + j, cells[1], periodic[1],
                               cells[1] - (1 if (c == 1 and not periodic[1]) else 0))
                if J < 0:
                    continue
                for k in range(B):
                    a = alpha[p, c, i, j, k]
                    if a == 0.0:
                        continue
                    K = wrap_index(origin[p, c, 2] + k, cells[2], periodic[2],
                                   cells[2] - (1 if (c == 2 and not periodic[2]) else 0))
                    if K < 0:
                        continue
                    if fill:
                        node[n, 0] = I
                        node[n, 1] = J
                        node[n, 2] = K
                        comp[n] = c
                        frac[n] = a
                        rel[n, 0] = (origin[p, c, 0] + i + node_offset(c, 0)) * spacing[0] - position[p, 0]
                        rel[n, 1] = (origin[p, c, 1] + j + node_offset(c, 1)) * spacing[1] - position[p, 1]
                        rel[n, 2] = (origin[p, c, 2] + k + node_offset(c, 2)) * spacing[2] - position[p, 2]
                    n += 1
    return n - n0


@nb.njit(**_JIT)
def solid_nodes(position, origin, spacing, periodic, cells, B, alpha, fill, start,
                node, comp, frac, rel):
    """Per particle, in parallel: count (fill=False) or list (from ``start``) its solid nodes."""
    counts = np.zeros(position.shape[0], dtype=np.int64)
    for p in prange(position.shape[0]):
        counts[p] = _particle_nodes(p, position, origin, spacing, periodic, cells, B, alpha,
                                    start[p] if fill else 0, fill, node, comp, frac, rel)
    return counts


@nb.njit(cache=True, nogil=True, inline="always")
def _relax_component(f, c, p, lo, hi, velocity, omega, node, frac, rel, dV, fs, ts):
    """Nodes lo..hi of particle p, all of component c (one array: no selection per node)."""
    for n in range(lo, hi):
        rx, ry, rz = rel[n, 0], rel[n, 1], rel[n, 2]
        us = rigid_velocity(c, p, velocity, omega, rx, ry, rz)
        I, J, K = node[n, 0], node[n, 1], node[n, 2]
        df = frac[n] * (us - f[I, J, K])
        f[I, J, K] += df
        val = df * dV
        fs[c] += val
        add_moment(ts, c, rx, ry, rz, val)


@nb.njit(**_JIT)
def relax_to_solid(u, v, w, members, velocity, omega, start, node, comp, frac, rel, dV,
                   force, torque):
    """U <- U + alpha (u_s - U) on the solid nodes of the particles in ``members`` (seed eq. 68).

    Writes sum alpha (u_s - U) dV and sum r x alpha (u_s - U) dV (per unit density, times dt).
    A particle's nodes are listed by component, so each component's run uses one array.
    """
    for m in prange(members.shape[0]):
        p = members[m]
        fs = np.zeros(3)
        ts = np.zeros(3)
        lo = start[p]
        hi = start[p + 1]
        b1 = lo
        while b1 < hi and comp[b1] == 0:
            b1 += 1
        b2 = b1
        while b2 < hi and comp[b2] == 1:
            b2 += 1
        _relax_component(u, 0, p, lo, b1, velocity, omega, node, frac, rel, dV, fs, ts)
        _relax_component(v, 1, p, b1, b2, velocity, omega, node, frac, rel, dV, fs, ts)
        _relax_component(w, 2, p, b2, hi, velocity, omega, node, frac, rel, dV, fs, ts)
        for d in range(3):
            force[p, d] = fs[d]
            torque[p, d] = ts[d]


class VolumeFraction(ForcingScheme):
    stage = "post_projection"
    inside_fluid = False  # seed eqs. 70–71: the impulse is the volume integral of the forcing
    margin = 2

    class Params(CouplingParams):
        kind: Literal["volume_fraction"] = "volume_fraction"
        relaxation_time: Annotated[Time, Field(gt=0)] | Literal["auto"] = Field(
            "auto", description="tau of the fixed-rate relaxation of partly solid nodes: the "
                                "slip is multiplied by (1 - alpha)^(dt / tau) (auto: h^2 / 24 nu)")

    def set_fluid(self, nu: float) -> None:
        super().set_fluid(nu)
        h = min(self.grid.spacing)
        p = self.params.relaxation_time
        self.tau = h * h / (24.0 * nu) if p == "auto" else float(p)

    def update_geometry(self, state, origin, alpha, B) -> None:
        g = self.grid
        args = (state.position, origin, np.array(g.spacing), np.array(g.periodic),
                np.array(g.cells), B, alpha)
        e = np.zeros(0, np.int64)
        counts = solid_nodes(*args, False, e, np.zeros((0, 3), np.int64), e, np.zeros(0),
                             np.zeros((0, 3)))
        self.start = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        n = int(self.start[-1])
        self.node = np.zeros((n, 3), np.int64)
        self.comp = np.zeros(n, np.int64)
        self.frac = np.zeros(n)
        self.rel = np.zeros((n, 3))
        solid_nodes(*args, True, self.start, self.node, self.comp, self.frac, self.rel)
        with np.errstate(divide="ignore"):
            self._log_open = np.log1p(-self.frac)  # -inf where alpha = 1

    def apply(self, fields, state, adt, groups):
        g = self.grid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        beta = -np.expm1(self._log_open * (adt / self.tau))  # 1 - (1 - alpha)^(adt / tau)
        for members in groups:
            relax_to_solid(*fields, members, state.velocity, state.angular_velocity, self.start,
                           self.node, self.comp, beta, self.rel, g.cell_volume, fp, tp)
            force[members] = fp[members]
            torque[members] = tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
