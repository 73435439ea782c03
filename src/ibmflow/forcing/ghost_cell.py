"""Ghost-cell immersed boundary (Tseng & Ferziger 2003; Luo et al. 2016), as a discrete forcing.

Inside each sphere, a node with at least one fluid node among its six neighbours (the reach of the
second-order stencil) is a ghost node (Tseng & Ferziger 2003; one layer, where the seed's fig. 2-2
marks three; ``layers`` takes up to three, docs/forcing.md, "Ghost cell's frame gap"). For a ghost
node G the boundary point IB is its projection on the surface and the mirror point M = 2 IB - G
lies in the fluid; phi_M is interpolated trilinearly from the 8 surrounding nodes (the 3-D form of
the seed's bilinear eqs. 47–51), where a node of that stencil that is itself inside the body is
replaced by the boundary value (the reduced stencil of seed fig. 2-3), and phi_G = 2 phi_IB - phi_M
(52). Deeper nodes take the rigid-body velocity. The values are imposed on the predicted velocity
before the projection (Fadlun et al. 2000), the ghost values with the last pressure gradient added
(``pressure_correction``), and the impulse follows from the momentum balance of the forced fluid
(see ibmflow.forcing.base).
"""

from __future__ import annotations

from typing import Literal

import numba as nb
import numpy as np
from numba import prange
from pydantic import Field

from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.geometry import add_moment, node_offset, rigid_velocity, wrap_index
from ibmflow.forcing.solid import (GI, GJ, GK, LEN, RI, RJ, RK, _first, _moment, _prefetch_run,
                                   flat, run_rigid)
from ibmflow.prefetch import AHEAD, prefetch
from ibmflow.workspace import Workspace


@nb.njit(cache=True, nogil=True)
def _upper(c, a, cells, periodic):
    return cells[a] - (1 if (c == a and not periodic[a]) else 0)


@nb.njit(cache=True, nogil=True, inline="always")
def _offsets(p, c, run, t, origin, position, spacing, x):
    """x = a run's node t relative to the particle's centre."""
    x[0] = (origin[p, c, 0] + run[RI] + node_offset(c, 0)) * spacing[0] - position[p, 0]
    x[1] = (origin[p, c, 1] + run[RJ] + node_offset(c, 1)) * spacing[1] - position[p, 1]
    x[2] = (origin[p, c, 2] + run[RK] + t + node_offset(c, 2)) * spacing[2] - position[p, 2]


@nb.njit(cache=True, nogil=True, parallel=True)
def build_ghosts(position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
                 layers, lmin, count_only, gstart, inside, gnode, rel, sten, st, smask):
    """Per run, the interval of its nodes inside the sphere (``inside[q]``: first, one past the
    last); the ghost nodes among them, particles in parallel. With count_only the number of
    ghost nodes per particle and component is returned, else the ghost arrays are filled from
    ``gstart[3 p + c]`` (flat node index, position relative to the centre, the mirror point's
    trilinear stencil: 8 flat indices, the fractions t per axis, a bit per stencil node that lies
    inside the body or outside the domain)."""
    counts = np.zeros(3 * position.shape[0], dtype=np.int64)
    for p in prange(position.shape[0]):
        for c in range(3):
            counts[3 * p + c] = _ghosts(p, c, position, radius, origin, spacing, periodic, cells,
                                        shape, rstart, runs, layers, lmin, count_only,
                                        0 if count_only else gstart[3 * p + c], inside, gnode,
                                        rel, sten, st, smask)
    return counts


@nb.njit(cache=True, nogil=True, inline="always")
def _is_ghost(x, r, spacing, layers=1):
    """Whether a node at x inside the sphere has a node outside it within ``layers`` nodes along
    an axis: along each axis the node ``layers`` away on the side farther from the centre is the
    farthest of them (rounding keeps that order), so 3 tests."""
    for a in range(3):
        sgn = -1.0 if x[a] < 0.0 else 1.0
        dn = 0.0
        for e in range(3):
            xe = x[e] + (sgn * layers * spacing[a] if e == a else 0.0)
            dn += xe * xe
        if dn >= r * r:
            return True
    return False


