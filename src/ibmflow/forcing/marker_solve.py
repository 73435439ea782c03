"""Direct forcing's marker systems, solved particle by particle in their boxes (``marker_box``):
the explicit step's forcing (``solver: cg``), and for the implicit viscous solve the
preconditioners and the spreading."""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

from ibmflow.forcing.geometry import add_moment, rigid_velocity
from ibmflow.forcing.marker_box import (box_apply, box_interp, box_pcg, box_rows, box_spread,
                                        table_row)

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(cache=True, nogil=True)
def _work(nmax, nbox, nrows, nx):
    """A thread's work arrays for marker systems of up to nmax markers in boxes of nbox nodes
    and nrows rows (allocated once per thread: fresh ones per particle cost page faults):
    box, scratch box, seven marker vectors, the kernel tables and the row spans. The boxes start
    at zero: a kernel node outside a wall (weight 0) reads offset 0, which no row span may
    cover, and 0 times a stale NaN would not be 0."""
    return (np.zeros(nbox), np.zeros(nbox), np.zeros((7, nmax)),
            np.empty((nmax, nx * nx), np.uint32), np.empty((nmax, nx * nx)),
            np.empty((nmax, nx), np.uint32), np.empty((nmax, nx)),
            np.empty(nrows, np.int64), np.empty(nrows, np.int64))


@nb.njit(cache=True, nogil=True)
def _largest(members, mk_start):
    """The most markers any particle of ``members`` has."""
    nmax = 0
    for m in range(members.shape[0]):
        nmax = max(nmax, mk_start[members[m] + 1] - mk_start[members[m]])
    return nmax


