"""Lagrangian markers on spheres and the kernels of direct forcing (``direct_forcing``): marker
stencils of the regularised delta kernel (seed eqs. 41–43), interpolation and spreading, one
forcing pass (44–46), and the per-particle marker systems solved by conjugate gradients."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.geometry import add_moment, node_offset, rigid_velocity, wrap_index
from ibmflow.forcing.kernels import weights_1d

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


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
                    off = node_offset(c, a)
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
def _local_stencil(LOC, W, n0, nl, c, nx, dims, li, lw):
    """Each marker's nodes in the particle's local box as flat indices li[k, :] and their kernel
    weights lw[k, :] (the product over the axes; weight 0 where a node lies outside a wall)."""
    for k in range(nl):
        l = n0 + k
        m = 0
        for a in range(nx):
            ia = LOC[l, c, 0, a]
            for b in range(nx):
                ib = LOC[l, c, 1, b]
                wab = W[l, c, 0, a] * W[l, c, 1, b]
                for e in range(nx):
                    ie = LOC[l, c, 2, e]
                    if ia < 0 or ib < 0 or ie < 0:
                        li[k, m] = 0
                        lw[k, m] = 0.0
                    else:
                        li[k, m] = (ia * dims[1] + ib) * dims[2] + ie
                        lw[k, m] = wab * W[l, c, 2, e]
                    m += 1


@nb.njit(cache=True, nogil=True)
def _local_apply(li, lw, nl, scale, d, buf, q):
    """q = (dV/h^3) W W^T d in the local box (buf is the scratch, flat, left zero)."""
    ns = li.shape[1]
    for k in range(nl):
        val = scale * d[k]
        for m in range(ns):
            buf[li[k, m]] += lw[k, m] * val
    for k in range(nl):
        acc = 0.0
        for m in range(ns):
            acc += lw[k, m] * buf[li[k, m]]
        q[k] = acc
    for k in range(nl):
        for m in range(ns):
            buf[li[k, m]] = 0.0


@nb.njit(cache=True, nogil=True)
def _local_pcg(x, r, dg, bb, li, lw, nl, scale, tol, maxit, buf, d, q, z):
    """Jacobi-preconditioned CG on one particle's (dV/h^3) W W^T x = b in its local box, from x
    with residual r (both updated), to |r| <= tol |b|; returns the iterations taken."""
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
        _local_apply(li, lw, nl, scale, d, buf, q)
        dq = 0.0
        for k in range(nl):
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
        buf = np.zeros(dims[0] * dims[1] * dims[2])
        li = np.empty((nl, nx * nx * nx), np.int64)
        lw = np.empty((nl, nx * nx * nx))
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
            _local_stencil(LOC, W, n0, nl, c, nx, dims, li, lw)
            for k in range(nl):
                r[k] = b[k]
            if warm != 0.0:  # r = b - A x0
                _local_apply(li, lw, nl, scale, x, buf, q)
                for k in range(nl):
                    r[k] -= q[k]
            it = _local_pcg(x, r, dg, bb, li, lw, nl, scale, tol, maxit, buf, d, q, z)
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
def spread_component(buf, c, IDX, W, nx, vals):
    """buf += sum_l vals[l] delta_h(x - X_l) on component c's nodes (serial: markers share nodes)."""
    for l in range(vals.shape[0]):
        if vals[l] != 0.0:
            _spread(buf, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                    W[l, c, 2], nx, vals[l])


@nb.njit(**_JIT)
def interp_component(f, c, IDX, W, nx, ok, out):
    for l in prange(out.shape[0]):
        out[l] = _interp(f, IDX[l, c, 0], IDX[l, c, 1], IDX[l, c, 2], W[l, c, 0], W[l, c, 1],
                         W[l, c, 2], nx) if ok[l] else 0.0


@nb.njit(**_JIT)
def local_marker_solve(bvec, c, mk_start, IDX, W, LOC, dims, nx, scale, tol, maxit, out):
    """out = M_p^-1 bvec per particle p and component c, M_p = (dV/h^3) W W^T the marker system
    of p alone in its local box (Jacobi-preconditioned CG to relative residual tol)."""
    for p in prange(mk_start.shape[0] - 1):
        n0, n1 = mk_start[p], mk_start[p + 1]
        nl = n1 - n0
        buf = np.zeros(dims[0] * dims[1] * dims[2])
        li = np.empty((nl, nx * nx * nx), np.int64)
        lw = np.empty((nl, nx * nx * nx))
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
        _local_stencil(LOC, W, n0, nl, c, nx, dims, li, lw)
        _local_pcg(x, r, dg, bb, li, lw, nl, sc, tol, maxit, buf, d, q, z)
        for k in range(nl):
            out[n0 + k] = x[k]
