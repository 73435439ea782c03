"""A particle's local box for direct forcing's marker systems (``marker_solve``).

Per particle and component the nodes its kernels reach are copied once from the field into a
contiguous box, row by row (each box row the span of nodes the markers touch along it); the
interpolation, the conjugate-gradient iterations of the marker system (dV/h^3) W W^T x = b and
the spreading of the solution then work in that box and a scratch box, which stay in cache,
and the spread force is added back to the field once. In the field the rows are scattered
through arrays far larger than the cache: copying them, each row fetched a few rows ahead,
replaces the waits of 27 scattered reads per marker and component. A marker's kernel is kept
as the products of its 1-D weights (seed eq. 43) over the first two axes, with row offsets,
and its weights along the last.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ibmflow.prefetch import prefetch

# box rows ahead that the copy between field and box prefetches
ROWS_AHEAD = 4


@nb.njit(cache=True, nogil=True, inline="always")
def _contiguous(gz, d2):
    """Whether the box's last axis maps to consecutive field nodes, all inside."""
    for k in range(d2):
        if gz[k] != gz[0] + k or gz[k] < 0:
            return False
    return True


@nb.njit(cache=True, nogil=True, inline="always")
def _fetch_row(ff, gx, gy, gz, s0, s1, i, j, k0, k1, straight):
    """Prefetch the field nodes k0..k1 of box row (i, j), every cache line, if it has them."""
    gi, gj = gx[i], gy[j]
    if gi >= 0 and gj >= 0:
        row = gi * s0 + gj * s1
        if straight:
            for k in range(k0, k1, 8):
                prefetch(ff, row + gz[0] + k)
            prefetch(ff, row + gz[0] + k1)
        elif gz[k0] >= 0:
            prefetch(ff, row + gz[k0])


@nb.njit(cache=True, nogil=True)
def box_rows(f, gx, gy, gz, d0, d1, d2, box, lo, hi, add):
    """Over the nodes lo[r]..hi[r] of each box row r = i d1 + j: add False, box[i, j, k] =
    f[gx[i], gy[j], gz[k]] (flat, row-major), 0 where a map is -1; add True, f[gx[i], gy[j],
    gz[k]] += box[i, j, k] where all maps are >= 0, and the box left zero there. The field row
    ROWS_AHEAD rows on is prefetched."""
    ff = f.reshape(-1)
    s0, s1 = f.shape[1] * f.shape[2], f.shape[2]
    straight = _contiguous(gz, d2)
    n = d0 * d1
    ahead, ai, aj = 0, 0, 0  # the next row to prefetch, and its (i, j)
    r = -1
    for i in range(d0):
        for j in range(d1):
            r += 1
            while ahead < n and ahead <= r + ROWS_AHEAD:
                if hi[ahead] >= lo[ahead]:
                    _fetch_row(ff, gx, gy, gz, s0, s1, ai, aj, lo[ahead], hi[ahead], straight)
                ahead += 1
                aj += 1
                if aj == d1:
                    ai, aj = ai + 1, 0
            k0, k1 = lo[r], hi[r] + 1
            if k1 > k0:
                _row(ff, gx[i], gy[j], gz, s0, s1, box, r * d2, k0, k1, straight, add)


@nb.njit(cache=True, nogil=True, inline="always")
def _row(ff, gi, gj, gz, s0, s1, box, o, k0, k1, straight, add):
    """One box row's nodes k0..k1-1 (box_rows)."""
    inside = gi >= 0 and gj >= 0
    row = gi * s0 + gj * s1
    if add:
        if inside and straight:
            row += gz[0]
            for k in range(k0, k1):
                ff[row + k] += box[o + k]
        elif inside:
            for k in range(k0, k1):
                if gz[k] >= 0:
                    ff[row + gz[k]] += box[o + k]
        for k in range(k0, k1):
            box[o + k] = 0.0
    elif inside and straight:
        row += gz[0]
        for k in range(k0, k1):
            box[o + k] = ff[row + k]
    elif inside:
        for k in range(k0, k1):
            box[o + k] = ff[row + gz[k]] if gz[k] >= 0 else 0.0
    else:
        for k in range(k0, k1):
            box[o + k] = 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def table_row(LOC, W, l, c, nx, d1, d2, rows, wab, iz, wz, k, lo, hi):
    """Marker l's kernel in the box as row k of the tables: nx^2 row offsets (unsigned: no
    wraparound test) with their weights along the first two axes, and nx offsets with their
    weights along the last; node rows[k, m] + iz[k, e] has weight wab[k, m] wz[k, e]. A node
    outside a wall gets weight 0 (and offset 0). lo[row], hi[row] widen to the nodes it touches
    along each box row. Returns sum(wab^2) sum(wz^2), the marker system's diagonal over
    dV/h^3."""
    s2 = 0.0
    zlo, zhi = d2, -1
    for e in range(nx):
        ie = LOC[l, c, 2, e]
        if ie >= 0:
            iz[k, e] = np.uint32(ie)
            wz[k, e] = W[l, c, 2, e]
            s2 += W[l, c, 2, e] * W[l, c, 2, e]
            zlo, zhi = min(zlo, ie), max(zhi, ie)
        else:
            iz[k, e] = 0
            wz[k, e] = 0.0
    m = 0
    s1 = 0.0
    for a in range(nx):
        ia = LOC[l, c, 0, a]
        for b in range(nx):
            ib = LOC[l, c, 1, b]
            if ia < 0 or ib < 0 or zhi < 0:
                rows[k, m] = 0
                wab[k, m] = 0.0
            else:
                rr = ia * d1 + ib
                rows[k, m] = np.uint32(rr * d2)
                wv = W[l, c, 0, a] * W[l, c, 1, b]
                wab[k, m] = wv
                s1 += wv * wv
                lo[rr] = min(lo[rr], zlo)
                hi[rr] = max(hi[rr], zhi)
            m += 1
    return s1 * s2


