"""Ghost cell's pressure correction (Kim & Moin 1985's boundary condition for the intermediate
velocity): the ghost values take the last pressure gradient, so the projection leaves them at
their targets, and answers no longer move with dt (issue 8's criterion: under 1 % at the default
CFL against a quarter of its dt)."""

from __future__ import annotations

from pathlib import Path

import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _zick_homsy_k(correction: str, cfl: float) -> float:
    scene = load_scene(EXAMPLES / "zick_homsy.yaml", [
        "forcing.kind=ghost_cell", f"forcing.pressure_correction={correction}",
        f"time.cfl={cfl}", "domain.cells=[16,16,16]"])
    return Simulation(scene, 2).run()["diagnostics"]["reference"]["K"]


def test_fixed_sphere_drag_no_longer_moves_with_dt():
    """Zick & Homsy (1982) array, phi = 0.064, 8 cells per diameter: K at the default CFL (0.5)
    against CFL 0.125. Without the correction the slip the projection leaves, alpha dt grad(p),
    moves K by 0.5 % (docs/forcing.md); with it the steady state is that of the constraint met
    after the projection, which contains no dt: within 0.1 %, and a quarter of the uncorrected
    difference or less."""
    on = [_zick_homsy_k("auto", c) for c in (0.5, 0.125)]
    off = [_zick_homsy_k("never", c) for c in (0.5, 0.125)]
    err_on, err_off = abs(on[0] / on[1] - 1), abs(off[0] / off[1] - 1)
    assert err_on < 1e-3, (on, off)
    assert err_on < 0.25 * err_off, (on, off)


def _suspension_mu_r(cfl: float) -> float:
    u = 3.75e-3
    scene = load_scene({
        "name": "six_spheres",
        "domain": {"lengths": ["3 um"] * 3, "cells": [18, 18, 18],
                   "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-u, 0, 0]},
                                        "high": {"velocity": [u, 0, 0]}}}},
        "fluid": {"density": "0.996 g/cm^3", "viscosity": "8.5 mPa s"},
        "initial": {"kind": "couette"},
        "particles": {"groups": [{"kind": "random", "count": 6, "radius": "0.5 um",
                                  "density": "2.5 g/cm^3", "seed": 0,
                                  "region": {"lower": ["0 um", "0 um", "0.5 um"],
                                             "upper": ["3 um", "3 um", "2.5 um"]}}]},
        "interactions": [{"kind": "spring_dashpot", "normal_stiffness": "1 N/m",
                          "restitution": 0.9, "friction": 0.3},
                         {"kind": "van_der_waals", "hamaker": 1.0e-22, "cutoff": "0.4 nm",
                          "outer_range": "20 nm"}],
        "forcing": {"kind": "ghost_cell"},
        "time": {"end": "4 us", "dt": "auto", "cfl": cfl},
        "averaging": {"start": "2 us"}, "reference": {"kind": "shear_rheology"}})
    return Simulation(scene, 2).run()["diagnostics"]["reference"]["mu_r"]


@pytest.mark.slow
def test_sheared_suspension_converged_in_dt():
    """Issue 8's suspension case for ghost cell: 3 um box, 6 free glass spheres of 1 um
    (phi = 0.116), walls at +-3.75 mm/s, 6 cells per diameter, window 2-4 us: mu_r at the
    default CFL within 1 % of the run at a quarter of its dt (measured 0.17 %; without the
    correction 1.55 %). About 4 minutes on 2 cores."""
    coarse, fine = _suspension_mu_r(0.5), _suspension_mu_r(0.125)
    assert abs(coarse / fine - 1) < 0.01, (coarse, fine)


def _corrected_per_step(*sets: str) -> list[bool]:
    scene = load_scene(EXAMPLES / "duct_lift.yaml", [
        "forcing.kind=ghost_cell", "domain.cells=[20,20,20]", "time.steps=4", *sets])
    sim = Simulation(scene, 1)
    seen = []
    sim.add_callback(lambda s: seen.append(bool(s.forcing.scheme.corrected[0])))
    sim.run()
    return seen


def test_auto_corrects_only_still_spheres_away_from_the_walls():
    """auto corrects only particles that moved less than 0.01 cells in the last step and lie
    more than 3 cells from a wall: a sphere crossing cells changes its ghost nodes every few
    steps, and with the correction its force spiked 50-fold at each change; near a wall a
    suspension's wall stress swung by up to 27 % (docs/forcing.md). The first step has no
    pressure yet. Duct of 20 cells (h = 0.5 um), sphere of radius 0.625 um."""
    assert _corrected_per_step() == [False] * 4  # moving along the flow
    fixed = "particles.groups.0.items.0.constraint=fixed"
    assert _corrected_per_step(fixed) == [False, True, True, True]  # 3.75 h from the wall
    near = "particles.groups.0.items.0.position=[5e-6,5e-6,8.5e-6]"  # 1.75 h from the wall
    assert _corrected_per_step(fixed, near) == [False] * 4


def test_an_unknown_correction_is_refused_naming_the_field():
    with pytest.raises(ConfigError) as exc:
        load_scene(EXAMPLES / "zick_homsy.yaml", ["forcing.kind=ghost_cell",
                                                   "forcing.pressure_correction=sometimes"])
    text = exc.value.format()
    assert "forcing.pressure_correction" in text and "always" in text
