"""The uniform staggered (MAC) grid and its boundary conditions (ghost-layer filling).

Per axis the boundary is periodic or a pair of no-slip walls at the faces 0 and n, each with a
prescribed tangential velocity. Ghost rules: periodic copies; the wall-normal component is zero on
the wall faces; a tangential component is reflected, ``u_g = 2 u_wall - u_1`` (second order).
The pressure has a zero normal gradient at walls, ``p_g = p_1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

AXES = "xyz"


@dataclass(frozen=True)
class Grid:
    cells: tuple[int, int, int]
    lengths: tuple[float, float, float]
    periodic: tuple[bool, bool, bool]
    # wall_velocity[axis, side, component]: velocity of the wall at the low (0) / high (1) face
    wall_velocity: np.ndarray = field(default_factory=lambda: np.zeros((3, 2, 3)))

    @property
    def spacing(self) -> tuple[float, float, float]:
        return tuple(L / n for L, n in zip(self.lengths, self.cells))  # type: ignore[return-value]

    @property
    def shape(self) -> tuple[int, int, int]:
        """Shape of a ghosted array."""
        return tuple(n + 2 for n in self.cells)  # type: ignore[return-value]

    @property
    def ncells(self) -> int:
        return int(np.prod(self.cells))

    @property
    def cell_volume(self) -> float:
        return float(np.prod(self.spacing))

    def centres(self, axis: int) -> np.ndarray:
        """Cell-centre coordinates along ``axis`` for ghosted indices 0..n+1."""
        h = self.spacing[axis]
        return (np.arange(self.cells[axis] + 2) - 0.5) * h

    def faces(self, axis: int) -> np.ndarray:
        """Face coordinates along ``axis`` for ghosted indices 0..n+1 (face i at i*h)."""
        h = self.spacing[axis]
        return np.arange(self.cells[axis] + 2) * h

    def component_coords(self, comp: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """1-D coordinates (ghosted) of velocity component ``comp`` along x, y, z."""
        return tuple(self.faces(a) if a == comp else self.centres(a)  # type: ignore[return-value]
                     for a in range(3))

    def zeros(self) -> np.ndarray:
        return np.zeros(self.shape)

    def interior(self, a: np.ndarray) -> np.ndarray:
        return a[1:-1, 1:-1, 1:-1]

    def fill_velocity(self, comps: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        from ibmflow.fluid.operators import fill_ghosts

        per = np.array(self.periodic)
        for c, f in enumerate(comps):
            fill_ghosts(f, c, per, self.wall_velocity)

    def fill_scalar(self, f: np.ndarray) -> None:
        """Ghosts of a cell-centred scalar with zero normal gradient at walls."""
        for a in range(3):
            n = self.cells[a]
            lo, hi, first, last = _slices(a, 0), _slices(a, n + 1), _slices(a, 1), _slices(a, n)
            if self.periodic[a]:
                f[lo], f[hi] = f[last], f[first]
            else:
                f[lo], f[hi] = f[first], f[last]


def _slices(axis: int, index: int) -> tuple:
    s: list = [slice(None)] * 3
    s[axis] = index
    return tuple(s)
