"""``time.advection: galilean``: advection by each periodic line's mean velocity to fourth order.

References: the modified wavenumber of central differences (Lele 1992, JCP 103, 16, eq. 2.1.3 and
table I): the wide second-order difference gives sin(kh)/h, the fourth-order one
(8 sin kh - sin 2kh)/6h, so the error of advection by a uniform velocity falls as h^2 and h^4;
Galilean invariance of the continuous equations (a uniform shift c of the velocity adds exactly
c d/dx to the advection); conservation of momentum and kinetic energy by a constant-coefficient
antisymmetric difference on periodic lines.
"""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.fluid.timestepper import FluidSolver
from ibmflow.grid import Grid


def _grid(n, walls_z=False):
    return Grid((n, 8, 8), (1.0, 1.0, 1.0), (True, True, not walls_z))


def _advection(g, fields, advection):
    """H of the first RK stage (advection only: nu = 0)."""
    s = FluidSolver(g, 0.0, advection=advection)
    s.set_velocity(*fields)
    dt = 1.0
    s.predict(0, dt)
    gam = s.stages[0][0]
    return [(st - f) / (gam * dt) for st, f in zip(s.predicted, s.velocity)]


@pytest.mark.parametrize("advection, order", [("central", 2.0), ("galilean", 4.0)])
def test_uniform_advection_converges_at_the_schemes_order(advection, order):
    """v = sin(2 pi x) carried by u = U: H_v = -U v' exactly (u uniform, so the field is
    divergence-free on the grid); the error falls as h^order (tolerance 0.15 on the order)."""
    U, errs = 0.7, []
    for n in (16, 32):
        g = _grid(n)
        x = g.centres(0)[:, None, None] * np.ones(g.shape)
        u = np.full(g.shape, U)
        v = np.sin(2 * np.pi * x)
        h = _advection(g, (u, v, np.zeros(g.shape)), advection)
        exact = -U * 2 * np.pi * np.cos(2 * np.pi * x)
        errs.append(np.abs(h[1] - exact)[1:-1, 1:-1, 1:-1].max())
        assert np.abs(h[0]).max() < 1e-12 and np.abs(h[2]).max() < 1e-12
    assert np.log2(errs[0] / errs[1]) == pytest.approx(order, abs=0.15)


def _divergence_free(g, rng):
    """A random discretely divergence-free field with walls along z (the solver's projection)."""
    s = FluidSolver(g, 1.0)
    return s.project_copy(tuple(rng.standard_normal(g.shape) for _ in range(3)), True)


@pytest.mark.parametrize("advection", ["central", "galilean"])
def test_a_uniform_shift_adds_the_schemes_uniform_advection(advection):
    """Galilean invariance: H(u + c e_x) - H(u) = -c D f, D the wide second-order difference
    (central) or the fourth-order one (galilean), on every component, to round-off (1e-10 of
    the terms); walls along z, so the lines near them carry their own means."""
    rng = np.random.default_rng(4)
    g = _grid(12, walls_z=True)
    fields = _divergence_free(g, rng)
    c = 0.9
    shifted = (fields[0] + c,) + fields[1:]
    h0 = _advection(g, fields, advection)
    h1 = _advection(g, shifted, advection)
    for comp in range(3):
        f = fields[comp][1:-1, 1:-1, 1:-1]
        d2 = (np.roll(f, -1, 0) - np.roll(f, 1, 0)) / 2
        d4 = (8 * (np.roll(f, -1, 0) - np.roll(f, 1, 0)) - (np.roll(f, -2, 0) - np.roll(f, 2, 0))) / 12
        d = (d4 if advection == "galilean" else d2) * g.cells[0]
        got = (h1[comp] - h0[comp])[1:-1, 1:-1, 1:-1]
        if comp == 2:  # w on the walls' faces is not advanced
            got, d = got[:, :, :-1], d[:, :, :-1]
        assert np.abs(got + c * d).max() < 1e-10 * np.abs(h0[comp]).max()


def test_the_correction_keeps_momentum_and_kinetic_energy():
    """The correction alone (galilean minus central H) sums to zero per component and does no
    work on the field (sum u.H = 0), to round-off, for a random field that is not
    divergence-free, with walls along z."""
    rng = np.random.default_rng(7)
    g = _grid(10, walls_z=True)
    s = FluidSolver(g, 0.0)
    s.set_velocity(*(rng.standard_normal(g.shape) for _ in range(3)))
    fields = s.velocity
    dh = [a - b for a, b in zip(_advection(g, fields, "galilean"), _advection(g, fields, "central"))]
    for comp in range(3):
        end = -2 if comp == 2 else -1  # w's wall faces are not advanced
        r = dh[comp][1:-1, 1:-1, 1:end]
        f = fields[comp][1:-1, 1:-1, 1:end]
        scale = np.abs(r).sum()
        assert scale > 1e-3
        assert abs(r.sum()) < 1e-12 * scale
        assert abs((f * r).sum()) < 1e-12 * np.abs(f * r).sum()


def _scene(cells, periodic=("x", "y")):
    ax = {a: ("periodic" if a in periodic else {"kind": "wall"}) for a in "xyz"}
    return {"domain": {"lengths": [1, 1, 1], "cells": cells, "boundaries": ax},
            "fluid": {"density": 1.0, "viscosity": 0.01},
            "initial": {"kind": "rest"}, "time": {"steps": 1, "advection": "galilean"}}


def test_galilean_is_refused_without_a_periodic_axis_of_5_cells():
    """The refusal names time.advection and what it needs."""
    with pytest.raises(ConfigError, match=r"time\.advection.*none"):
        load_scene(_scene([8, 8, 8], periodic=()))
    with pytest.raises(ConfigError, match=r"time\.advection.*at least 5 cells.*y has 4"):
        load_scene(_scene([8, 4, 8]))
    load_scene(_scene([8, 5, 8]))
