"""Ghost-cell immersed boundary (Tseng & Ferziger 2003; Luo et al. 2016), as a discrete forcing.

Inside each sphere, a node with at least one fluid node among its six neighbours (the reach of the
second-order stencil) is a ghost node (Tseng & Ferziger 2003; one layer, where the seed's fig. 2-2
marks three; ``layers`` takes up to three, docs/forcing.md, "Ghost cell's frame gap"). For a ghost
node G the boundary point IB is its projection on the surface and the mirror point M = 2 IB - G
lies in the fluid; phi_M is interpolated trilinearly from the 8 surrounding nodes (the 3-D form of
the seed's bilinear eqs. 47–51), where a node of that stencil that is itself inside the body is
replaced by the boundary value (the reduced stencil of seed fig. 2-3), and phi_G = 2 phi_IB - phi_M
(52). ``image_distance`` moves the image point farther out, to where no node of its stencil is
inside; ``extrapolation: quadratic`` adds a second one a grid spacing beyond it and takes the
parabola through u_IB and both (the geometry is in ibmflow.forcing.ghost_nodes). Deeper nodes
take the rigid-body velocity. The values are imposed on the predicted velocity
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
from ibmflow.forcing.geometry import add_moment, rigid_velocity
from ibmflow.forcing.ghost_nodes import build_ghosts
from ibmflow.forcing.solid import _first, _moment, _prefetch_run, flat, run_rigid
from ibmflow.prefetch import AHEAD, prefetch
from ibmflow.workspace import Workspace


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
                  lmin, hstep, phi, cp, dinv, periodic, target):
    """The value every ghost node takes, from the field before any is set: 2 u_IB - u_M (seed
    eq. 52), u_IB the rigid velocity at the node's projection on the surface; with the image
    point M farther out than the mirror (l > |G - IB|), the line through u_IB and u_M taken at
    G: u_IB + (|G - IB| / l)(u_IB - u_M); with two image points (the stencil's second slot, at
    l + hstep), the parabola through u_IB and both. Particles in
    parallel (reads only). Where cp[p] = alpha dt != 0 the ghost node's value is meant for the
    projected field the stage ends with: cp grad(phi) of the last pressure is added to it (Kim &
    Moin 1985's boundary condition for the intermediate velocity), so the projection moves it
    by cp grad(phi_new - phi), not cp grad(phi_new). The mirror point is read from u* as it is:
    corrected there too, the ghost value would take twice the pressure gradient, a feedback
    that grew without bound within 52 steps (docs/forcing.md)."""
    s1, s2 = shape[1], shape[2]
    npts = smask.shape[1]
    for p in prange(radius.shape[0]):
        r = radius[p]
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            end = gstart[3 * p + c + 1]
            for g in range(gstart[3 * p + c], end):
                if g + AHEAD < end:  # the mirror stencil's four rows of a ghost ahead
                    for m in range(0, 8 * npts, 2):
                        prefetch(f, sten[g + AHEAD, m])
                d = np.sqrt(rel[g, 0] ** 2 + rel[g, 1] ** 2 + rel[g, 2] ** 2)
                ub = rigid_velocity(c, p, velocity, omega, rel[g, 0] * r / d, rel[g, 1] * r / d,
                                    rel[g, 2] * r / d)
                phi0 = 0.0
                phi1 = 0.0
                for kk in range(npts):
                    phim = 0.0
                    m = 0
                    for di in range(2):
                        for dj in range(2):
                            for dk in range(2):
                                wgt = (st[g, 3 * kk] if di == 1 else 1.0 - st[g, 3 * kk]) * \
                                    (st[g, 3 * kk + 1] if dj == 1 else 1.0 - st[g, 3 * kk + 1]) * \
                                    (st[g, 3 * kk + 2] if dk == 1 else 1.0 - st[g, 3 * kk + 2])
                                val = ub if (smask[g, kk] >> m) & 1 else f[sten[g, 8 * kk + m]]
                                phim += wgt * val
                                m += 1
                    if kk == 0:
                        phi0 = phim
                    else:
                        phi1 = phim
                e = r - d  # the ghost's depth
                l1 = max(e, lmin)
                if npts == 1 and l1 == e:  # the mirror point, eq. 52
                    target[g] = 2.0 * ub - phi0
                elif npts == 1:
                    target[g] = ub + e / l1 * (ub - phi0)
                else:  # Lagrange through (0, u_IB), (l1, phi_0), (l2, phi_1), at -e
                    l2 = l1 + hstep
                    target[g] = ((e + l1) * (e + l2) / (l1 * l2) * ub
                                 - e * (e + l2) / (l1 * hstep) * phi0
                                 + e * (e + l1) / (l2 * hstep) * phi1)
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


# the least image distance (grid spacings) of the quadratic extrapolation: beyond sqrt(3) h
# from a convex surface no node of the point's cell is inside
QUADRATIC_IMAGE = 1.75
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
        extrapolation: Literal["linear", "quadratic"] = Field(
            "linear", description="ghost values from the line through u_IB and the image "
            "point, or from the parabola through u_IB, the image point and a second one a grid "
            "spacing farther out (needs image_distance >= 1.75, so that no stencil node of "
            "either is replaced by the boundary value)")

    @classmethod
    def check(cls, params, scene) -> list[tuple[str, str]]:
        errors = super().check(params, scene)
        if params.extrapolation == "quadratic" and params.image_distance < QUADRATIC_IMAGE:
            errors.append(("forcing.image_distance", f"extrapolation: quadratic needs the image "
                           f"point at least {QUADRATIC_IMAGE} grid spacings from the surface "
                           f"(this scene: {params.image_distance}), so that its interpolation "
                           "cell lies in the fluid; set it to 1.75 or more, or use linear"))
        return errors

    def _npts(self) -> int:
        """Image points per ghost node."""
        return 2 if self.params.extrapolation == "quadratic" else 1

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
        k = self._npts()
        args = (state.position, state.radius, origin, np.array(g.spacing), np.array(g.periodic),
                np.array(g.cells), shape, solid.rstart, solid.runs, self.params.layers,
                self._lmin(), k)
        take = self.work.take
        self.inside = take("inside", (solid.runs.shape[0], 2), np.int64)
        z1i, z3, z8i, z1b = (np.zeros(0, np.int64), np.zeros((0, 3)),
                             np.zeros((0, 8 * k), np.int64), np.zeros((0, k), np.uint8))
        counts = build_ghosts(*args, True, z1i, self.inside, z1i, z3, z8i, z3, z1b)
        self.gstart = np.concatenate(([0], np.cumsum(counts))).astype(np.int64)
        ng = int(self.gstart[-1])
        self.gnode = take("gnode", ng, np.int64)
        self.rel = take("rel", (ng, 3))
        self.target = take("target", ng)
        self.sten = take("sten", (ng, 8 * k), np.int64)
        self.st = take("st", (ng, 3 * k))
        self.smask = take("smask", (ng, k), np.uint8)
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
                      self._lmin(), max(g.spacing), phi, cp,
                      np.array([1.0 / h for h in g.spacing]), np.array(g.periodic), self.target)
        for members in groups:
            impose(*views, shape, members, state.velocity, state.angular_velocity,
                   state.position, sr.origin, np.array(g.spacing), sr.rstart, sr.runs,
                   self.inside, self.gstart, self.gnode, self.rel, self.target,
                   g.cell_volume, fp, tp)
            force[members] = fp[members]
            torque[members] = tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
