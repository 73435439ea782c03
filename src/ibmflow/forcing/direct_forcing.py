"""Direct forcing with a regularised delta kernel (Uhlmann 2005; multi-direct forcing, Breugem 2012).

Lagrangian markers cover each sphere at about one grid spacing apart (Uhlmann's N_L ~ pi/3 (12
r^2/h^2 + 1)), optionally retracted inwards by ``retraction`` h (Breugem 2012: 0.3 h). Per RK stage:
interpolate the predicted velocity to the markers with the kernel (seed eqs. 41–42),
F = (U_d - U) / dt (44–45), spread F back to the grid (46) with the marker volume
dV_l = pi h (12 r^2 + h^2) / (3 N_L). Neighbouring markers share grid nodes, so one such pass
leaves a slip at the markers. ``solver: cg`` (default) solves the markers' coupled system for the
forces that remove it to a relative residual ``tolerance`` (conjugate gradients, as in the
implicit marker systems of Taira & Colonius 2007 and Kempe & Froehlich 2012); ``solver: passes``
repeats the pass ``iterations`` times (multi-direct forcing, Luo et al. 2007, Breugem 2012),
whose slip left over is proportional to dt (docs/forcing.md). The kernel's discrete partition of
unity makes the grid force equal to the marker force to round-off (momentum exchange).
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

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")
# the preconditioner of the coupled marker system: each particle's own system, solved to this
# relative residual in at most this many Jacobi-PCG iterations
PRECONDITIONER_TOLERANCE = 1e-1
PRECONDITIONER_ITERATIONS = 16
# implicit solve: a marker system left above this relative residual has failed (it stops the run)
MARKER_FAILURE = 0.1


def sphere_markers(n: int) -> np.ndarray:
    """About n nearly uniform unit vectors, 6 m^2 with m = round(sqrt(n / 6)): cell centres of an
    m x m equiangular grid on each face of the cube, projected onto the sphere (Ronchi, Iacono &
    Paolucci 1996). The set is symmetric under reflection of each axis and under permutation of
    the axes, so a sphere on a symmetry plane of the flow feels no force across it from the
    layout of its markers (a Fibonacci lattice has no such symmetry)."""
    m = max(1, int(round((n / 6.0) ** 0.5)))
    t = np.tan(0.25 * np.pi * (-1.0 + (2.0 * np.arange(m) + 1.0) / m))
    a, b = (g.ravel() for g in np.meshgrid(t, t, indexing="ij"))
    one = np.ones_like(a)
    faces = []
    for axis in range(3):
        for sign in (1.0, -1.0):
            p = np.empty((a.size, 3))
            p[:, axis] = sign * one
            p[:, (axis + 1) % 3] = a
            p[:, (axis + 2) % 3] = b
            faces.append(p)
    pts = np.concatenate(faces)
    return pts / np.linalg.norm(pts, axis=1)[:, None]


@nb.njit(**_JIT)
def marker_stencils(position, mk_start, mk_dir, mk_r, spacing, periodic, cells, kind, B, IDX, W,
                    LOC):
    """Per marker and component: wrapped node indices (-1 outside a wall) and kernel weights along
    each axis, IDX[l, c, axis, :] and W[l, c, axis, :]; computed once per step (seed eqs. 41-43).
    LOC holds the same nodes as indices into a particle's local box of B nodes per axis (the
    wrapped interior index where a periodic axis is shorter than the box), for the marker
    system's matrix-free products."""
    for p in prange(position.shape[0]):
        idx = np.empty(4, dtype=np.int64)
        w = np.empty(4)
        for l in range(mk_start[p], mk_start[p + 1]):
            for c in range(3):
                for a in range(3):
                    off = 0.0 if c == a else -0.5
                    base = int(np.floor(position[p, a] / spacing[a] - off)) - B // 2 + 1
                    x = position[p, a] + mk_r[l] * mk_dir[l, a]
                    n = weights_1d(x, spacing[a], off, kind, idx, w)
                    for m in range(n):
                        I = wrap_index(idx[m], cells[a], periodic[a],
                                       cells[a] - (1 if (c == a and not periodic[a]) else 0))
                        IDX[l, c, a, m] = I
                        W[l, c, a, m] = w[m]
                        if I < 0:
                            LOC[l, c, a, m] = -1
                        elif periodic[a] and B >= cells[a]:
                            LOC[l, c, a, m] = I - 1
                        else:
                            LOC[l, c, a, m] = idx[m] - base


