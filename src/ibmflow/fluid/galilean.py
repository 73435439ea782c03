"""Advection by each periodic line's mean velocity to fourth order (``time.advection: galilean``).

The second-order divergence form (Orlandi 2000) advects a field f by a uniform velocity U along
a periodic axis as U (f_{i+1} - f_{i-1}) / 2h on a divergence-free field (its error
-U h^2/6 f''' carries a disturbance swept across the grid at U more slowly than the flow). The
correction adds -U_line (D4 - D2w) f, D4 the fourth-order central difference
(8 (f_{i+1} - f_{i-1}) - (f_{i+2} - f_{i-2})) / 12h and D2w the wide second-order one, with
U_line the mean along the line of the axis's velocity component: the advection by U_line is then
fourth order, the rest of the field keeps the second-order scheme, and a uniform shift of the
velocity by c changes the advection by exactly c D4 f. On each line U_line is a constant and
D4 - D2w is antisymmetric and sums to zero, so the correction keeps the fluid's momentum and
kinetic energy exactly, as the base scheme does.

The kernel works along array axis 0; other axes are passed as transposed views (see
``correct``).
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba import prange

# max over k h of the fourth-order central difference's modified wavenumber, (8 sin t - sin 2t)/6
D4_WAVENUMBER_MAX = 1.3722


@nb.njit(cache=True, parallel=True, nogil=True, error_model="numpy")
def _correct_axis0(a, b, c, dxi, gdt, sa, sb, sc, ha, hb, hc, means):
    """Add -U_line (D4 - D2w) of ``a``, ``b``, ``c`` along axis 0 (periodic) to the stage's H
    (``ha``...) and, times ``gdt``, to the predicted velocity (``sa``...). ``a`` is the velocity
    along axis 0 (on its faces), ``b`` and ``c`` those staggered along axes 1 and 2."""
    n0 = a.shape[0] - 2
    n1 = a.shape[1] - 2
    n2 = a.shape[2] - 2
    # per-line means of a over the interior along axis 0, ghost lines included
    for j in prange(n1 + 2):
        for k in range(n2 + 2):
            means[j, k] = 0.0
        for i in range(1, n0 + 1):
            for k in range(n2 + 2):
                means[j, k] += a[i, j, k]
        for k in range(n2 + 2):
            means[j, k] /= n0
    s = dxi / 12.0
    for i in prange(1, n0 + 1):
        p1 = i + 1 if i < n0 else 1
        p2 = (i + 1) % n0 + 1
        m1 = i - 1 if i > 1 else n0
        m2 = (i - 3) % n0 + 1
        for j in range(1, n1 + 1):
            for k in range(1, n2 + 1):
                d = (2.0 * (a[p1, j, k] - a[m1, j, k]) - (a[p2, j, k] - a[m2, j, k])) * s
                r = -means[j, k] * d
                sa[i, j, k] += gdt * r
                ha[i, j, k] += r
                d = (2.0 * (b[p1, j, k] - b[m1, j, k]) - (b[p2, j, k] - b[m2, j, k])) * s
                r = -0.5 * (means[j, k] + means[j + 1, k]) * d
                sb[i, j, k] += gdt * r
                hb[i, j, k] += r
                d = (2.0 * (c[p1, j, k] - c[m1, j, k]) - (c[p2, j, k] - c[m2, j, k])) * s
                r = -0.5 * (means[j, k] + means[j, k + 1]) * d
                sc[i, j, k] += gdt * r
                hc[i, j, k] += r


# (axis, the array axes in the order the kernel takes them)
_ORDER = {0: (0, 1, 2), 1: (1, 0, 2), 2: (2, 0, 1)}


def correct(axes, spacing, velocity, star, held, gdt: float, means) -> None:
    """The correction along each periodic axis in ``axes``, after ``momentum_stage``.

    ``velocity``, ``star``, ``held``: the (u, v, w) of the stage's start, its predicted velocity
    and its H; ``means``: per axis a scratch array of the two other axes' ghosted shape."""
    for ax in axes:
        order = _ORDER[ax]
        comps = (ax,) + tuple(c for c in range(3) if c != ax)  # along, then the two others

        def view(fields):
            return [fields[c].transpose(order) for c in comps]

        _correct_axis0(*view(velocity), 1.0 / spacing[ax], gdt, *view(star), *view(held),
                       means[ax])


def line_scratch(shape, axes) -> dict:
    """Scratch arrays for ``correct`` (shape: a ghosted field's)."""
    return {ax: np.zeros([shape[a] for a in _ORDER[ax][1:]]) for ax in axes}
