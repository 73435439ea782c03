"""Direct forcing with a regularised delta kernel (Uhlmann 2005; multi-direct forcing, Breugem 2012).

Lagrangian markers cover each sphere at about one grid spacing apart (Uhlmann's N_L ~ pi/3 (12
r^2/h^2 + 1)), optionally retracted inwards by ``retraction`` h (Breugem 2012: 0.3 h). Per RK stage
and iteration: interpolate the predicted velocity to the markers with the kernel (seed eqs. 41–42),
F = (U_d - U) / dt (44–45), spread F back to the grid (46) with the marker volume
dV_l = pi h (12 r^2 + h^2) / (3 N_L). The kernel's discrete partition of unity makes the grid force
equal to the marker force to round-off (momentum exchange).
"""

from __future__ import annotations

from typing import Annotated, Literal

import numba as nb
import numpy as np
from numba import prange
from pydantic import Field

from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.geometry import add_moment, rigid_velocity, wrap_index
from ibmflow.forcing.kernels import KERNELS, SUPPORT, weights_1d
from ibmflow.registry import REGISTRIES

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


def sphere_markers(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (Fibonacci lattice, Gonzalez 2010)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = np.pi * (1.0 + 5.0**0.5) * k
    s = np.sqrt(1.0 - z * z)
    return np.stack([s * np.cos(phi), s * np.sin(phi), z], axis=1)


@nb.njit(**_JIT)
def marker_stencils(position, mk_start, mk_dir, mk_r, spacing, periodic, cells, kind, IDX, W):
    """Per marker and component: wrapped node indices (-1 outside a wall) and kernel weights along
    each axis, IDX[l, c, axis, :] and W[l, c, axis, :]; computed once per step (seed eqs. 41-43)."""
    for p in prange(position.shape[0]):
        idx = np.empty(4, dtype=np.int64)
        w = np.empty(4)
        for l in range(mk_start[p], mk_start[p + 1]):
            for c in range(3):
                for a in range(3):
                    x = position[p, a] + mk_r[l] * mk_dir[l, a]
                    n = weights_1d(x, spacing[a], 0.0 if c == a else -0.5, kind, idx, w)
                    for m in range(n):
                        IDX[l, c, a, m] = wrap_index(idx[m], cells[a], periodic[a],
                                                     cells[a] - (1 if (c == a and not periodic[a]) else 0))
                        W[l, c, a, m] = w[m]


@nb.njit(**_JIT)
def force_markers(u, v, w, members, velocity, omega, mk_start, mk_dir, mk_r, mk_dv, IDX, W,
                  nx, h3, force, torque):
    """One forcing pass over the markers of ``members``; writes the impulse per unit density."""
    for m in prange(members.shape[0]):
        p = members[m]
        fs = np.zeros(3)
        ts = np.zeros(3)
        for l in range(mk_start[p], mk_start[p + 1]):
            r = mk_r[l]
            rx, ry, rz = r * mk_dir[l, 0], r * mk_dir[l, 1], r * mk_dir[l, 2]
            scale = mk_dv[l] / h3
            for c in range(3):
                f = u if c == 0 else (v if c == 1 else w)
                ud = rigid_velocity(c, p, velocity, omega, rx, ry, rz)
                ix, iy, iz = IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2]
                wx, wy, wz = W[l, c, 0], W[l, c, 1], W[l, c, 2]
                U = 0.0
                for a in range(nx):
                    if ix[a] < 0:
                        continue
                    for b in range(nx):
                        if iy[b] < 0:
                            continue
                        wab = wx[a] * wy[b]
                        for e in range(nx):
                            if iz[e] >= 0:
                                U += wab * wz[e] * f[ix[a], iy[b], iz[e]]
                dF = ud - U  # dt * F_l (seed eq. 44)
                for a in range(nx):
                    if ix[a] < 0:
                        continue
                    for b in range(nx):
                        if iy[b] < 0:
                            continue
                        wab = wx[a] * wy[b] * dF * scale
                        for e in range(nx):
                            if iz[e] >= 0:
                                f[ix[a], iy[b], iz[e]] += wab * wz[e]
                val = dF * mk_dv[l]
                fs[c] += val
                add_moment(ts, c, rx, ry, rz, val)
        for d in range(3):
            force[p, d] = fs[d]
            torque[p, d] = ts[d]


@REGISTRIES["forcing"].register("direct_forcing")
class DirectForcing(ForcingScheme):
    stage = "pre_projection"

    class Params(CouplingParams):
        kind: Literal["direct_forcing"] = "direct_forcing"
        kernel: Literal["peskin4", "roma3"] = Field("roma3", description="regularised delta kernel")
        retraction: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
            0.3, description="inward marker retraction in grid spacings (Breugem 2012: 0.3)")
        iterations: Annotated[int, Field(ge=1, le=20)] = Field(
            2, description="multi-direct forcing passes per stage (Luo 2007, Breugem 2012)")
        marker_spacing: Annotated[float, Field(gt=0.3, le=2.0)] = Field(
            1.0, description="marker spacing on the surface in grid spacings")

    def __init__(self, params, grid, rho_f):
        super().__init__(params, grid, rho_f)
        self.margin = SUPPORT[params.kernel] // 2 + 2
        self._radii = None

    def update_geometry(self, state, origin, alpha, B) -> None:
        if self._radii is None or not np.array_equal(self._radii, state.radius):
            self._build_markers(state)
        g = self.grid
        marker_stencils(state.position, self.mk_start, self.mk_dir, self.mk_r, np.array(g.spacing),
                        np.array(g.periodic), np.array(g.cells), KERNELS[self.params.kernel],
                        self.IDX, self.W)

    def _build_markers(self, state) -> None:
        h = min(self.grid.spacing)
        hm = self.params.marker_spacing * h
        starts, dirs, rs, dvs = [0], [], [], []
        for r in state.radius:
            rm = r - self.params.retraction * h
            n = max(6, int(round(np.pi / 3 * (12 * rm**2 / hm**2 + 1))))
            dirs.append(sphere_markers(n))
            rs.append(np.full(n, rm))
            dvs.append(np.full(n, np.pi * h * (12 * rm**2 + h**2) / (3 * n)))
            starts.append(starts[-1] + n)
        self.mk_start = np.array(starts, dtype=np.int64)
        self.mk_dir = np.concatenate(dirs) if dirs else np.zeros((0, 3))
        self.mk_r = np.concatenate(rs) if rs else np.zeros(0)
        self.mk_dv = np.concatenate(dvs) if dvs else np.zeros(0)
        self._radii = state.radius.copy()
        nk = SUPPORT[self.params.kernel]
        self.IDX = np.full((self.mk_r.size, 3, 3, nk), -1, np.int64)
        self.W = np.zeros((self.mk_r.size, 3, 3, nk))

    def apply(self, fields, state, adt, groups):
        g = self.grid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        nx = SUPPORT[self.params.kernel]
        for _ in range(self.params.iterations):
            for members in groups:
                force_markers(*fields, members, state.velocity, state.angular_velocity,
                              self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.IDX, self.W,
                              nx, g.cell_volume, fp, tp)
                force[members] += fp[members]
                torque[members] += tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