@nb.njit(**_JIT)
def force_markers_cg(u, v, w, members, velocity, omega, mk_start, mk_dir, mk_r, mk_dv, LOC, W,
                     AFF, GMAP, dims, nx, h3, tol, maxit, X, warm, force, torque, iters,
                     nchunk):
    """Marker forces that meet u = U_d at every marker of ``members`` to a relative residual
    ``tol``: per particle and component the system (dV/h^3) W W^T x = U_d - W u (W the kernel
    interpolation, plus AFF at walls: ``marker_stencils``; W^T the spreading) by
    Jacobi-preconditioned conjugate gradients in the particle's box, from the guess ``warm`` X (the same stage of the last step, rescaled); then
    u += (dV/h^3) W^T x, and X holds x. GMAP[p, c, axis, i] maps box node i to the field's
    index along the axis (-1 outside a wall). Writes the impulse per unit density. The
    particles are shared in ``nchunk`` parts (the threads), each with its work arrays."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    nmax = _largest(members, mk_start)
    nchunk = max(1, min(nchunk, members.shape[0]))
    for t in prange(nchunk):
        box, scr, V, rows, wab, iz, wz, lo, hi = _work(nmax, d0 * d1 * d2, d0 * d1, nx)
        b, x, r, d, q, z, dg = V[0], V[1], V[2], V[3], V[4], V[5], V[6]
        for m in range(t, members.shape[0], nchunk):
            _one_particle(u, v, w, members[m], velocity, omega, mk_start, mk_dir, mk_r, mk_dv,
                          LOC, W, AFF, GMAP, d0, d1, d2, nx, h3, tol, maxit, X, warm, force, torque,
                          iters, box, scr, b, x, r, d, q, z, dg, rows, wab, iz, wz, lo, hi)


@nb.njit(cache=True, nogil=True)
def _one_particle(u, v, w, p, velocity, omega, mk_start, mk_dir, mk_r, mk_dv, LOC, W, AFF, GMAP,
                  d0, d1, d2, nx, h3, tol, maxit, X, warm, force, torque, iters, box, scr, b, x,
                  r, d, q, z, dg, rows, wab, iz, wz, lo, hi):
    """force_markers_cg for particle p, with the work arrays given."""
    n0, n1 = mk_start[p], mk_start[p + 1]
    nl = n1 - n0
    fs = np.zeros(3)
    ts = np.zeros(3)
    most = 0
    scale = mk_dv[n0] / h3 if nl > 0 else 0.0  # one marker volume per particle
    for c in range(3):
        f = u if c == 0 else (v if c == 1 else w)
        gx, gy, gz = GMAP[p, c, 0], GMAP[p, c, 1], GMAP[p, c, 2]
        lo[:] = d2
        hi[:] = -1
        for k in range(nl):  # the tables first: they give the rows the kernels reach
            l = n0 + k
            dg[k] = scale * table_row(LOC, W, l, c, nx, d1, d2, rows, wab, iz, wz, k, lo,
                                       hi)
        box_rows(f, gx, gy, gz, d0, d1, d2, box, lo, hi, False)
        for k in range(nl):
            l = n0 + k
            dd = dg[k]
            rx, ry, rz = mk_r[l] * mk_dir[l, 0], mk_r[l] * mk_dir[l, 1], mk_r[l] * mk_dir[l, 2]
            ud = rigid_velocity(c, p, velocity, omega, rx, ry, rz) - AFF[l, c]
            dg[k] = 1.0 / dd if dd > 0.0 else 0.0  # a marker with no node inside: no force
            b[k] = ud - box_interp(box, rows, wab, iz, wz, k) if dd > 0.0 else 0.0
            x[k] = warm * X[l, c] if dd > 0.0 else 0.0
        bb = 0.0
        for k in range(nl):
            bb += b[k] * b[k]
            r[k] = b[k]
        if warm != 0.0:  # r = b - A x0
            box_apply(rows, wab, iz, wz, nl, scale, x, scr, q, lo, hi)
            for k in range(nl):
                r[k] -= q[k]
        it = box_pcg(x, r, dg, bb, rows, wab, iz, wz, nl, scale, tol, maxit, scr, d, q, z, lo,
                      hi)
        most = max(most, it)
        for k in range(nl):
            l = n0 + k
            box_spread(scr, rows, wab, iz, wz, k, scale * x[k])
            rx, ry, rz = mk_r[l] * mk_dir[l, 0], mk_r[l] * mk_dir[l, 1], mk_r[l] * mk_dir[l, 2]
            X[l, c] = x[k]
            val = x[k] * mk_dv[l]
            fs[c] += val
            add_moment(ts, c, rx, ry, rz, val)
        box_rows(f, gx, gy, gz, d0, d1, d2, scr, lo, hi, True)
    for e in range(3):
        force[p, e] = fs[e]
        torque[p, e] = ts[e]
    iters[p] = most


@nb.njit(**_JIT)
def spread_boxes(buf, c, members, mk_start, LOC, W, GMAP, dims, nx, vals, nchunk):
    """buf += sum_l vals[l] delta_h(x - X_l) on component c's nodes for the markers of
    ``members`` (particles whose boxes do not overlap: a colour group), each particle spread
    into its box and the box added to buf once; ``nchunk`` parts in parallel."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    nmax = _largest(members, mk_start)
    nchunk = max(1, min(nchunk, members.shape[0]))
    for t in prange(nchunk):
        _, scr, _, rows, wab, iz, wz, lo, hi = _work(nmax, d0 * d1 * d2, d0 * d1, nx)
        for m in range(t, members.shape[0], nchunk):
            p = members[m]
            n0, n1 = mk_start[p], mk_start[p + 1]
            lo[:] = d2
            hi[:] = -1
            for k in range(n1 - n0):
                table_row(LOC, W, n0 + k, c, nx, d1, d2, rows, wab, iz, wz, k, lo, hi)
            for k in range(n1 - n0):
                if vals[n0 + k] != 0.0:
                    box_spread(scr, rows, wab, iz, wz, k, vals[n0 + k])
            box_rows(buf, GMAP[p, c, 0], GMAP[p, c, 1], GMAP[p, c, 2], d0, d1, d2, scr, lo, hi,
                  True)


