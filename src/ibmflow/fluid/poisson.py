"""Direct spectral solvers for the second-order discrete Poisson and Helmholtz equations.

The 7-point Laplacian on a uniform grid is diagonalised axis by axis (Schumann & Sweet 1988):
periodic axes by the FFT, eigenvalues -4 sin^2(pi k / N) / h^2; cell-centred unknowns with a
zero-gradient wall (pressure) by the DCT-II, and with an antisymmetric ghost (tangential velocity)
by the DST-II, both -4 sin^2(pi k / 2N) / h^2; face unknowns between two Dirichlet walls (normal
velocity, N-1 unknowns) by the DST-I, with the same eigenvalues for k = 1..N-1. The inverse is exact
to round-off for any mix of periodic and wall axes.
"""

from __future__ import annotations

import numpy as np
import scipy.fft as sfft

PERIODIC, NEUMANN, DIRICHLET_CELL, DIRICHLET_FACE = "periodic", "neumann", "dirichlet_cell", "dirichlet_face"

_REAL = {NEUMANN: (sfft.dct, sfft.idct, 2), DIRICHLET_CELL: (sfft.dst, sfft.idst, 2),
         DIRICHLET_FACE: (sfft.dst, sfft.idst, 1)}


def eigenvalues(kind: str, ncells: int, h: float) -> np.ndarray:
    """Eigenvalues of the 1-D second difference for the unknowns of an axis of ``ncells`` cells."""
    if kind == PERIODIC:
        k = np.arange(ncells)
        return -4.0 * np.sin(np.pi * k / ncells) ** 2 / h**2
    if kind == NEUMANN:
        k = np.arange(ncells)
    elif kind == DIRICHLET_CELL:
        k = np.arange(1, ncells + 1)
    elif kind == DIRICHLET_FACE:
        k = np.arange(1, ncells)
    else:
        raise ValueError(f"unknown axis kind {kind!r}")
    return -4.0 * np.sin(np.pi * k / (2 * ncells)) ** 2 / h**2


# diagonal end entries of the 1-D second difference (times h^2) for the line solver
_END = {NEUMANN: -1.0, DIRICHLET_CELL: -3.0, DIRICHLET_FACE: -2.0}


class SpectralSolver:
    """Solves ``(a + b L) x = r`` for the interior unknowns (no ghosts) of one staggered variable.

    ``kinds[axis]`` is one of periodic / neumann / dirichlet_cell / dirichlet_face. With ``a = 0``
    (Poisson) the null mode of an all-periodic/Neumann operator is set to zero (zero-mean solution).
    With ``line_solve`` a wall axis other than z is solved by batched Thomas sweeps instead of a
    sine/cosine transform pair (the same exact inverse, at lower cost).
    """

    def __init__(self, kinds: tuple[str, str, str], cells: tuple[int, int, int],
                 spacing: tuple[float, float, float], workers: int = 1, line_solve: bool = False):
        self.kinds = kinds
        self.workers = workers
        walls = [a for a in range(3) if kinds[a] != PERIODIC]
        # the Thomas sweeps vectorise across the contiguous axis, so solve along y or x, never z
        lines = [a for a in (1, 0) if a in walls]
        self.line_axis = lines[0] if (line_solve and lines) else None
        self.periodic_axes = tuple(a for a in range(3) if kinds[a] == PERIODIC)
        self.real_axes = tuple(a for a in walls if a != self.line_axis)
        self.shape = tuple(cells[a] - 1 if kinds[a] == DIRICHLET_FACE else cells[a]
                           for a in range(3))
        self.spacing = spacing
        lam = []
        for a in range(3):
            if a == self.line_axis:
                lam.append(np.zeros((1, 1, 1)))
                continue
            e = eigenvalues(kinds[a], cells[a], spacing[a])
            if self.periodic_axes and a == self.periodic_axes[-1]:
                e = e[: cells[a] // 2 + 1]  # rfft keeps the non-negative half
            sh = [1, 1, 1]
            sh[a] = e.size
            lam.append(e.reshape(sh))
        self.lam = lam[0] + lam[1] + lam[2]
        if self.line_axis is not None:
            self.lam = np.take(self.lam, 0, axis=self.line_axis)  # eigenvalues of the other axes
        self._inverse_cache: dict[tuple[float, float], np.ndarray] = {}

    def _inverse(self, a: float, b: float) -> np.ndarray:
        key = (a, b)
        inv = self._inverse_cache.get(key)
        if inv is None:
            denom = a + b * self.lam
            with np.errstate(divide="ignore"):
                inv = np.where(denom == 0.0, 0.0, 1.0 / denom)
            if len(self._inverse_cache) > 8:
                self._inverse_cache.clear()
            self._inverse_cache[key] = inv
        return inv

    def solve(self, r: np.ndarray, a: float = 0.0, b: float = 1.0) -> np.ndarray:
        """Return x with ``(a + b L) x = r``; ``r`` may be overwritten."""
        if r.shape != self.shape:
            raise ValueError(f"right-hand side has shape {r.shape}, solver expects {self.shape}")
        w = self.workers
        x = r
        for ax in self.real_axes:
            fwd, _, t = _REAL[self.kinds[ax]]
            x = fwd(x, type=t, axis=ax, workers=w, overwrite_x=True)
        if self.periodic_axes:
            x = sfft.rfftn(x, axes=self.periodic_axes, workers=w, overwrite_x=True)
        if self.line_axis is None:
            x *= self._inverse(a, b)
        else:
            self._line_solve(x, a, b)
        if self.periodic_axes:
            s = [self.shape[ax] for ax in self.periodic_axes]
            x = sfft.irfftn(x, s=s, axes=self.periodic_axes, workers=w, overwrite_x=True)
        for ax in reversed(self.real_axes):
            _, inv, t = _REAL[self.kinds[ax]]
            x = inv(x, type=t, axis=ax, workers=w, overwrite_x=True)
        return x

    def _line_solve(self, x: np.ndarray, a: float, b: float) -> None:
        from ibmflow.fluid.tridiagonal import solve_along

        ax = self.line_axis
        kind = self.kinds[ax]
        pin = a == 0.0 and kind == NEUMANN
        if not x.flags.c_contiguous:
            raise RuntimeError("spectral array is not contiguous")
        solve_along(x, ax, self.lam, a, b, self.spacing[ax], _END[kind], _END[kind], pin)
        if pin and np.all(self.lam.flat[0] == 0.0):
            line = [0, 0, 0]
            line[ax] = slice(None)
            x[tuple(line)] -= x[tuple(line)].mean()  # the null mode: zero mean
