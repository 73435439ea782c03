"""Direct forcing's marker system inside the implicit viscous solve (``time.viscous``
crank_nicolson or backward_euler with ``solver: cg``): one call per stage."""

from __future__ import annotations

import warnings

import numba
import numpy as np

from ibmflow.fluid.mixed import MixedResponse
from ibmflow.fluid.operators import fill_ghosts
from ibmflow.forcing.kernels import KERNELS, SUPPORT
from ibmflow.forcing.marker_reference import ReferencePreconditioner
from ibmflow.forcing.marker_solve import marker_preconditioner, spread_boxes
from ibmflow.forcing.markers import interp_component

# the preconditioner of the coupled marker system: each particle's own system solved (twice in
# the least-squares commutator) to this relative residual in at most this many Jacobi-PCG
# iterations
PRECONDITIONER_TOLERANCE = 1e-1
PRECONDITIONER_ITERATIONS = 16
# the flow's velocities at the markers, the reference of the relative residual, count no
# smaller than this fraction of the scene's largest imposed speed (``speed_scale``): at
# rest the loads' free flight (adhesion) dominates b and the flow there is 1e-3 of it, a
# reference no solve meets to 1e-3 (a resting suspension failed at 0.5, slip 0.06 um/s)
SPEED_FLOOR = 1e-3


def _mixed(df, fl, g):
    """The fused response of ``fluid/mixed.py`` where the grid allows it (x, y periodic, walls
    normal to z), built once; None elsewhere (the solves one by one)."""
    held = fl.drive.axis if fl.drive.kind == "bulk_velocity" else -1
    if not MixedResponse.applies(g) or held == 2:
        return None
    m = getattr(df, "_mixed_response", None)
    if m is None:
        m = df._mixed_response = MixedResponse(g, fl.poisson.workers, held)
    return m


def _reference(df):
    """``viscous_preconditioner: reference`` where every particle has the same markers; else
    None (each particle's own, with a warning once)."""
    if not ReferencePreconditioner.fits(df.mk_start, df.mk_r):
        if not getattr(df, "_reference_warned", False):
            warnings.warn("forcing.viscous_preconditioner: reference needs one radius for all "
                          "particles; each particle's own preconditioner is used", stacklevel=3)
            df._reference_warned = True
        return None
    ref = getattr(df, "_reference_preconditioner", None)
    if ref is None:
        ref = df._reference_preconditioner = ReferencePreconditioner()
    return ref


