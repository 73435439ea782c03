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

import numba
import numpy as np
from pydantic import Field

from ibmflow.forcing.base import CouplingParams, ForcingScheme
from ibmflow.forcing.kernels import KERNELS, SUPPORT
from ibmflow.forcing.marker_solve import force_markers_cg, marker_preconditioner, spread_boxes
from ibmflow.forcing.markers import (force_markers, interp_component, marker_stencils,
                                     sphere_markers)

# the preconditioner of the coupled marker system: each particle's own system solved (twice in
# the least-squares commutator) to this relative residual in at most this many Jacobi-PCG
# iterations
PRECONDITIONER_TOLERANCE = 1e-1
PRECONDITIONER_ITERATIONS = 16
# implicit solve: a marker system left above this relative residual has failed (it stops the run)
MARKER_FAILURE = 0.1
# implicit solve: it stops when this many iterations brought no smaller residual (a crowded
# suspension's residual levels off near 1e-3 and then wanders: docs/forcing.md)
STALLED = 6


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
            10, description="cg: iterations per particle, component and stage at most (the "
                            "solve goes on from the last step's solution, so a steady state "
                            "meets the constraint whatever the cap; docs/forcing.md)")
        viscous_max_iterations: Annotated[int, Field(ge=1, le=500)] = Field(
            50, description="cg with an implicit time.viscous: iterations of the system "
                            "coupled through the implicit viscous solve per stage at most")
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
        # implicit solve over the run: stages, iterations summed, most iterations, worst residual
        self.solve_stats = [0, 0, 0, 0.0]

    def solve_failure(self) -> str:
        """Why the last step's marker solve failed ('' if it did not)."""
        if not self._implicit() or self.step_residual <= MARKER_FAILURE:
            return ""
        return (f"the marker system inside the implicit viscous solve ended at relative residual "
                f"{self.step_residual:.3g} (tolerance {self.params.viscous_tolerance:g}, failure "
                f"above {MARKER_FAILURE:g}; viscous_max_iterations "
                f"{self.params.viscous_max_iterations})")

    def update_geometry(self, state, origin, solid, B) -> None:
        if self._radii is None or not np.array_equal(self._radii, state.radius):
            self._build_markers(state)
        g = self.grid
        self.B = B
        self.dims = np.array([g.cells[a] if g.periodic[a] and B >= g.cells[a] else B
                              for a in range(3)], dtype=np.int64)
        shape = (len(state.radius), 3, 3, int(self.dims.max()))
        if getattr(self, "GMAP", None) is None or self.GMAP.shape != shape:
            self.GMAP = np.full(shape, -1, np.int64)
        marker_stencils(state.position, self.mk_start, self.mk_dir, self.mk_r, np.array(g.spacing),
                        np.array(g.periodic), np.array(g.cells), KERNELS[self.params.kernel], B,
                        self.IDX, self.W, self.LOC, self.GMAP)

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

    def _apply_implicit(self, fields, state, adt, groups):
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
        per component and two Poisson solves, preconditioned per particle (the least-squares
        commutator of its marker system with the Helmholtz operator and, by Woodbury, its rigid
        term); warm start from the same stage of the last step; the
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

        coef = np.array([cn / sp**2 for sp in g.spacing])
        threads = numba.get_num_threads()

        def precond(rv):
            # per particle, the least-squares commutator M_p^-1 (dV/h^3) S_p H S_p^T M_p^-1
            # (H = 1 - cn L in the particle's box; M_p = (dV/h^3) S_p S_p^T its own marker
            # system, the operator at cn = 0 without the rigid term, solved inexactly in the
            # box: flexible CG); at cn = 0, M_p^-1
            out = np.zeros((nm, 3))
            col = np.zeros(nm)
            for c in range(3):
                col[:] = 0.0
                marker_preconditioner(np.ascontiguousarray(rv[:, c]), c, self.mk_start,
                                      self.LOC, self.W, self.dims, nx, scale,
                                      PRECONDITIONER_TOLERANCE, PRECONDITIONER_ITERATIONS, coef,
                                      cn > 0.0, col, threads)
                out[:, c] = col
            return out

        rigid_start = None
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

            def rigid_start(x):
                # x plus the preconditioner's rigid patterns Z c that carry, per particle, the
                # impulse its loads give it over the stage (R x = M (V - v_start) in its free
                # directions): the free flight then cancels in the residual instead of dominating it
                want = np.concatenate([vb - state.velocity, wb - state.angular_velocity], axis=1)
                free = mob > 0.0
                gap = np.where(free, want / np.where(free, mob, 1.0) - rmat(x), 0.0)
                c = np.linalg.solve(G, gap[:, :, None])[:, :, 0]
                return x + np.where(ok, sum(Zk * c[owner, k][:, None] for k, Zk in enumerate(Z)),
                                    0.0)

        col = np.empty(nm)

        def apply_a(d):
            # S P H^-1 P S^T d: spread, its divergence-free part, the implicit viscous
            # response, the divergence-free part of that at the markers; the field returned
            # (H^-1 P S^T d) is what the step's own projection then makes divergence-free
            bufs = []
            for c in range(3):
                buf = np.zeros_like(fields[c])
                vals = np.ascontiguousarray(scale * d[:, c])
                for members in groups:  # boxes of a colour group do not overlap
                    spread_boxes(buf, c, members, self.mk_start, self.LOC, self.W, self.GMAP,
                                 self.dims, nx, vals, threads)
                bufs.append(buf)
            bufs = list(fl.project_copy(bufs, homogeneous=True))
            for c in range(3):
                fl.helmholtz_inverse(c, bufs[c], cn)
            seen = fl.project_copy(bufs, homogeneous=True)
            q = np.empty((nm, 3))
            for c in range(3):
                interp_component(seen[c], c, self.IDX, self.W, nx, ok[:, c], col)
                q[:, c] = col
            if motion is not None:
                q += np.where(ok, rigid(d), 0.0)
            return q, bufs

        b = np.empty((nm, 3))
        # the constraint holds after the step's projection: S P (u* + H^-1 P S^T x) = U_d
        star = fl.project_copy(fields, homogeneous=False)
        for c in range(3):
            interp_component(star[c], c, self.IDX, self.W, nx, ok[:, c], col)
            b[:, c] = target[:, c] - col
        b = np.where(ok, b, 0.0)
        # the tolerance is relative to the flow's velocities at the markers (the predicted
        # field, the particles' motion at the step's start), not to |b|: past the relaxation
        # time the loads' free flight F dt / m dominates b, and a residual relative to it
        # leaves errors of many times the flow's speed
        rest = np.where(ok, state.velocity[owner] + np.cross(state.angular_velocity[owner], rvec),
                        0.0)
        flow = dot(np.where(ok, target - b, 0.0), np.where(ok, target - b, 0.0)) + dot(rest, rest)
        bb = dot(b, b)
        bb = min(bb, flow) if flow > 0.0 else bb
        x = np.where(ok, warm * self._X[k], 0.0)
        if rigid_start is not None and bb > 0.0:
            x = rigid_start(x)
        Y = [np.zeros_like(f) for f in fields]
        r = b.copy()
        if (warm != 0.0 or rigid_start is not None) and bb > 0.0:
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
        best_it = 0
        self.last_exit = "" if rz > 0.0 or rr <= tol2 * bb else f"preconditioner not positive (r.z = {rz:.3g})"
        while (rr > tol2 * bb and rz > 0.0 and it < self.params.viscous_max_iterations
               and it - best_it < STALLED):
            qq, F = apply_a(d)
            dq = dot(d, qq)
            if dq <= 0.0:
                self.last_exit = f"operator not positive (d.Ad = {dq:.3g})"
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
                best_it = it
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
        st = self.solve_stats
        st[0], st[1], st[2], st[3] = st[0] + 1, st[1] + it, max(st[2], it), max(st[3], res)
        J = x * dvol  # marker impulses per unit density
        force = np.add.reduceat(J, starts, axis=0) if nm else np.zeros((0, 3))
        torque = np.add.reduceat(np.cross(rvec, J), starts, axis=0) if nm else np.zeros((0, 3))
        return self.rho_f * force / adt, self.rho_f * torque / adt

    def apply(self, fields, state, adt, groups):
        if self._implicit():
            return self._apply_implicit(fields, state, adt, groups)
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
                                 self.mk_start, self.mk_dir, self.mk_r, self.mk_dv, self.LOC,
                                 self.W, self.GMAP, self.dims, nx, g.cell_volume,
                                 self.params.tolerance, self.params.max_iterations,
                                 self._X[k], warm, fp, tp, self._iters,
                                 numba.get_num_threads())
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
