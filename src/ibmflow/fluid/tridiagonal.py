"""Batched tridiagonal solves along one axis (Thomas algorithm), the direct solver's last axis.

After the other axes are diagonalised, each line along the remaining wall axis carries the system
``(a + b (lambda_line + T)) x = r`` with T the 1-D second difference (off-diagonals 1/h^2, diagonal
-2/h^2 with the end entries set by the wall rule). Pivots are formed on the fly, so no factors are
stored. The singular line of a pure-Neumann Poisson problem is pinned (x_0 = 0) and then shifted to
zero mean. Schumann & Sweet (1988); CaNS (Costa 2018) solves its third direction the same way.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")
_CHUNK = 64


@nb.njit(**_JIT)
def solve_middle(x, lam, a, b, inv_h2, t_lo, t_hi, pin):
    """Solve along axis 1 of x (A, N, B) in place; lam has shape (A, B) (other-axis eigenvalues).

    t_lo / t_hi: diagonal entries of T at the ends (times h^2); pin: pin lines whose lam == 0.
    """
    A, N, B = x.shape
    nchunks = (B + _CHUNK - 1) // _CHUNK
    e = b * inv_h2
    for task in prange(A * nchunks):
        ia = task // nchunks
        b0 = (task % nchunks) * _CHUNK
        b1 = min(B, b0 + _CHUNK)
        w = b1 - b0
        m = np.empty((N, w))
        cp = np.empty((N, w))
        for jb in range(w):
            lb = lam[ia, b0 + jb]
            d0 = a + b * (lb + t_lo * inv_h2)
            if pin and lb == 0.0:
                m[0, jb] = 0.0
                cp[0, jb] = 0.0
            else:
                m[0, jb] = 1.0 / d0
                cp[0, jb] = e * m[0, jb]
            x[ia, 0, b0 + jb] *= m[0, jb]
        for k in range(1, N):
            t = t_hi if k == N - 1 else -2.0
            for jb in range(w):
                dk = a + b * (lam[ia, b0 + jb] + t * inv_h2)
                mk = 1.0 / (dk - e * cp[k - 1, jb])
                m[k, jb] = mk
                cp[k, jb] = e * mk
                x[ia, k, b0 + jb] = (x[ia, k, b0 + jb] - e * x[ia, k - 1, b0 + jb]) * mk
        for k in range(N - 2, -1, -1):
            for jb in range(w):
                x[ia, k, b0 + jb] -= cp[k, jb] * x[ia, k + 1, b0 + jb]


@nb.njit(**_JIT)
def solve_last(x, lam, a, b, inv_h2, t_lo, t_hi, pin):
    """Solve along the last (contiguous) axis of x (A, B, N) in place; lam has shape (A, B)."""
    A, B, N = x.shape
    e = b * inv_h2
    for task in prange(A * B):
        ia = task // B
        ib = task % B
        lb = lam[ia, ib]
        line = x[ia, ib]
        cp = np.empty(N)
        if pin and lb == 0.0:
            line[0] = 0.0
            cp[0] = 0.0
        else:
            m0 = 1.0 / (a + b * (lb + t_lo * inv_h2))
            line[0] *= m0
            cp[0] = e * m0
        for k in range(1, N):
            t = t_hi if k == N - 1 else -2.0
            mk = 1.0 / (a + b * (lb + t * inv_h2) - e * cp[k - 1])
            cp[k] = e * mk
            line[k] = (line[k] - e * line[k - 1]) * mk
        for k in range(N - 2, -1, -1):
            line[k] -= cp[k] * line[k + 1]


def solve_along(x: np.ndarray, axis: int, lam: np.ndarray, a: float, b: float, h: float,
                t_lo: float, t_hi: float, pin: bool) -> None:
    """Dispatch to the kernel for ``axis``; ``lam`` is broadcastable over x without ``axis``."""
    if x.ndim != 3 or not x.flags.c_contiguous:
        raise ValueError("solve_along needs a C-contiguous 3-D array")
    inv_h2 = 1.0 / (h * h)
    if axis == 2:
        lv = np.ascontiguousarray(np.broadcast_to(lam, x.shape[:2]))
        solve_last(x, lv, a, b, inv_h2, t_lo, t_hi, pin)
    else:
        pre = int(np.prod(x.shape[:axis]))
        post = int(np.prod(x.shape[axis + 1:]))
        xv = x.reshape(pre, x.shape[axis], post)
        other = x.shape[:axis] + x.shape[axis + 1:]
        lv = np.ascontiguousarray(np.broadcast_to(lam, other)).reshape(pre, post)
        solve_middle(xv, lv, a, b, inv_h2, t_lo, t_hi, pin)