@nb.njit(cache=True, nogil=True, inline="always")
def _interp(f, ix, iy, iz, wx, wy, wz, nx):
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
    return U


@nb.njit(cache=True, nogil=True, inline="always")
def _spread(f, ix, iy, iz, wx, wy, wz, nx, val):
    for a in range(nx):
        if ix[a] < 0:
            continue
        for b in range(nx):
            if iy[b] < 0:
                continue
            wab = wx[a] * wy[b] * val
            for e in range(nx):
                if iz[e] >= 0:
                    f[ix[a], iy[b], iz[e]] += wab * wz[e]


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
                dF = ud - _interp(f, ix, iy, iz, wx, wy, wz, nx)  # dt * F_l (seed eq. 44)
                _spread(f, ix, iy, iz, wx, wy, wz, nx, dF * scale)
                val = dF * mk_dv[l]
                fs[c] += val
                add_moment(ts, c, rx, ry, rz, val)
        for d in range(3):
            force[p, d] = fs[d]
            torque[p, d] = ts[d]


@nb.njit(cache=True, nogil=True, inline="always")
def _diagonal(IDX, W, l, c, nx, scale):
    """(dV/h^3) sum w^2 over marker l's nodes inside the domain: the marker system's diagonal."""
    dd = scale
    for a in range(3):
        s2 = 0.0
        for e in range(nx):
            if IDX[l, c, a, e] >= 0:
                s2 += W[l, c, a, e] * W[l, c, a, e]
        dd *= s2
    return dd


@nb.njit(cache=True, nogil=True)
def _local_pcg(x, r, dg, bb, n0, c, LOC, W, nx, scale, tol, maxit, buf, d, q, z):
    """Jacobi-preconditioned CG on one particle's (dV/h^3) W W^T x = b in its local box, from x
    with residual r (both updated), to |r| <= tol |b|; returns the iterations taken."""
    nl = x.shape[0]
    rr = 0.0
    rz = 0.0
    for k in range(nl):
        z[k] = dg[k] * r[k]
        d[k] = z[k]
        rr += r[k] * r[k]
        rz += r[k] * z[k]
    stop = tol * tol * bb
    it = 0
    while rr > stop and rz > 0.0 and it < maxit:
        buf[:] = 0.0
        for k in range(nl):
            l = n0 + k
            _spread(buf, LOC[l, c, 0], LOC[l, c, 1], LOC[l, c, 2],
                    W[l, c, 0], W[l, c, 1], W[l, c, 2], nx, scale * d[k])
        dq = 0.0
        for k in range(nl):
            l = n0 + k
            q[k] = _interp(buf, LOC[l, c, 0], LOC[l, c, 1], LOC[l, c, 2],
                           W[l, c, 0], W[l, c, 1], W[l, c, 2], nx)
            dq += d[k] * q[k]
        if dq <= 0.0:
            break
        alpha = rz / dq
        rr = 0.0
        rzn = 0.0
        for k in range(nl):
            x[k] += alpha * d[k]
            r[k] -= alpha * q[k]
            z[k] = dg[k] * r[k]
            rr += r[k] * r[k]
            rzn += r[k] * z[k]
        beta = rzn / rz
        rz = rzn
        for k in range(nl):
            d[k] = z[k] + beta * d[k]
        it += 1
    return it


