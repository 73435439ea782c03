"""Plane Couette and plane Poiseuille flow at steady state."""

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.fluid.analytic import plane_poiseuille
from ibmflow.simulation import Simulation


# (time.scheme: euler with crank_nicolson has the same steady states, but its stiffest modes
# decay by 1 - 4/(nu lambda dt) per step, about 12 x slower than RK3's three CN stages)
SCHEMES = [("rk3", "explicit"), ("rk3", "crank_nicolson"), ("euler", "backward_euler")]


@pytest.mark.parametrize("scheme, viscous", SCHEMES)
def test_plane_couette_exact(example, scheme, viscous):
    """The one-stage IMEX Euler step (``time.scheme: euler``) has the same steady states."""
    scene = load_scene(example("plane_couette.yaml"), [f"time.viscous={viscous}", "time.end=1.0",
                                                       f"time.scheme={scheme}"])
    sim = Simulation(scene)
    summary = sim.run()
    assert summary["stop_reason"] == "steady"
    # the linear profile is exact for central differences and the reflected ghost: < 1e-10
    # relative at steady state (issue 2 acceptance)
    assert summary["diagnostics"]["reference"]["error"] < 1e-10


def poiseuille(n, viscous="explicit", scheme="rk3"):
    scene = load_scene({
        "domain": {"lengths": [1e-6, 1e-6, 8e-6], "cells": [2, 2, n],
                   "boundaries": {"z": "wall"}},
        "fluid": {"density": 1000.0, "viscosity": 1e-3},
        "driving": {"kind": "pressure_gradient", "axis": "x", "value": 1e6},
        "reference": {"kind": "plane_poiseuille"},
        "time": {"end": 1.0, "steady_tolerance": 1e-13, "viscous": viscous, "scheme": scheme},
    })
    sim = Simulation(scene)
    summary = sim.run()
    assert summary["stop_reason"] == "steady"
    return sim, summary["diagnostics"]["reference"]["error"]


@pytest.mark.parametrize("scheme, viscous", SCHEMES)
def test_plane_poiseuille_steady_state(scheme, viscous):
    """The discrete steady state is the parabola shifted by G h^2 / (8 mu).

    The second-order wall closure u_ghost = -u_1 is exact for linear profiles only; for the
    parabola u = G z (H - z) / (2 mu) the discrete steady solution is that parabola plus the
    constant G h^2 / (8 mu) (insert it into the difference equation and the ghost rule). The
    solver must reach that state to round-off, and the error against the exact parabola must
    fall as h^2.
    """
    sim, _ = poiseuille(16, viscous, scheme)
    g = sim.grid
    z = g.centres(2)[1:-1]
    G, mu, h = 1e6, 1e-3, g.spacing[2]
    expected = plane_poiseuille(z, g.lengths[2], -G, mu) + G * h**2 / (8 * mu)
    u = g.interior(sim.fluid.u)[0, 0, :]
    assert np.max(np.abs(u - expected)) / np.max(expected) < 1e-10  # steady state to round-off


def test_plane_poiseuille_second_order():
    errors = [poiseuille(n, "crank_nicolson")[1] for n in (8, 16, 32)]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 1.99), errors  # exactly second order: the offset is (h/H)^2 u_max
