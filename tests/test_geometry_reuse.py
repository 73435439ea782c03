"""The coupling keeps its geometry while no particle has moved past ``forcing.geometry_tolerance``
grid spacings from where it was built (``ibmflow.forcing.stage_geometry.BuiltAt``).

Reference: the same run with tolerance 0 (the geometry built every step). A kept geometry lags
its particle by at most the tolerance, so its error is linear in the tolerance; at the default
1e-3 cells it lies far inside the spread of a windowed mean."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.simulation import Simulation
from test_stage_positions import BOX as SWEPT

# the swept sphere of test_stage_positions, carried slowly and not turning
BOX = SWEPT.replace("velocity: [1.0, 0, 0]", "velocity: [1.0e-4, 0, 0]").replace(
    "angular_velocity: [0, 0, 1.0], ", "")
SETS = ["forcing.kind=volume_fraction", "time.end=null", "time.steps=40"]


def _counted(sim) -> list:
    calls = []
    cp = sim.model.coupling
    build = cp._geometry
    cp._geometry = lambda *a, **k: (calls.append(1), build(*a, **k))[1]
    return calls


@pytest.mark.parametrize("tolerance", [0.0, 1e-3, 2e-3])
def test_the_geometry_is_built_again_once_a_particle_moved_past_the_tolerance(tmp_path, tolerance):
    """A sphere carried at 3.76e-5 cells per step: built every step at tolerance 0, else in the
    first step and then each time it has moved more than the tolerance since the last build."""
    path = tmp_path / "slow.yaml"
    path.write_text(BOX)
    sim = Simulation(load_scene(path, SETS + [f"forcing.geometry_tolerance={tolerance}"]), 1)
    calls = _counted(sim)
    sim.run()
    per_step = 1e-4 * 0.0752 / 0.2
    every = math.floor(tolerance / per_step) + 1 if tolerance else 1
    assert len(calls) == math.ceil(40 / every), (tolerance, len(calls))


def _sheared(kind: str, tolerance: float) -> tuple[float, float, np.ndarray]:
    """50 spheres of 1 um in water between walls at -+7.5 mm/s (6 um box, 5 cells per diameter,
    2500 1/s, explicit diffusion): about 2.5e-4 cells per step, so the default tolerance keeps
    the geometry for about 4 steps."""
    scene = {
        "name": "sheared", "domain": {
            "lengths": ["6 um"] * 3, "cells": [30, 30, 30],
            "boundaries": {"z": {"kind": "wall", "low": {"velocity": ["-7.5 mm/s", 0, 0]},
                                 "high": {"velocity": ["7.5 mm/s", 0, 0]}}}},
        "fluid": {"density": "998 kg/m^3", "viscosity": "1 mPa s"},
        "initial": {"kind": "couette"},
        "particles": {"groups": [{"kind": "random", "count": 50, "radius": "0.5 um",
                                  "density": "1050 kg/m^3", "seed": 3}]},
        "forcing": {"kind": kind, "geometry_tolerance": tolerance},
        "time": {"steps": 150, "dt": "auto", "viscous": "explicit"},
        "averaging": {"fraction": 0.5}, "reference": {"kind": "shear_rheology"}}
    sim = Simulation(load_scene(scene), 2)
    sim.run()
    r = sim.diagnostics()["reference"]
    return r["mu_r"], r["mu_r_std"], sim.particles.velocity.copy()


@pytest.mark.parametrize("kind", ["volume_fraction", "direct_forcing", "ghost_cell"])
def test_a_kept_geometry_changes_a_sheared_suspension_far_less_than_its_spread(kind):
    """Against tolerance 0: at the default 1e-3 the windowed mu_r moves by less than a tenth of
    its spread over the window and the spheres' velocities by less than 1e-3 of the wall
    speed (measured at 300 steps: mu_r 2e-6 / 1e-5 / 6e-5 relative with volume fraction /
    direct forcing / ghost cell, spreads about 1 %); at 1e-2 the velocities move more than at
    1e-3 (the error grows with the tolerance: the test sees it)."""
    mu0, _, v0 = _sheared(kind, 0.0)
    mu1, std1, v1 = _sheared(kind, 1e-3)
    _, _, v2 = _sheared(kind, 1e-2)
    assert abs(mu1 - mu0) < 0.1 * std1, (mu0, mu1, std1)
    d1, d2 = (float(np.abs(v - v0).max()) for v in (v1, v2))
    assert d1 < 1e-3 * 7.5e-3, d1
    assert d2 > d1 > 0.0, (d1, d2)


def test_a_wrap_across_a_periodic_side_builds_the_geometry_again(tmp_path):
    """Started 2e-5 short of the periodic side x = 4, the slow sphere wraps in its third step:
    the boxes' origins are not wrapped, so the geometry is built again there (without, every
    moment arm would be off by the box length), and kept before and after."""
    path = tmp_path / "slow.yaml"
    path.write_text(BOX.replace("position: [2.0, 2.0, 2.0]", "position: [3.99998, 2.0, 2.0]"))
    sim = Simulation(load_scene(path, SETS + ["forcing.geometry_tolerance=0.002"]), 1)
    calls = _counted(sim)
    sim.run()
    assert sim.particles.position[0, 0] < 1.0  # it wrapped
    assert len(calls) == 2, len(calls)


def test_a_fixed_sphere_by_a_wall_takes_the_wall_speed_a_stage_sets():
    """Direct forcing's kernel nodes beyond a wall read the wall's velocity (AFF); a fixed
    sphere's geometry is built once, so AFF must follow the walls when a stage changes them:
    at rest it is zero, in the shear stage it is the image factor times the new wall speed."""
    scene = {
        "name": "wall_sphere",
        "domain": {"lengths": [1.0, 1.0, 1.0], "cells": [8, 8, 16],
                   "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-0.5, 0, 0]},
                                        "high": {"velocity": [0.5, 0, 0]}}}},
        "fluid": {"density": 1.0, "viscosity": 1.0},
        "particles": {"groups": [{"kind": "list", "items": [
            {"position": [0.5, 0.5, 0.17], "radius": 0.15, "density": 2.0,
             "constraint": "fixed"}]}]},
        "forcing": {"kind": "direct_forcing"},
        "time": {"dt": "auto", "cfl": 0.9, "viscous": "explicit"},
        "stages": [{"name": "rest", "duration": 0.01,
                    "walls": {"z": {"low": {"velocity": [0, 0, 0]},
                                    "high": {"velocity": [0, 0, 0]}}}},
                   {"name": "shear", "duration": 0.01}]}
    sim = Simulation(load_scene(scene), 1)
    seen = []
    sch = sim.model.coupling.scheme
    sim.add_callback(lambda s: seen.append((s.stages.stage.name, float(np.abs(sch.AFF).max()))))
    sim.run()
    assert np.any(sch.IMG)  # the kernels reach beyond the wall
    assert max(a for name, a in seen if name == "rest") == 0.0
    want = sch._image_factor() * np.einsum("lcas,asc->lc", sch.IMG, sim.model.grid.wall_velocity)
    assert np.abs(want).max() > 0.0
    np.testing.assert_array_equal(sch.AFF, want)