@nb.njit(**_JIT)
def force_markers_cg(u, v, w, members, velocity, omega, mk_start, mk_dir, mk_r, mk_dv, IDX, W,
                     LOC, dims, nx, h3, tol, maxit, X, warm, force, torque, iters):
    """Marker forces that meet u = U_d at every marker of ``members`` to a relative residual
    ``tol``: per particle and component the system (dV/h^3) W W^T x = U_d - W u (W the kernel
    interpolation, W^T the spreading) by Jacobi-preconditioned conjugate gradients, matrix-free
    in the particle's local box, from the guess ``warm`` X (the same stage of the last step,
    rescaled); then u += (dV/h^3) W^T x, and X holds x. Writes the impulse per unit density."""
    for m in prange(members.shape[0]):
        p = members[m]
        n0, n1 = mk_start[p], mk_start[p + 1]
        nl = n1 - n0
        buf = np.zeros((dims[0], dims[1], dims[2]))
        b = np.zeros(nl)
        x = np.zeros(nl)
        r = np.zeros(nl)
        d = np.zeros(nl)
        q = np.zeros(nl)
        z = np.zeros(nl)
        dg = np.zeros(nl)
        fs = np.zeros(3)
        ts = np.zeros(3)
        most = 0
        for c in range(3):
            f = u if c == 0 else (v if c == 1 else w)
            scale = mk_dv[n0] / h3 if nl > 0 else 0.0  # one marker volume per particle
            for k in range(nl):
                l = n0 + k
                rx, ry, rz = mk_r[l] * mk_dir[l, 0], mk_r[l] * mk_dir[l, 1], mk_r[l] * mk_dir[l, 2]
                ud = rigid_velocity(c, p, velocity, omega, rx, ry, rz)
                b[k] = ud - _interp(f, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2],
                                    W[l, c, 0], W[l, c, 1], W[l, c, 2], nx)
                dd = _diagonal(IDX, W, l, c, nx, scale)
                dg[k] = 1.0 / dd if dd > 0.0 else 0.0  # a marker with no node inside: no force
                if dd <= 0.0:
                    b[k] = 0.0
                x[k] = warm * X[l, c] if dd > 0.0 else 0.0
            bb = 0.0
            for k in range(nl):
                bb += b[k] * b[k]
            for k in range(nl):
                r[k] = b[k]
            if warm != 0.0:  # r = b - A x0
                buf[:] = 0.0
                for k in range(nl):
                    l = n0 + k
                    _spread(buf, LOC[l, c, 0], LOC[l, c, 1], LOC[l, c, 2],
                            W[l, c, 0], W[l, c, 1], W[l, c, 2], nx, scale * x[k])
                for k in range(nl):
                    l = n0 + k
                    r[k] -= _interp(buf, LOC[l, c, 0], LOC[l, c, 1], LOC[l, c, 2],
                                    W[l, c, 0], W[l, c, 1], W[l, c, 2], nx)
            it = _local_pcg(x, r, dg, bb, n0, c, LOC, W, nx, scale, tol, maxit, buf, d, q, z)
            most = max(most, it)
            for k in range(nl):
                l = n0 + k
                _spread(f, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2],
                        W[l, c, 0], W[l, c, 1], W[l, c, 2], nx, scale * x[k])
                rx, ry, rz = mk_r[l] * mk_dir[l, 0], mk_r[l] * mk_dir[l, 1], mk_r[l] * mk_dir[l, 2]
                X[l, c] = x[k]
                val = x[k] * mk_dv[l]
                fs[c] += val
                add_moment(ts, c, rx, ry, rz, val)
        for e in range(3):
            force[p, e] = fs[e]
            torque[p, e] = ts[e]
        iters[p] = most


@nb.njit(cache=True, nogil=True)
def _spread_component(buf, c, IDX, W, nx, vals):
    """buf += sum_l vals[l] delta_h(x - X_l) on component c's nodes (serial: markers share nodes)."""
    for l in range(vals.shape[0]):
        if vals[l] != 0.0:
            _spread(buf, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                    W[l, c, 2], nx, vals[l])


@nb.njit(**_JIT)
def _interp_component(f, c, IDX, W, nx, ok, out):
    for l in prange(out.shape[0]):
        out[l] = _interp(f, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                         W[l, c, 2], nx) if ok[l] else 0.0


@nb.njit(**_JIT)
def _marker_targets(c, velocity, omega, mk_start, mk_dir, mk_r, out):
    for p in prange(mk_start.shape[0] - 1):
        for l in range(mk_start[p], mk_start[p + 1]):
            r = mk_r[l]
            out[l] = rigid_velocity(c, p, velocity, omega, r * mk_dir[l, 0], r * mk_dir[l, 1],
                                    r * mk_dir[l, 2])


