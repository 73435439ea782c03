"""Taylor–Green vortex (2-D, in each plane of a 3-D grid) and ABC flow: spatial and temporal order."""

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.simulation import Simulation

TWO_PI = 2 * np.pi


def tgv_scene(n, plane="xy", **time):
    cells = [2, 2, 2]
    lengths = [TWO_PI * 2 / n] * 3
    for ax in plane:
        cells["xyz".index(ax)] = n
        lengths["xyz".index(ax)] = TWO_PI
    return load_scene({
        "domain": {"lengths": lengths, "cells": cells},
        "fluid": {"density": 1.0, "viscosity": 0.1},
        "initial": {"kind": "taylor_green", "plane": plane},
        "reference": {"kind": "taylor_green"},
        "time": {"end": 0.5, "cfl": 0.2, **time},
    })


def error(scene):
    sim = Simulation(scene)
    sim.run()
    return sim.diagnostics()["reference"]["error"]


def observed_orders(errors):
    e = np.array(errors)
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize("plane", ["xy", "xz", "yz"])
def test_taylor_green_spatial_order(plane):
    errors = [error(tgv_scene(n, plane)) for n in (16, 32, 64)]
    # second-order central differences: observed order >= 1.9 on 16/32/64 (issue 2 acceptance)
    assert np.all(observed_orders(errors) >= 1.9), errors


def test_abc_flow_spatial_order_3d():
    errors = []
    for n in (16, 32, 64):
        scene = load_scene({
            "domain": {"lengths": [TWO_PI] * 3, "cells": [n] * 3},
            "fluid": {"density": 1.0, "viscosity": 0.1},
            "initial": {"kind": "abc", "A": 1.0, "B": 0.7, "C": 0.4},
            "reference": {"kind": "abc"},
            "time": {"end": 0.25, "cfl": 0.3},
        })
        errors.append(error(scene))
    # exact 3-D solution (Beltrami flow), second order in space: order >= 1.9 (issue 2)
    assert np.all(observed_orders(errors) >= 1.9), errors


@pytest.mark.parametrize("viscous,expected", [("explicit", 3.0), ("crank_nicolson", 2.0)])
def test_taylor_green_temporal_order(viscous, expected):
    """Self-convergence in dt on a fixed 32^2 grid against a run with dt/32."""

    def velocity(dt):
        sim = Simulation(tgv_scene(32, dt=dt, viscous=viscous))
        sim.run()
        return sim.fluid.cell_centred_velocity()

    ref = velocity(0.04 / 32)
    errors = [np.max(np.abs(velocity(dt) - ref)) for dt in (0.08, 0.04, 0.02)]
    # RK3 (Wray 1990) is third order; Crank–Nicolson makes the step second order; allow 0.1 below
    assert np.all(observed_orders(errors) >= expected - 0.1), errors
