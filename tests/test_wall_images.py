"""Direct forcing's kernels at a wall: nodes beyond it are reflected (odd about the wall, the
ghost rule of ibmflow.grid extended), so the interpolated velocity meets the walls' boundary
condition, and the impulse the images carry to the wall is counted in the wall stresses.

Reference: Galilean invariance. Between two walls sliding at the same velocity U, a sphere
moving at U in fluid moving at U is the exact steady solution whatever its distance from a
wall. With the kernel cut at the wall (weight 0 beyond it), the markers' interpolation saw only
part of U, the forcing drove the fluid between sphere and wall to make it up: 31 % of U at a
gap of 0.3 h, the sphere 10 % slow, a wall stress of 5.7 Pa from nothing."""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.simulation import Simulation

U = 3.75e-3
BOX, CELLS = 3e-6, 15


def _moving_with_the_walls(gap_h: float, sets=()):
    h = BOX / CELLS
    scene = {
        "name": "galilean",
        "domain": {"lengths": [BOX] * 3, "cells": [CELLS] * 3,
                   "boundaries": {"z": {"kind": "wall", "low": {"velocity": [U, 0, 0]},
                                        "high": {"velocity": [U, 0, 0]}}}},
        "fluid": {"density": "0.996 g/cm^3", "viscosity": "8.5 mPa s"},
        "initial": {"kind": "couette"},
        "particles": {"groups": [{"kind": "list", "items": [
            {"position": [1.5e-6, 1.5e-6, 0.5e-6 + gap_h * h], "radius": "0.5 um",
             "density": "2.5 g/cm^3", "velocity": [U, 0, 0]}]}]},
        "forcing": {"kind": "direct_forcing"},
        "time": {"steps": 60, "dt": "auto", "cfl": 0.9, "viscous": "explicit"},
    }
    sim = Simulation(load_scene(scene, list(sets)), 2)
    sim.run()
    return sim


@pytest.mark.parametrize("gap_h, sets, tol", [
    (0.3, [], 1e-6), (0.0, [], 1e-6), (0.3, ["forcing.solver=passes"], 1e-6),
    (0.3, ["forcing.wall_nodes=wall_velocity"], 1e-6),
    (0.3, ["time.viscous=crank_nicolson", "time.scheme=euler",
           "forcing.viscous_tolerance=1e-8"], 1e-4)])
def test_a_sphere_moving_with_the_walls_and_the_fluid_disturbs_nothing(gap_h, sets, tol):
    """The uniform flow stays uniform and the sphere keeps U, with its surface 0.3 h from the
    wall or touching it: to 1e-6 of U with the solved marker system, with multi-direct
    passes and with the nodes beyond the wall reading its velocity (measured 1e-8); inside the implicit solve at the advective CFL (about 5 x 10^4 x
    the explicit viscous limit) to 1e-4, where that solve stalls (measured 3.7e-6 with 50
    iterations, 3.4e-6 with 300)."""
    sim = _moving_with_the_walls(gap_h, sets)
    g = sim.grid
    u, w = (g.interior(sim.fluid.velocity[c]) for c in (0, 2))
    assert float(np.max(np.abs(u - U))) < tol * U
    assert float(np.max(np.abs(w))) < tol * U
    assert np.allclose(sim.particles.velocity[0], [U, 0, 0], rtol=0, atol=tol * U)
