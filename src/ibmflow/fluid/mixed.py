"""The homogeneous response P (1 - cn L)^-1 P to a source, fused in mixed space.

Direct forcing's marker system inside the implicit viscous solve applies, per iteration, the
projection P, the implicit viscous inverse (1 - cn L)^-1 of each component and P again
(``forcing/marker_implicit.py``). Taken one by one, that is two Poisson and three Helmholtz
solves, each a transform pair along every axis. With x and y periodic and walls normal to z,
all three are diagonal in the Fourier modes along x and y and tridiagonal along z, so one forward
transform of each component, column solves along z, and one inverse transform (of the response
and, once per solve, of its sum) give the same operator: the discrete divergence, gradient and
7-point Laplacian of ``fluid/operators.py`` (Schumann & Sweet 1988; Orlandi 2000), to round-off.
"""

from __future__ import annotations

import numba as nb
import numpy as np
import scipy.fft as sfft
from numba import prange

_JIT = dict(cache=True, parallel=True, nogil=True, error_model="numpy")


@nb.njit(**_JIT)
def _project(U, V, W, dx, dy, lam, hz, comp, Uo, Vo, Wo):
    """P on the modes (kx, ky) of U, V (cell rows along z) and W (the nz - 1 inner z-faces),
    into Uo, Vo, Wo (which may be U, V, W): phi from D G phi = D u (walls: zero normal
    gradient), u - G phi; with ``comp`` 0 or 1, that component's mean (its flow rate) is
    removed, as a held flow rate does."""
    nx, nyh, nz = U.shape
    i2 = 1.0 / (hz * hz)
    for i in prange(nx):
        r = np.empty(nz, np.complex128)
        c = np.empty(nz)
        for j in range(nyh):
            gx, gy = dx[i], dy[j]
            for k in range(nz):
                top = W[i, j, k] if k < nz - 1 else 0.0
                bot = W[i, j, k - 1] if k > 0 else 0.0
                r[k] = gx * U[i, j, k] + gy * V[i, j, k] + (top - bot) * (1.0 / hz)
            lo = 0
            if lam[i, j] == 0.0:  # the null mode: phi_0 = 0, the first row is redundant
                r[0] = 0.0
                lo = 1
            # Thomas along z: off-diagonals 1/hz^2, diagonal -lam - 2/hz^2 (ends -lam - 1/hz^2)
            for k in range(lo, nz):
                d = -lam[i, j] - (1.0 if (k == 0 or k == nz - 1) else 2.0) * i2
                if k > lo:
                    d -= i2 * c[k - 1]
                    dinv = 1.0 / d
                    r[k] = (r[k] - i2 * r[k - 1]) * dinv
                else:
                    dinv = 1.0 / d
                    r[k] = r[k] * dinv
                c[k] = i2 * dinv
            for k in range(nz - 2, lo - 1, -1):
                r[k] -= c[k] * r[k + 1]
            ex, ey = -np.conj(gx), -np.conj(gy)  # G = -D^T
            for k in range(nz):
                Uo[i, j, k] = U[i, j, k] - ex * r[k]
                Vo[i, j, k] = V[i, j, k] - ey * r[k]
            for k in range(nz - 1):
                Wo[i, j, k] = W[i, j, k] - (r[k + 1] - r[k]) * (1.0 / hz)
    if comp >= 0:
        X = Uo if comp == 0 else Vo
        s = 0.0 + 0.0j
        for k in range(nz):
            s += X[0, 0, k]
        s /= nz
        for k in range(nz):
            X[0, 0, k] -= s


@nb.njit(**_JIT)
def _helmholtz(X, lam, cn, hz, end):
    """(1 - cn L)^-1 in place on the modes of one component: ``end`` 3 for cell rows between
    no-slip walls (ghost -u_1), 2 for the inner faces of the wall-normal component."""
    nx, nyh, n = X.shape
    a = -cn / (hz * hz)
    for i in prange(nx):
        c = np.empty(n)
        for j in range(nyh):
            base = 1.0 + cn * lam[i, j]
            for k in range(n):
                d = base - a * (end if (k == 0 or k == n - 1) else 2.0)
                if k > 0:
                    d -= a * c[k - 1]
                    dinv = 1.0 / d
                    X[i, j, k] = (X[i, j, k] - a * X[i, j, k - 1]) * dinv
                else:
                    dinv = 1.0 / d
                    X[i, j, k] = X[i, j, k] * dinv
                c[k] = a * dinv
            for k in range(n - 2, -1, -1):
                X[i, j, k] -= c[k] * X[i, j, k + 1]


class MixedResponse:
    """P (1 - cn L)^-1 P on ghosted velocity arrays of a grid periodic along x and y with walls
    normal to z; ``applies`` says whether a grid is one."""

    @staticmethod
    def applies(grid) -> bool:
        p = grid.periodic
        return bool(p[0] and p[1] and not p[2]) and grid.cells[2] >= 2

    def __init__(self, grid, workers: int, held_axis: int = -1):
        nx, ny, nz = grid.cells
        hx, hy, hz = grid.spacing
        self.cells, self.hz, self.workers, self.held = (nx, ny, nz), hz, workers, held_axis
        tx = 2.0 * np.pi * np.arange(nx) / nx
        ty = 2.0 * np.pi * np.arange(ny // 2 + 1) / ny
        self.dx = (1.0 - np.exp(-1j * tx)) / hx  # D: backward difference of faces to cells
        self.dy = (1.0 - np.exp(-1j * ty)) / hy
        self.lam = np.add.outer(np.abs(self.dx) ** 2, np.abs(self.dy) ** 2)
        self.lam[0, 0] = 0.0

    def _interior(self, c: int):
        nx, ny, nz = self.cells
        return (slice(1, nx + 1), slice(1, ny + 1), slice(1, nz if c == 2 else nz + 1))

    def forward(self, fields):
        """The modes of the interior unknowns of three ghosted arrays."""
        return [sfft.rfftn(f[self._interior(c)], axes=(0, 1), workers=self.workers)
                for c, f in enumerate(fields)]

    def response(self, modes, cn: float):
        """(1 - cn L)^-1 P of the modes, in place, and P (1 - cn L)^-1 P of them, new."""
        U, V, W = modes
        _project(U, V, W, self.dx, self.dy, self.lam, self.hz, self.held, U, V, W)
        for c, X in enumerate(modes):
            _helmholtz(X, self.lam, cn, self.hz, 2.0 if c == 2 else 3.0)
        seen = [np.empty_like(X) for X in modes]
        _project(U, V, W, self.dx, self.dy, self.lam, self.hz, self.held, *seen)
        return modes, seen

    def inverse(self, modes, fill) -> list[np.ndarray]:
        """Ghosted arrays (homogeneous ghosts, ``fill(f, c)``) from the modes."""
        nx, ny, nz = self.cells
        out = []
        for c, X in enumerate(modes):
            f = np.zeros((nx + 2, ny + 2, nz + 2))
            f[self._interior(c)] = sfft.irfftn(X, s=(nx, ny), axes=(0, 1), workers=self.workers)
            fill(f, c)
            out.append(f)
        return out