def apply_implicit(df, fields, state, adt, groups):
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
    g, fl = df.grid, df.fluid_solver
    cn = fl.stage_cn
    nx = SUPPORT[df.params.kernel]
    k = df._stage
    warm = adt / df._X_adt[k] if df._X_adt[k] > 0.0 else 0.0
    scale = df.mk_dv / g.cell_volume
    dvol = df.mk_dv[:, None]
    nm = df.mk_r.size
    n = len(state)
    starts = df.mk_start[:-1]
    owner = np.repeat(np.arange(n), np.diff(df.mk_start))
    rvec = df.mk_r[:, None] * df.mk_dir
    ok = np.stack([np.all(np.any((df.IDX[:, c] >= 0) & (df.W[:, c] != 0.0), axis=2),
                          axis=1) for c in range(3)], axis=1)
    motion = df.stage_motion  # per rigid body (``ibmflow.forcing.bodies``)
    out_zone = np.zeros(nm, bool)  # near another body's surface: out (``contact_zone``)
    zm, zq = df.zone
    if zm.size:
        lab = motion.label if motion is not None else np.arange(n)
        out_zone[zm[lab[owner[zm]] != lab[zq]]] = True
        ok &= ~out_zone[:, None]
    if motion is None:
        body, rb, nb = owner, rvec, n
        target = state.velocity[owner] + np.cross(state.angular_velocity[owner], rvec)
    else:
        body = motion.label[owner]
        rb = motion.offset[owner] + rvec  # from the body's mass centre
        nb = len(motion.V)
        target = motion.V[body] + np.cross(motion.W[body], rb)

    def rmat(x):  # R x per body, (nb, 6): the impulses and their moments about its centre
        J = x * dvol
        M = np.cross(rb, J)
        return np.stack([np.bincount(body, J[:, a], nb) for a in range(3)]
                        + [np.bincount(body, M[:, a], nb) for a in range(3)], axis=1)

    def rigid(x):  # R^T M^-1 R x
        y = np.einsum("bij,bj->bi", motion.C, rmat(x))
        return y[body, :3] + np.cross(y[body, 3:], rb)

    def dot(a, b):
        return float(np.sum(dvol * a * b))

    coef = np.array([cn / sp**2 for sp in g.spacing])
    threads = numba.get_num_threads()

    def own_systems(rv, start, LOC, W, sc):
        # per particle, the least-squares commutator M_p^-1 (dV/h^3) S_p H S_p^T M_p^-1
        # (H = 1 - cn L in the particle's box; M_p = (dV/h^3) S_p S_p^T its own marker
        # system, the operator at cn = 0 without the rigid term, solved inexactly in the
        # box: flexible CG); at cn = 0, M_p^-1
        out = np.zeros_like(rv)
        col = np.zeros(len(rv))
        for c in range(3):
            if not np.any(rv[:, c]):  # e.g. a rigid pattern's zero component
                continue
            col[:] = 0.0
            marker_preconditioner(np.ascontiguousarray(rv[:, c]), c, start, LOC, W, df.dims,
                                  nx, sc, PRECONDITIONER_TOLERANCE, PRECONDITIONER_ITERATIONS,
                                  coef, cn > 0.0, col, threads)
            out[:, c] = col
        return out

    def precond_all(rv):
        return np.where(ok, own_systems(rv, df.mk_start, df.LOC, df.W, scale), 0.0)

    base = precond_all
    if df.params.viscous_preconditioner == "reference":
        ref = _reference(df)
        if ref is not None:
            mats = ref.matrices(df, cn, KERNELS[df.params.kernel])

            def base(rv):
                return ref.apply(mats, rv, n, ok)

    cut = np.unique(owner[out_zone])  # particles with markers out of the system
    if cut.size:
        # their own systems on the markers kept, the others' as chosen: a whole sphere's
        # preconditioner is a poor inverse for a cut one (a resting aggregate's solve
        # stalled at 0.54 with the reference preconditioner, 12 particles cut)
        sel = np.flatnonzero(~out_zone & np.isin(owner, cut))
        sub = (np.concatenate([[0], np.cumsum(np.bincount(owner[sel], minlength=n)[cut])]),
               np.ascontiguousarray(df.LOC[sel]), np.ascontiguousarray(df.W[sel]), scale[sel])
        whole_base = base

        def base(rv):  # the markers left out are zero in whole_base's output already
            out = whole_base(rv)
            out[sel] = own_systems(np.ascontiguousarray(rv[sel]), *sub)
            return out

    precond = base

    rigid_start = None
    if motion is not None and np.any(motion.C):
        # the rigid term in the preconditioner too, per body by Woodbury:
        # (M + R^T C R)^-1 = M^-1 - Z C (1 + G C)^-1 R M^-1, Z = M^-1 R^T, G = R Z (6 x 6),
        # C the mobilities; Z from the six rigid motions of every body at once
        C = motion.C
        Z = []
        for e in np.eye(3):
            Z.append(base(np.broadcast_to(e, (nm, 3)).copy()))
        for e in np.eye(3):
            Z.append(base(np.cross(e, rb)))
        G = np.stack([rmat(z) for z in Z], axis=2)  # G[b, :, k] = R Z_k
        inv = np.linalg.inv(np.eye(6)[None] + G @ C)

        def precond(rv):
            z0 = base(rv)
            y = np.einsum("bij,bj->bi", C @ inv, rmat(z0))
            return z0 - sum(Zk * y[body, k][:, None] for k, Zk in enumerate(Z))

        def rigid_start(x):
            # x plus the preconditioner's rigid patterns Z c that carry, per body, the
            # impulse its loads give it over the stage (R x = M (V - V0) in its free
            # directions): the free flight then cancels in the residual instead of dominating it
            want = np.concatenate([motion.V - motion.V0, motion.W - motion.W0], axis=1)
            gap = np.where(motion.free6, np.einsum("bij,bj->bi", motion.K, want) - rmat(x), 0.0)
            c = np.linalg.solve(G, gap[:, :, None])[:, :, 0]
            return x + np.where(ok, sum(Zk * c[body, k][:, None] for k, Zk in enumerate(Z)),
                                0.0)

    col = np.empty(nm)
    mixed = _mixed(df, fl, g)
    zero_walls = np.zeros((3, 2, 3))
    per = np.array(g.periodic)

    def fill(f, c):
        fill_ghosts(f, c, per, zero_walls)

    def apply_a(d):
        # S P H^-1 P S^T d: spread, its divergence-free part, the implicit viscous
        # response, the divergence-free part of that at the markers; the field returned
        # (H^-1 P S^T d, as modes where the response is fused) is what the step's own
        # projection then makes divergence-free
        bufs = []
        for c in range(3):
            buf = np.zeros_like(fields[c])
            vals = np.ascontiguousarray(scale * d[:, c])
            for members in groups:  # boxes of a colour group do not overlap
                spread_boxes(buf, c, members, df.mk_start, df.LOC, df.W, df.GMAP,
                             df.dims, nx, vals, threads)
            bufs.append(buf)
        if mixed is not None:
            bufs, seen = mixed.response(mixed.forward(bufs), cn)
            seen = mixed.inverse(seen, fill)
        else:
            bufs = list(fl.project_copy(bufs, homogeneous=True))
            for c in range(3):
                fl.helmholtz_inverse(c, bufs[c], cn)
            seen = fl.project_copy(bufs, homogeneous=True)
        q = np.empty((nm, 3))
        for c in range(3):
            interp_component(seen[c], c, df.IDX, df.W, nx, ok[:, c], col)
            q[:, c] = col
        if motion is not None:
            q += np.where(ok, rigid(d), 0.0)
        return q, bufs

    def fields_of(F):
        return mixed.inverse(F, fill) if mixed is not None else F

    b = np.empty((nm, 3))
    # the constraint holds after the step's projection: S P (u* + H^-1 P S^T x) = U_d
    star = fl.project_copy(fields, homogeneous=False)
    for c in range(3):
        interp_component(star[c], c, df.IDX, df.W, nx, ok[:, c], col)
        b[:, c] = target[:, c] - col - df.AFF[:, c]
    b = np.where(ok, b, 0.0)
    # the tolerance is relative to the flow's velocities at the markers (the predicted
    # field, the particles' motion at the step's start), not to |b|: past the relaxation
    # time the loads' free flight F dt / m dominates b, and a residual relative to it
    # leaves errors of many times the flow's speed; at rest the floor SPEED_FLOOR of the
    # scene's speed stands in for the flow
    rest = np.where(ok, state.velocity[owner] + np.cross(state.angular_velocity[owner], rvec),
                    0.0)
    seen_star = np.where(ok, target - b, 0.0)  # S P u*
    flow = dot(seen_star, seen_star) + dot(rest, rest)
    bb = dot(b, b)
    bb = min(bb, flow) if flow > 0.0 else bb  # the reference of the relative residual
    floor = (SPEED_FLOOR * df.speed_scale) ** 2 * float(np.sum(dvol))
    bb = max(bb, floor) if bb > 0.0 else bb
    x = np.where(ok, warm * df._X[k], 0.0)
    if rigid_start is not None and bb > 0.0:
        x = rigid_start(x)
    Y = None  # H^-1 P S^T x, summed over the iterations (modes where the response is fused)
    r = b.copy()
    if (warm != 0.0 or rigid_start is not None) and bb > 0.0:
        qq, Y = apply_a(x)
        r -= qq
    z = precond(r)
    d = z.copy()
    rr = dot(r, r)
    rz = dot(r, z)
    tol2 = df.params.viscous_tolerance ** 2
    it = 0
    best = (rr, x.copy())
    best_it = 0
    while (rr > tol2 * bb and rz > 0.0 and it < df.params.viscous_max_iterations
           and it - best_it < df.params.viscous_stall):
        qq, F = apply_a(d)
        dq = dot(d, qq)
        if dq <= 0.0:
            break
        alpha = rz / dq
        x += alpha * d
        if Y is None:
            Y = [alpha * Fc for Fc in F]
        else:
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
    df.step_residual = max(df.step_residual, res) if k > 0 else res
    if Y is not None:
        for f, Yc in zip(fields, fields_of(Y)):
            f += Yc
    df._X[k] = x
    df._X_adt[k] = adt
    df._to_walls(x)
    df.last_iterations = it
    st = df.solve_stats
    st[0], st[1], st[2], st[3] = st[0] + 1, st[1] + it, max(st[2], it), max(st[3], res)
    J = x * dvol  # marker impulses per unit density
    force = np.add.reduceat(J, starts, axis=0) if nm else np.zeros((0, 3))
    torque = np.add.reduceat(np.cross(rvec, J), starts, axis=0) if nm else np.zeros((0, 3))
    return df.rho_f * force / adt, df.rho_f * torque / adt