@nb.njit(cache=True, nogil=True)
def _ghosts(p, c, position, radius, origin, spacing, periodic, cells, shape, rstart, runs,
            layers, lmin, count_only, g, inside, gnode, rel, sten, st, smask):
    """Counting, each run's inside interval is found and kept; filling visits only that."""
    g0 = g
    x = np.empty(3)
    s0 = np.empty(3, dtype=np.int64)
    ia = np.empty((3, 2), dtype=np.int64)
    sq = np.empty((3, 2))
    r = radius[p]
    # a node closer than r - layers h to the centre has every node within reach inside
    shell = r - layers * max(spacing[0], max(spacing[1], spacing[2])) * (1.0 + 1e-9)
    for q in range(rstart[3 * p + c], rstart[3 * p + c + 1]):
        run = runs[q]
        first = (run[GI] * shape[1] + run[GJ]) * shape[2] + run[GK]
        lo, hi = (0, run[LEN]) if count_only else (inside[q, 0], inside[q, 1])
        nlo, nhi = -1, -1
        for tt in range(lo, hi):
            _offsets(p, c, run, tt, origin, position, spacing, x)
            d = np.sqrt(x[0] ** 2 + x[1] ** 2 + x[2] ** 2)
            if d >= r:
                continue
            if nlo < 0:
                nlo = tt
            nhi = tt + 1
            if d < shell or d == 0.0 or not _is_ghost(x, r, spacing, layers):
                continue
            if not count_only:
                gnode[g] = first + tt
                for a in range(3):
                    rel[g, a] = x[a]
                # image point M = IB + l n, l = max(|G - IB|, lmin) (absolute, unwrapped): the
                # mirror 2 IB - G, or farther out; its stencil per axis
                ell = max(r - d, lmin)
                for a in range(3):
                    xm = position[p, a] + x[a] * (r + ell) / d
                    sa = xm / spacing[a] - node_offset(c, a)
                    s0[a] = int(np.floor(sa))
                    st[g, a] = sa - s0[a]
                    for o in range(2):
                        Ua = s0[a] + o
                        xa = (Ua + node_offset(c, a)) * spacing[a] - position[p, a]
                        sq[a, o] = xa * xa
                        ia[a, o] = wrap_index(Ua, cells[a], periodic[a],
                                              _upper(c, a, cells, periodic))
                m = 0
                mask = 0
                for di in range(2):
                    for dj in range(2):
                        for dk in range(2):
                            dd = 0.0
                            dd += sq[0, di]
                            dd += sq[1, dj]
                            dd += sq[2, dk]
                            I, J, K = ia[0, di], ia[1, dj], ia[2, dk]
                            valid = I >= 0 and J >= 0 and K >= 0
                            sten[g, m] = ((max(I, 1) * shape[1] + max(J, 1)) * shape[2]
                                          + max(K, 1))
                            # inside the body or outside the domain: the boundary value
                            if np.sqrt(dd) < r or not valid:
                                mask |= 1 << m
                            m += 1
                smask[g] = mask
            g += 1
        if count_only:
            inside[q, 0], inside[q, 1] = (nlo, nhi) if nlo >= 0 else (0, 0)
    return g - g0