@nb.njit(**_JIT)
def _local_marker_solve(bvec, c, mk_start, IDX, W, LOC, dims, nx, scale, tol, maxit, out):
    """out = M_p^-1 bvec per particle p and component c, M_p = (dV/h^3) W W^T the marker system
    of p alone in its local box (Jacobi-preconditioned CG to relative residual tol)."""
    for p in prange(mk_start.shape[0] - 1):
        n0, n1 = mk_start[p], mk_start[p + 1]
        nl = n1 - n0
        buf = np.zeros((dims[0], dims[1], dims[2]))
        x = np.zeros(nl)
        r = np.zeros(nl)
        d = np.zeros(nl)
        q = np.zeros(nl)
        z = np.zeros(nl)
        dg = np.zeros(nl)
        sc = scale[n0] if nl > 0 else 0.0
        bb = 0.0
        for k in range(nl):
            dd = _diagonal(IDX, W, n0 + k, c, nx, sc)
            dg[k] = 1.0 / dd if dd > 0.0 else 0.0
            r[k] = bvec[n0 + k] if dd > 0.0 else 0.0
            bb += r[k] * r[k]
        _local_pcg(x, r, dg, bb, n0, c, LOC, W, nx, sc, tol, maxit, buf, d, q, z)
        for k in range(nl):
            out[n0 + k] = x[k]