@nb.njit(cache=True, nogil=True, inline="always")
def _interp3(box, rows, wab, iz, wz, k):
    i0, i1, i2 = iz[k, 0], iz[k, 1], iz[k, 2]
    z0, z1, z2 = wz[k, 0], wz[k, 1], wz[k, 2]
    acc = 0.0
    for m in range(9):
        r = rows[k, m]
        acc += wab[k, m] * (z0 * box[r + i0] + z1 * box[r + i1] + z2 * box[r + i2])
    return acc


@nb.njit(cache=True, nogil=True, inline="always")
def _interp4(box, rows, wab, iz, wz, k):
    i0, i1, i2, i3 = iz[k, 0], iz[k, 1], iz[k, 2], iz[k, 3]
    z0, z1, z2, z3 = wz[k, 0], wz[k, 1], wz[k, 2], wz[k, 3]
    acc = 0.0
    for m in range(16):
        r = rows[k, m]
        acc += wab[k, m] * (z0 * box[r + i0] + z1 * box[r + i1] + z2 * box[r + i2]
                            + z3 * box[r + i3])
    return acc


@nb.njit(cache=True, nogil=True, inline="always")
def box_interp(box, rows, wab, iz, wz, k):
    """The kernel-weighted sum of box values over marker k's nodes (3 or 4 per axis, unrolled
    along the last: with unsigned offsets, 3.5x faster than the loop)."""
    if iz.shape[1] == 3:
        return _interp3(box, rows, wab, iz, wz, k)
    return _interp4(box, rows, wab, iz, wz, k)


@nb.njit(cache=True, nogil=True, inline="always")
def box_spread(box, rows, wab, iz, wz, k, val):
    """box += val times marker k's kernel weights."""
    if iz.shape[1] == 3:
        i0, i1, i2 = iz[k, 0], iz[k, 1], iz[k, 2]
        z0, z1, z2 = wz[k, 0] * val, wz[k, 1] * val, wz[k, 2] * val
        for m in range(9):
            r = rows[k, m]
            wv = wab[k, m]
            box[r + i0] += wv * z0
            box[r + i1] += wv * z1
            box[r + i2] += wv * z2
    else:
        i0, i1, i2, i3 = iz[k, 0], iz[k, 1], iz[k, 2], iz[k, 3]
        z0, z1, z2, z3 = wz[k, 0] * val, wz[k, 1] * val, wz[k, 2] * val, wz[k, 3] * val
        for m in range(16):
            r = rows[k, m]
            wv = wab[k, m]
            box[r + i0] += wv * z0
            box[r + i1] += wv * z1
            box[r + i2] += wv * z2
            box[r + i3] += wv * z3


@nb.njit(cache=True, nogil=True, inline="always")
def _clear(box, lo, hi, d2):
    """box = 0 over the nodes lo[r]..hi[r] of each row r (all that the kernels reach)."""
    for r in range(lo.shape[0]):
        o = r * d2
        for k in range(lo[r], hi[r] + 1):
            box[o + k] = 0.0


@nb.njit(cache=True, nogil=True)
def box_apply(rows, wab, iz, wz, nl, scale, d, scr, q, lo, hi):
    """q = (dV/h^3) W W^T d for the particle's markers (scr: the box, zero in and out)."""
    for k in range(nl):
        box_spread(scr, rows, wab, iz, wz, k, scale * d[k])
    for k in range(nl):
        q[k] = box_interp(scr, rows, wab, iz, wz, k)
    _clear(scr, lo, hi, scr.shape[0] // lo.shape[0])


@nb.njit(cache=True, nogil=True)
def box_pcg(x, r, dg, bb, rows, wab, iz, wz, nl, scale, tol, maxit, scr, d, q, z, lo, hi):
    """Jacobi-preconditioned CG on one particle's (dV/h^3) W W^T x = b, from x with residual r
    (both updated), to |r| <= tol |b|; returns the iterations taken."""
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
        box_apply(rows, wab, iz, wz, nl, scale, d, scr, q, lo, hi)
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