@nb.njit(cache=True, nogil=True, inline="always")
def _pgrad(phi, c, idx, s1, s2, dinv, periodic):
    """Component c of grad(phi) at the face of flat (ghosted) index idx, as the projection takes
    it (ibmflow.fluid.operators.project): zero on a wall's last face."""
    i = idx // (s1 * s2) - 1
    j = (idx // s2) % s1 - 1
    k = idx % s2 - 1
    n = phi.shape[c]
    a = i if c == 0 else (j if c == 1 else k)
    if a + 1 < n:
        a1 = a + 1
    elif periodic[c]:
        a1 = 0
    else:
        return 0.0
    if c == 0:
        return (phi[a1, j, k] - phi[i, j, k]) * dinv[0]
    if c == 1:
        return (phi[i, a1, k] - phi[i, j, k]) * dinv[1]
    return (phi[i, j, a1] - phi[i, j, k]) * dinv[2]


@nb.njit(cache=True, nogil=True, parallel=True)
def ghost_targets(u, v, w, shape, gstart, gnode, rel, sten, st, smask, velocity, omega, radius,
                  lmin, phi, cp, dinv, periodic, target):
    """The value every ghost node takes, from the field before any is set: 2 u_IB - u_M (seed
    eq. 52), u_IB the rigid velocity at the node's projection on the surface; with the image
    point M farther out than the mirror (l > |G - IB|), the line through u_IB and u_M taken at
    G: u_IB + (|G - IB| / l)(u_IB - u_M); particles in
    parallel (reads only). Where cp[p] = alpha dt != 0 the ghost node's value is meant for the
    projected field the stage ends with: cp grad(phi) of the last pressure is added to it (Kim &
    Moin 1985's boundary condition for the intermediate velocity), so the projection moves it
    by cp grad(phi_new - phi), not cp grad(phi_new). The mirror point is read from u* as it is:
    corrected there too, the ghost value would take twice the pressure gradient, a feedback
    that grew without bound within 52 steps (docs/forcing.md)."""
    s1, s2 = shape[1], shape[2]
    for p in prange(radius.shape[0]):
        r = radius[p]
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            end = gstart[3 * p + c + 1]
            for g in range(gstart[3 * p + c], end):
                if g + AHEAD < end:  # the mirror stencil's four rows of a ghost ahead
                    for m in range(0, 8, 2):
                        prefetch(f, sten[g + AHEAD, m])
                d = np.sqrt(rel[g, 0] ** 2 + rel[g, 1] ** 2 + rel[g, 2] ** 2)
                ub = rigid_velocity(c, p, velocity, omega, rel[g, 0] * r / d, rel[g, 1] * r / d,
                                    rel[g, 2] * r / d)
                phim = 0.0
                m = 0
                for di in range(2):
                    for dj in range(2):
                        for dk in range(2):
                            wgt = (st[g, 0] if di == 1 else 1.0 - st[g, 0]) * \
                                (st[g, 1] if dj == 1 else 1.0 - st[g, 1]) * \
                                (st[g, 2] if dk == 1 else 1.0 - st[g, 2])
                            val = ub if (smask[g] >> m) & 1 else f[sten[g, m]]
                            phim += wgt * val
                            m += 1
                k = (r - d) / max(r - d, lmin)
                target[g] = ub + k * (ub - phim)
                if cp[p] != 0.0:
                    target[g] += cp[p] * _pgrad(phi, c, gnode[g], s1, s2, dinv, periodic)


@nb.njit(cache=True, nogil=True, parallel=True)
def impose(u, v, w, shape, members, velocity, omega, position, origin, spacing, rstart, runs,
           inside, gstart, gnode, rel, target, dV, force, torque):
    """Set the nodes inside the spheres of ``members`` (no two share a node): the rigid velocity
    along each run's inside interval, then the ghost nodes' targets over it; the impulse given
    to the fluid per particle."""
    hz = spacing[2]
    for mm in prange(members.shape[0]):
        p = members[mm]
        fs = np.zeros(3)
        ts = np.zeros(3)
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            end = rstart[3 * p + c + 1]
            for q in range(rstart[3 * p + c], end):
                _prefetch_run(f, target, runs, q, end, shape)
                lo, hi = inside[q, 0], inside[q, 1]
                if lo == hi:
                    continue
                run = runs[q]
                rx, ry, rz0, a0, b0 = run_rigid(p, c, run, origin, position, spacing, velocity,
                                                omega)
                b = _first(run, shape)
                s0 = 0.0
                s1 = 0.0
                for tt in range(lo, hi):
                    rz = rz0 + tt * hz
                    df = a0 + b0 * rz - f[b + tt]
                    f[b + tt] += df
                    s0 += df
                    s1 += rz * df
                fs[c] += s0 * dV
                _moment(ts, c, rx, ry, s0 * dV, s1 * dV)
            for g in range(gstart[3 * p + c], gstart[3 * p + c + 1]):
                i = gnode[g]
                val = (target[g] - f[i]) * dV
                f[i] = target[g]
                fs[c] += val
                add_moment(ts, c, rel[g, 0], rel[g, 1], rel[g, 2], val)
        for e in range(3):
            force[p, e] = fs[e]
            torque[p, e] = ts[e]


# a particle that moves less than this fraction of a cell per step keeps its ghost nodes for
# tens of steps: the last pressure belongs to them (docs/forcing.md, "Ghost cell: the pressure")
STILL = 0.01
# nor one within this many cells of a wall: there the correction swung a sheared suspension's
# wall stress by up to 27 % for about 40 steps (docs/forcing.md)
NEAR_WALL = 3.0


def _near_a_wall(position, radius, grid, gap) -> np.ndarray:
    """Per sphere, whether its surface is closer than gap to a wall."""
    near = np.zeros(position.shape[0], bool)
    for a in range(3):
        if not grid.periodic[a]:
            near |= np.minimum(position[:, a], grid.lengths[a] - position[:, a]) - radius < gap
    return near


class GhostCell(ForcingScheme):
    stage = "pre_projection"
    margin = 3
    # interior and ghost nodes are overwritten every stage, so the pressure there never settles:
    # accumulated as increments it grew without bound at small dt (a settling sphere blew up at
    # a quarter of the default dt); the full pressure of each stage is solved for instead
    incremental_pressure = False
    # ghost nodes that change between stages give force spikes; midpoints gained nothing
    # measurable on the lift (docs/forcing.md, "Answers converged in dt", item 5)
    default_stage_positions = "start"

    class Params(CouplingParams):
        kind: Literal["ghost_cell"] = "ghost_cell"
        pressure_correction: Literal["auto", "always", "never"] = Field(
            "auto", description="add the last pressure gradient to the ghost values, so that "
            "the projection leaves them at their targets (Kim & Moin 1985): converged in dt. "
            "auto: for particles that moved less than 0.01 cells in the last step and are more "
            "than 3 cells from a wall; always: for all (a sphere crossing cells then feels "
            "force spikes as its ghost nodes change)")
        layers: int = Field(1, ge=1, le=3, description="layers of ghost nodes: the nodes "
                            "inside with a fluid node within this many nodes along an axis (the "
                            "seed's fig. 2-2 marks three). 2 halves the lab frame's lift gap "
                            "with time.advection: galilean, whose stencil reaches two nodes")
        image_distance: float = Field(0.0, ge=0.0, le=3.0, description="least distance of the "
                                      "image point from the surface in grid spacings: 0, the "
                                      "mirror image 2 IB - G (seed eq. 52); from sqrt(3) on, "
                                      "its interpolation cell lies wholly in the fluid and no "
                                      "node of it is replaced by the boundary value")

    def _lmin(self) -> float:
        """The image point's least distance from the surface."""
        return self.params.image_distance * max(self.grid.spacing)

    def set_fluid(self, nu: float) -> None:
        super().set_fluid(nu)
        self.work = Workspace()
        self._last_position = None
        self._stage, self.corrected = 0, None

    def begin_stage(self, stage: int, adt: float) -> None:
        self._stage = stage

    def state_dict(self) -> dict:
        return {} if self._last_position is None else {"last_position": self._last_position}

    def load_state_dict(self, d: dict) -> None:
        if "last_position" in d:
            self._last_position = np.array(d["last_position"])

    def _corrected(self, position, radius) -> np.ndarray:
        """Per particle, whether its ghost values take the last pressure gradient."""
        mode = self.params.pressure_correction
        n = position.shape[0]
        if mode != "auto":
            return np.full(n, mode == "always")
        last = self._last_position
        if last is None or last.shape != position.shape:
            return np.zeros(n, bool)  # no pressure yet, or no last step
        g = self.grid
        d = position - last
        L = np.array(g.lengths)
        d = np.where(g.periodic, d - L * np.round(d / L), d)  # a wrap across a periodic side
        still = (np.abs(d) / np.array(g.spacing)).max(axis=1) < STILL
        return still & ~_near_a_wall(position, radius, g, NEAR_WALL * max(g.spacing))

    def update_geometry(self, state, origin, solid, B) -> None:
        g = self.grid
        self.solid = solid
        shape = np.array(g.shape, np.int64)
        args = (state.position, state.radius, origin, np.array(g.spacing), np.array(g.periodic),
                np.array(g.cells), shape, solid.rstart, solid.runs, self.params.layers,
                self._lmin())
        take = self.work.take
        self.inside = take("inside", (solid.runs.shape[0], 2), np.int64)
        z1i, z3, z8i, z1b = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 8), np.int64),
                             np.zeros(0, np.uint8))
        counts = build_ghosts(*args, True, z1i, self.inside, z1i, z3, z8i, z3, z1b)
        self.gstart = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        ng = int(self.gstart[-1])
        self.gnode = take("gnode", ng, np.int64)
        self.rel = take("rel", (ng, 3))
        self.target = take("target", ng)
        self.sten = take("sten", (ng, 8), np.int64)
        self.st = take("st", (ng, 3))
        self.smask = take("smask", ng, np.uint8)
        build_ghosts(*args, False, self.gstart, self.inside, self.gnode, self.rel, self.sten,
                     self.st, self.smask)

    def apply(self, fields, state, adt, groups):
        g, sr = self.grid, self.solid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        views, shape = flat(fields)
        if self._stage == 0 or self.corrected is None:  # here: fixed particles' geometry is once
            self.corrected = self._corrected(state.position, state.radius)
            self._last_position = state.position.copy()
        fl = self.fluid_solver
        phi = fl.phi if fl is not None else np.zeros((1, 1, 1))
        cp = adt * self.corrected if fl is not None else np.zeros(n)
        ghost_targets(*views, shape, self.gstart, self.gnode, self.rel, self.sten, self.st,
                      self.smask, state.velocity, state.angular_velocity, state.radius,
                      self._lmin(), phi, cp,
                      np.array([1.0 / h for h in g.spacing]), np.array(g.periodic), self.target)
        for members in groups:
            impose(*views, shape, members, state.velocity, state.angular_velocity,
                   state.position, sr.origin, np.array(g.spacing), sr.rstart, sr.runs,
                   self.inside, self.gstart, self.gnode, self.rel, self.target,
                   g.cell_volume, fp, tp)
            force[members] = fp[members]
            torque[members] = tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