class DirectForcing(ForcingScheme):
    stage = "pre_projection"

    class Params(CouplingParams):
        kind: Literal["direct_forcing"] = "direct_forcing"
        virtual_mass: Annotated[float, Field(ge=0.0, le=4.0)] = Field(
            2.0, description="virtual-mass coefficient C_V of the stabilised particle update "
                             "(Schwarz et al. 2015); 2 for the solved marker system, which moves "
                             "the kernel's shell of fluid with the particle within a step (C_V = 1 "
                             "grows 3.5 % per step at density ratio 1.05, 5 cells per diameter)")
        kernel: Literal["peskin4", "roma3"] = Field("roma3", description="regularised delta kernel")
        retraction: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
            0.3, description="inward marker retraction in grid spacings (Breugem 2012: 0.3)")
        solver: Literal["cg", "passes"] = Field(
            "cg", description="cg: the marker system solved to `tolerance`; passes: `iterations` "
                              "multi-direct forcing passes (Breugem 2012)")
        tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = Field(
            1e-6, description="cg: relative residual of the marker velocities")
        viscous_tolerance: Annotated[float, Field(gt=0.0, lt=1.0)] = Field(
            1e-3, description="cg with an implicit time.viscous: relative residual of the "
                              "marker velocities in the system coupled through the implicit "
                              "viscous solve (each iteration one Helmholtz solve)")
        max_iterations: Annotated[int, Field(ge=1, le=500)] = Field(
            50, description="cg: iterations per particle, component and stage at most")
        iterations: Annotated[int, Field(ge=1, le=20)] = Field(
            2, description="passes: multi-direct forcing passes per stage (Luo 2007, Breugem 2012)")
        marker_spacing: Annotated[float, Field(gt=0.3, le=2.0)] = Field(
            1.0, description="marker spacing on the surface in grid spacings")

    @classmethod
    def large_dt_refusal(cls, params) -> str:
        if params.solver != "cg":
            return ("direct_forcing with solver: passes forces the fluid outside the implicit "
                    "viscous solve; use solver: cg, whose marker system includes it")
        return ""

    def __init__(self, params, grid, rho_f):
        super().__init__(params, grid, rho_f)
        self.margin = SUPPORT[params.kernel] // 2 + 2
        self._radii = None
        self.last_iterations = 0  # cg: the most iterations any particle needed, last stage
        self._stage, self._adt = 0, 0.0
        self._pending = None
        # Crank–Nicolson: (V, W, M^-1 per axis, I^-1), the particles' velocities before this
        # stage's impulse and their mobilities (rho_f over mass), set by the coupling per stage
        self.stage_motion = None
        self.step_residual = 0.0  # implicit solve: the largest relative residual of the step

    def solve_failure(self) -> str:
        """Why the last step's marker solve failed ('' if it did not)."""
        if not self._implicit() or self.step_residual <= MARKER_FAILURE:
            return ""
        return (f"the marker system inside the implicit viscous solve ended at relative residual "
                f"{self.step_residual:.3g} (tolerance {self.params.viscous_tolerance:g}, failure "
                f"above {MARKER_FAILURE:g}; max_iterations {self.params.max_iterations})")

    def update_geometry(self, state, origin, alpha, B) -> None:
        if self._radii is None or not np.array_equal(self._radii, state.radius):
            self._build_markers(state)
        g = self.grid
        self.B = B
        self.dims = np.array([g.cells[a] if g.periodic[a] and B >= g.cells[a] else B
                              for a in range(3)], dtype=np.int64)
        marker_stencils(state.position, self.mk_start, self.mk_dir, self.mk_r, np.array(g.spacing),
                        np.array(g.periodic), np.array(g.cells), KERNELS[self.params.kernel], B,
                        self.IDX, self.W, self.LOC)

    def _build_markers(self, state) -> None:
        h = min(self.grid.spacing)
        hm = self.params.marker_spacing * h
        starts, dirs, rs, dvs = [0], [], [], []
        for r in state.radius:
            rm = r - self.params.retraction * h
            n = max(6, int(round(np.pi / 3 * (12 * rm**2 / hm**2 + 1))))
            dirs.append(sphere_markers(n))
            n = len(dirs[-1])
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
        self.LOC = np.full((self.mk_r.size, 3, 3, nk), -1, np.int64)
        self.W = np.zeros((self.mk_r.size, 3, 3, nk))
        self._iters = np.zeros(len(state.radius), np.int64)
        self._X = np.zeros((3, self.mk_r.size, 3))  # cg: last marker solution per RK stage
        self._X_adt = np.zeros(3)
        if self._pending is not None:
            self._take_pending()

    def begin_stage(self, stage: int, adt: float) -> None:
        self._stage, self._adt = stage, adt

    def state_dict(self) -> dict:
        if self.params.solver != "cg" or self._radii is None:
            return {}
        return {"marker_x": self._X, "marker_x_adt": self._X_adt}

    def load_state_dict(self, d: dict) -> None:
        if "marker_x" in d:  # taken up when the markers are built, or now if they are
            self._pending = (np.array(d["marker_x"]), np.array(d["marker_x_adt"]))
            if self._radii is not None:
                self._take_pending()

    def _take_pending(self) -> None:
        X, adt = self._pending
        if X.shape != self._X.shape:
            raise ValueError(f"checkpoint forcing/scheme_marker_x has shape {X.shape}, these "
                             f"markers need {self._X.shape}")
        self._X[...], self._X_adt[...] = X, adt
        self._pending = None

    def _implicit(self) -> bool:
        fl = self.fluid_solver
        return fl is not None and fl.viscous != "explicit" and self.params.solver == "cg"

    def _apply_implicit(self, fields, state, adt):
        """Marker forces inside the implicit viscous solve: find the marker impulses x with

            S P (u* + H^-1 P (dV/h^3) S^T x) = R^T (V - M^-1 R x),

        H = 1 - theta nu alpha dt L each component's Helmholtz operator of the stage, P the
        projection on divergence-free fields (with a held flow rate, on fields that carry none),
        S the kernel interpolation at every marker of every particle: the no-slip constraint of
        Taira & Colonius (2007, eq. 12) with the viscous operator exact instead of expanded, met
        after the step's projection. Met before it instead, the projection's pressure increment
        moved the markers again, and the next step's forcing relaxed that over tens of steps at
        100x the explicit limit (a sheared suspension's wall stress 6 % low after 50 steps). The
        right side is the particles' rigid motion at the end of the stage: ``stage_motion``'s
        velocity V before this stage's impulse, less that impulse R x (rho_f sum dV x, and its
        moment) over the particles' masses M (mass and virtual mass; zero mobility for fixed and
        prescribed particles), as in the implicit coupling of Tschisgale, Kempe & Froehlich
        (2018, JCP 339, 432). Particle and fluid then agree at the end of each stage whatever
        dt is against the particle relaxation time, and near walls and neighbours whose
        resistance no estimate holds. S P H^-1 P S^T + R^T M^-1 R is symmetric positive
        semi-definite in the marker-volume inner product: flexible conjugate gradients over the
        three components at once (rotation couples them), each iteration one Helmholtz solve
        per component and two Poisson solves, preconditioned per particle (its marker system
        and, by Woodbury, its rigid term); warm start from the same stage of the last step; the
        best iterate is kept. Without ``stage_motion`` the particles' velocities are held."""
        g, fl = self.grid, self.fluid_solver
        cn = fl.stage_cn
        nx = SUPPORT[self.params.kernel]
        k = self._stage
        warm = adt / self._X_adt[k] if self._X_adt[k] > 0.0 else 0.0
        scale = self.mk_dv / g.cell_volume
        dvol = self.mk_dv[:, None]
        nm = self.mk_r.size
        n = len(state)
        starts = self.mk_start[:-1]
        owner = np.repeat(np.arange(n), np.diff(self.mk_start))
        rvec = self.mk_r[:, None] * self.mk_dir
        ok = np.stack([np.all(np.any((self.IDX[:, c] >= 0) & (self.W[:, c] != 0.0), axis=2),
                              axis=1) for c in range(3)], axis=1)
        motion = self.stage_motion
        if motion is None:
            vb, wb = state.velocity, state.angular_velocity
        else:
            vb, wb, minv, iinv = motion
        target = vb[owner] + np.cross(wb[owner], rvec)

        def rmat(x):  # R x per particle, (n, 6): the impulses and their moments
            J = x * dvol
            return np.concatenate([np.add.reduceat(J, starts, axis=0),
                                   np.add.reduceat(np.cross(rvec, J), starts, axis=0)], axis=1)

        def rigid(x):  # R^T M^-1 R x
            y = rmat(x)
            return (y[:, :3] * minv)[owner] + np.cross((y[:, 3:] * iinv[:, None])[owner], rvec)

        def dot(a, b):
            return float(np.sum(dvol * a * b))

        def precond(rv):
            # each particle's own marker system M_p = (dV/h^3) S_p S_p^T, the operator at
            # cn = 0 without the rigid term, solved inexactly in its local box (flexible CG)
            out = np.zeros((nm, 3))
            col = np.zeros(nm)
            for c in range(3):
                col[:] = 0.0
                _local_marker_solve(np.ascontiguousarray(rv[:, c]), c, self.mk_start, self.IDX,
                                    self.W, self.LOC, self.dims, nx, scale,
                                    PRECONDITIONER_TOLERANCE, PRECONDITIONER_ITERATIONS, col)
                out[:, c] = col
            return out

        if motion is not None and (np.any(minv) or np.any(iinv)):
            # the rigid term in the preconditioner too, per particle by Woodbury:
            # (M + R^T C R)^-1 = M^-1 - Z C (1 + G C)^-1 R M^-1, Z = M^-1 R^T, G = R Z (6 x 6),
            # C the mobilities; Z from the six rigid motions of every particle at once
            base = precond
            mob = np.concatenate([minv, np.repeat(iinv[:, None], 3, axis=1)], axis=1)  # (n, 6)

            Z = []
            for e in np.eye(3):
                Z.append(base(np.broadcast_to(e, (nm, 3)).copy()))
            for e in np.eye(3):
                Z.append(base(np.cross(e, rvec)))
            G = np.stack([rmat(z) for z in Z], axis=2)  # G[p, :, k] = R Z_k
            inv = np.linalg.inv(np.eye(6)[None] + G * mob[:, None, :])

            def precond(rv):
                z0 = base(rv)
                y = np.einsum("pij,pj->pi", inv, rmat(z0)) * mob
                return z0 - sum(Zk * y[owner, k][:, None] for k, Zk in enumerate(Z))

        col = np.empty(nm)

        def apply_a(d):
            # S P H^-1 P S^T d: spread, its divergence-free part, the implicit viscous
            # response, the divergence-free part of that at the markers; the field returned
            # (H^-1 P S^T d) is what the step's own projection then makes divergence-free
            bufs = []
            for c in range(3):
                buf = np.zeros_like(fields[c])
                _spread_component(buf, c, self.IDX, self.W, nx, scale * d[:, c])
                bufs.append(buf)
            bufs = list(fl.project_copy(bufs, homogeneous=True))
            for c in range(3):
                fl.helmholtz_inverse(c, bufs[c], cn)
            seen = fl.project_copy(bufs, homogeneous=True)
            q = np.empty((nm, 3))
            for c in range(3):
                _interp_component(seen[c], c, self.IDX, self.W, nx, ok[:, c], col)
                q[:, c] = col
            if motion is not None:
                q += np.where(ok, rigid(d), 0.0)
            return q, bufs

        b = np.empty((nm, 3))
        # the constraint holds after the step's projection: S P (u* + H^-1 P S^T x) = U_d
        star = fl.project_copy(fields, homogeneous=False)
        for c in range(3):
            _interp_component(star[c], c, self.IDX, self.W, nx, ok[:, c], col)
            b[:, c] = target[:, c] - col
        b = np.where(ok, b, 0.0)
        bb = dot(b, b)
        x = np.where(ok, warm * self._X[k], 0.0)
        Y = [np.zeros_like(f) for f in fields]
        r = b.copy()
        if warm != 0.0 and bb > 0.0:
            qq, F = apply_a(x)
            r -= qq
            for Yc, Fc in zip(Y, F):
                Yc += Fc
        z = precond(r)
        d = z.copy()
        rr = dot(r, r)
        rz = dot(r, z)
        tol2 = self.params.viscous_tolerance ** 2
        it = 0
        best = (rr, x.copy())
        while rr > tol2 * bb and rz > 0.0 and it < self.params.max_iterations:
            qq, F = apply_a(d)
            dq = dot(d, qq)
            if dq <= 0.0:
                break
            alpha = rz / dq
            x += alpha * d
            for Yc, Fc in zip(Y, F):
                Yc += alpha * Fc
            r_old = r.copy()
            r -= alpha * qq
            z = precond(r)
            rzn = dot(r - r_old, z)  # flexible CG (Polak-Ribiere): z is inexact
            rr = dot(r, r)
            d = z + max(rzn / rz, 0.0) * d
            rz = dot(r, z)
            it += 1
            if rr < best[0]:  # the residual of CG is not monotone: keep the best iterate
                best = (rr, x.copy())
        if best[0] < rr:  # Y = H^-1 P S^T x is linear in x: one more product gives the best's
            rr, x = best
            Y = apply_a(x)[1]
        res = (rr / bb) ** 0.5 if bb > 0.0 else 0.0
        self.step_residual = max(self.step_residual, res) if k > 0 else res
        for f, Yc in zip(fields, Y):
            f += Yc
        self._X[k] = x
        self._X_adt[k] = adt
        self.last_iterations = it
        J = x * dvol  # marker impulses per unit density
        force = np.add.reduceat(J, starts, axis=0) if nm else np.zeros((0, 3))
        torque = np.add.reduceat(np.cross(rvec, J), starts, axis=0) if nm else np.zeros((0, 3))
        return self.rho_f * force / adt, self.rho_f * torque / adt

    def apply(self, fields, state, adt, groups):
        if self._implicit():
            return self._apply_implicit(fields, state, adt)
        g = self.grid
        n = len(state)
        force = np.zeros((n, 3))
        torque = np.zeros((n, 3))
        fp, tp = np.zeros((n, 3)), np.zeros((n, 3))
        nx = SUPPORT[self.params.kernel]
        if self.params.solver == "cg":
            k = self._stage
            warm = adt / self._X_adt[k] if self._X_adt[k] > 0.0 else 0.0
            for members in groups:
                force_markers_cg(*fields, members, state.velocity, state.angular_velocity,
                                 self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.IDX,
                                 self.W, self.LOC, self.dims, nx, g.cell_volume,
                                 self.params.tolerance, self.params.max_iterations,
                                 self._X[k], warm, fp, tp, self._iters)
                force[members] += fp[members]
                torque[members] += tp[members]
            self._X_adt[k] = adt
            self.last_iterations = int(self._iters.max(initial=0))
            return self.rho_f * force / adt, self.rho_f * torque / adt
        for _ in range(self.params.iterations):
            for members in groups:
                force_markers(*fields, members, state.velocity, state.angular_velocity,
                              self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.IDX, self.W,
                              nx, g.cell_volume, fp, tp)
                force[members] += fp[members]
                torque[members] += tp[members]
        return self.rho_f * force / adt, self.rho_f * torque / adt