@nb.njit(cache=True, nogil=True)
def _box_helmholtz(g, out, d0, d1, d2, lo, hi, cx, cy, cz):
    """out = g - (cx d_xx + cy d_yy + cz d_zz) g over the box (zero beyond it), at the nodes the
    kernels reach (lo, hi per row; g is zero elsewhere, so out is too apart from the rows next
    to them, which the interpolation never reads)."""
    for i in range(d0):
        for j in range(d1):
            r = i * d1 + j
            o = r * d2
            for k in range(lo[r], hi[r] + 1):
                c0 = g[o + k]
                xm = g[o + k - d1 * d2] if i > 0 else 0.0
                xp = g[o + k + d1 * d2] if i < d0 - 1 else 0.0
                ym = g[o + k - d2] if j > 0 else 0.0
                yp = g[o + k + d2] if j < d1 - 1 else 0.0
                zm = g[o + k - 1] if k > 0 else 0.0
                zp = g[o + k + 1] if k < d2 - 1 else 0.0
                out[o + k] = c0 - (cx * (xm - 2.0 * c0 + xp) + cy * (ym - 2.0 * c0 + yp)
                                   + cz * (zm - 2.0 * c0 + zp))


@nb.njit(**_JIT)
def marker_preconditioner(bvec, c, mk_start, LOC, W, dims, nx, scale, tol, maxit, coef, lsc, out,
                          nchunk):
    """Per particle p and component c: with ``lsc``, out = M_p^-1 (dV/h^3) S_p H S_p^T M_p^-1
    bvec, the least-squares commutator approximation of the inverse of the implicit marker
    operator (dV/h^3) S H^-1 S^T (Elman 1999; Elman et al. 2006), H = 1 - nu' L applied in the
    box (coef = nu' / h^2 per axis, zero beyond the box); without, out = M_p^-1 bvec. M_p =
    (dV/h^3) S_p S_p^T is the particle's own marker system in its box, each solve
    Jacobi-preconditioned CG to relative residual tol in at most maxit iterations."""
    d0, d1, d2 = dims[0], dims[1], dims[2]
    n = mk_start.shape[0] - 1
    nmax = _largest(np.arange(n), mk_start)
    nchunk = max(1, min(nchunk, n))
    for t in prange(nchunk):
        hg, scr, V, rows, wab, iz, wz, lo, hi = _work(nmax, d0 * d1 * d2, d0 * d1, nx)
        x, r, d, q, z, dg = V[0], V[1], V[2], V[3], V[4], V[5]
        for p in range(t, n, nchunk):
            _precondition(bvec, c, p, mk_start, LOC, W, d0, d1, d2, nx, scale, tol, maxit, coef,
                          lsc, out, hg, scr, x, r, d, q, z, dg, rows, wab, iz, wz, lo, hi)


@nb.njit(cache=True, nogil=True)
def _precondition(bvec, c, p, mk_start, LOC, W, d0, d1, d2, nx, scale, tol, maxit, coef, lsc,
                  out, hg, scr, x, r, d, q, z, dg, rows, wab, iz, wz, lo, hi):
    """marker_preconditioner for particle p, with a thread's work arrays (scr zero in and out)."""
    n0, n1 = mk_start[p], mk_start[p + 1]
    nl = n1 - n0
    lo[:] = d2
    hi[:] = -1
    x[:] = 0.0
    sc = scale[n0] if nl > 0 else 0.0
    bb = 0.0
    for k in range(nl):
        dd = sc * table_row(LOC, W, n0 + k, c, nx, d1, d2, rows, wab, iz, wz, k, lo, hi)
        dg[k] = 1.0 / dd if dd > 0.0 else 0.0
        r[k] = bvec[n0 + k] if dd > 0.0 else 0.0
        bb += r[k] * r[k]
    box_pcg(x, r, dg, bb, rows, wab, iz, wz, nl, sc, tol, maxit, scr, d, q, z, lo, hi)
    if lsc:
        for k in range(nl):  # the middle: (dV/h^3) S H S^T x
            box_spread(scr, rows, wab, iz, wz, k, sc * x[k])
        _box_helmholtz(scr, hg, d0, d1, d2, lo, hi, coef[0], coef[1], coef[2])
        bb = 0.0
        for k in range(nl):
            r[k] = box_interp(hg, rows, wab, iz, wz, k) if dg[k] > 0.0 else 0.0
            bb += r[k] * r[k]
            x[k] = 0.0
        scr[:] = 0.0
        box_pcg(x, r, dg, bb, rows, wab, iz, wz, nl, sc, tol, maxit, scr, d, q, z, lo, hi)
    for k in range(nl):
        out[n0 + k] = x[k]
