"""Direct spectral Poisson/Helmholtz solvers: manufactured solutions and projection."""

import itertools

import numpy as np
import pytest

from ibmflow.fluid.poisson import (DIRICHLET_CELL, DIRICHLET_FACE, NEUMANN, PERIODIC,
                                   SpectralSolver)
from ibmflow.fluid.timestepper import FluidSolver
from ibmflow.grid import Grid

CELLS = (12, 10, 14)
SPACING = (0.1, 0.13, 0.07)


def laplacian(x, kinds, h):
    """Reference 7-point Laplacian with the ghost rule of each axis kind, written independently."""
    out = np.zeros_like(x)
    for a, kind in enumerate(kinds):
        xm, xp = np.roll(x, 1, a), np.roll(x, -1, a)
        first, last = [slice(None)] * 3, [slice(None)] * 3
        first[a], last[a] = 0, -1
        first, last = tuple(first), tuple(last)
        if kind == NEUMANN:
            xm[first], xp[last] = x[first], x[last]
        elif kind == DIRICHLET_CELL:
            xm[first], xp[last] = -x[first], -x[last]
        elif kind == DIRICHLET_FACE:
            xm[first], xp[last] = 0.0, 0.0
        out += (xp - 2 * x + xm) / h[a] ** 2
    return out


POISSON_CASES = {
    "all periodic": (PERIODIC, PERIODIC, PERIODIC),
    "one wall axis": (PERIODIC, NEUMANN, PERIODIC),
    "two wall axes": (PERIODIC, NEUMANN, NEUMANN),
    "three wall axes": (NEUMANN, NEUMANN, NEUMANN),
}


@pytest.mark.parametrize("name", POISSON_CASES)
def test_poisson_manufactured_random(name):
    kinds = POISSON_CASES[name]
    s = SpectralSolver(kinds, CELLS, SPACING)
    x = np.random.default_rng(1).standard_normal(s.shape)
    x -= x.mean()  # the null space of a periodic/Neumann Laplacian is the constant
    y = s.solve(laplacian(x, kinds, SPACING))
    # manufactured solution recovered to round-off: relative error < 1e-12 (issue 2 acceptance)
    assert np.max(np.abs(y - x)) / np.max(np.abs(x)) < 1e-12


@pytest.mark.parametrize("name", POISSON_CASES)
def test_poisson_manufactured_eigenmode(name):
    """p = prod cos/exp modes, exact eigenfunctions of the discrete operator with these BCs."""
    kinds = POISSON_CASES[name]
    s = SpectralSolver(kinds, CELLS, SPACING)
    p = np.ones(s.shape)
    lam = 0.0
    for a, kind in enumerate(kinds):
        n, h = CELLS[a], SPACING[a]
        c = (np.arange(n) + 0.5) * h
        L = n * h
        if kind == PERIODIC:
            k = 2 * np.pi * 2 / L
            f = np.cos(k * c + 0.3)
        else:
            k = np.pi * 3 / L
            f = np.cos(k * c)
        lam += -4 * np.sin(k * h / 2) ** 2 / h**2  # discrete eigenvalue of the mode
        sh = [1, 1, 1]
        sh[a] = n
        p = p * f.reshape(sh)
    y = s.solve(lam * p)
    # relative error < 1e-12 against the analytic mode (issue 2 acceptance)
    assert np.max(np.abs(y - p)) / np.max(np.abs(p)) < 1e-12


@pytest.mark.parametrize("kinds", [k for k in itertools.product(
    (PERIODIC, DIRICHLET_CELL, DIRICHLET_FACE), repeat=3) if k.count(PERIODIC) < 3][:10])
def test_helmholtz_manufactured(kinds):
    s = SpectralSolver(kinds, CELLS, SPACING)
    x = np.random.default_rng(2).standard_normal(s.shape)
    c = 0.37 * min(SPACING) ** 2
    y = s.solve(x - c * laplacian(x, kinds, SPACING), 1.0, -c)
    assert np.max(np.abs(y - x)) / np.max(np.abs(x)) < 1e-12  # direct solve, round-off


@pytest.mark.parametrize("periodic", [(True, True, True), (True, False, True), (True, False, False),
                                      (False, False, False)])
def test_projection_is_divergence_free(periodic):
    grid = Grid((16, 12, 10), (1.0, 0.8, 0.6), periodic)
    solver = FluidSolver(grid, nu=0.01)
    rng = np.random.default_rng(3)
    solver.set_velocity(*(rng.standard_normal(grid.shape) for _ in range(3)))
    solver.step(1e-3)  # three projections
    grad_scale = max(solver.max_speeds()) / min(grid.spacing)
    # divergence after projection < 1e-12 relative to the velocity gradient scale (issue 2)
    assert solver.max_divergence() / grad_scale < 1e-12
