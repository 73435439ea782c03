"""The fused response P (1 - cn L)^-1 P of ``fluid/mixed.py`` is the operator the solves give
one by one (``FluidSolver.project_copy``, ``helmholtz_inverse``), to round-off."""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.fluid.mixed import MixedResponse
from ibmflow.fluid.operators import fill_ghosts
from ibmflow.fluid.timestepper import Drive, FluidSolver
from ibmflow.grid import Grid


def _one_by_one(fl, fields, cn):
    kept = list(fl.project_copy(fields, homogeneous=True))
    for c in range(3):
        fl.helmholtz_inverse(c, kept[c], cn)
    return kept, fl.project_copy(kept, homogeneous=True)


@pytest.mark.parametrize("cells, drive", [
    ((12, 10, 8), Drive()),
    ((8, 12, 9), Drive("bulk_velocity", 0, 1.0)),
    ((10, 8, 6), Drive("bulk_velocity", 1, 1.0)),
])
@pytest.mark.parametrize("cn", [0.0, 0.3, 40.0])
def test_the_fused_response_is_the_solves_one_by_one(cells, drive, cn):
    """Random sources (ghosts included, as the spreading leaves them) on grids periodic along x
    and y with walls normal to z, cn = theta nu alpha dt / h^2 from 0 to 40 (h = 1/cells) and a
    held flow rate along x or y: the interiors of H^-1 P f and of P H^-1 P f agree with the
    solves one by one to 1e-12 of their largest value (round-off of transforms of different
    kinds: DCT/DST along z against column solves)."""
    grid = Grid(cells, (1.0, 1.3, 0.9), (True, True, False))
    fl = FluidSolver(grid, 1.0, "crank_nicolson", drive)
    rng = np.random.default_rng(3)
    fields = [rng.standard_normal(grid.shape) for _ in range(3)]
    h2 = min(grid.spacing) ** 2
    kept_ref, seen_ref = _one_by_one(fl, fields, cn * h2)
    m = MixedResponse(grid, 1, drive.axis if drive.kind == "bulk_velocity" else -1)
    per, walls = np.array(grid.periodic), np.zeros((3, 2, 3))

    def fill(f, c):
        fill_ghosts(f, c, per, walls)

    kept, seen = m.response(m.forward(fields), cn * h2)
    kept, seen = m.inverse(kept, fill), m.inverse(seen, fill)
    nx, ny, nz = cells
    for c in range(3):
        sl = (slice(1, nx + 1), slice(1, ny + 1), slice(1, nz if c == 2 else nz + 1))
        for got, ref in ((kept[c], kept_ref[c]), (seen[c], seen_ref[c])):
            scale = np.max(np.abs(ref[sl]))
            assert np.max(np.abs(got[sl] - ref[sl])) < 1e-12 * scale, c
        np.testing.assert_allclose(seen[c], seen_ref[c], atol=1e-12 * np.max(np.abs(seen_ref[c])))


def test_a_wall_along_x_or_y_takes_the_solves_one_by_one():
    """The fused response needs x and y periodic and walls normal to z; a duct does not."""
    assert MixedResponse.applies(Grid((8, 8, 8), (1, 1, 1), (True, True, False)))
    assert not MixedResponse.applies(Grid((8, 8, 8), (1, 1, 1), (True, False, False)))
    assert not MixedResponse.applies(Grid((8, 8, 8), (1, 1, 1), (True, True, True)))
