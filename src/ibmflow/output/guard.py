"""The per-step guard scan: max |u|, |v|, |w|, max |div u| and a non-finite flag in one pass.

One parallel kernel instead of four (three maxima and a divergence into a temporary), without
fastmath, which would let NaN through. The divergence is the projection's, cell by cell,
(u_i - u_{i-1}) / h_x + (v_j - v_{j-1}) / h_y + (w_k - w_{k-1}) / h_z, summed in the same order
as ``ibmflow.fluid.operators.divergence``.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _scan(u, v, w, dxi, dyi, dzi):
    nx = u.shape[0] - 2
    ny = u.shape[1] - 2
    nz = u.shape[2] - 2
    rows = np.zeros((nx, 5))
    for i in prange(1, nx + 1):
        mu = 0.0
        mv = 0.0
        mw = 0.0
        md = 0.0
        bad = 0.0  # x - x is 0 for finite x, NaN for NaN and inf; NaN sticks in the sum
        for j in range(1, ny + 1):
            u0, uxm, v0, vym, w0 = u[i, j], u[i - 1, j], v[i, j], v[i, j - 1], w[i, j]
            for k in range(1, nz + 1):
                a = abs(u0[k])
                b = abs(v0[k])
                c = abs(w0[k])
                d = abs((u0[k] - uxm[k]) * dxi + (v0[k] - vym[k]) * dyi + (w0[k] - w0[k - 1]) * dzi)
                mu = a if a > mu else mu
                mv = b if b > mv else mv
                mw = c if c > mw else mw
                md = d if d > md else md
                bad += (a - a) + (b - b) + (c - c)
        r = rows[i - 1]
        r[0] = mu
        r[1] = mv
        r[2] = mw
        r[3] = md
        r[4] = bad
    return rows


def scan(velocity, spacing) -> tuple[tuple[float, float, float], float, bool]:
    """((max|u|, max|v|, max|w|), max|div u|, all finite) over the interior of ghosted arrays."""
    rows = _scan(*velocity, *(1.0 / h for h in spacing))
    finite = bool(np.sum(rows[:, 4]) == 0.0)
    top = rows[:, :4].max(axis=0)
    return (float(top[0]), float(top[1]), float(top[2])), float(top[3]), finite
