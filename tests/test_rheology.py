"""The shear_rheology reference: relative viscosity mu_r = <tau_w> / (mu gamma_dot) from the wall
stresses of a sheared box (seed ch. 6, eq. 96), windowed, against Krieger & Dougherty (1959)."""

from __future__ import annotations

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.diagnostics.particle_references import krieger_dougherty
from ibmflow.registry import REGISTRIES
from ibmflow.simulation import Simulation


def _couette(extra=(), particles=None, initial="couette", cells=(4, 4, 16), steps=20):
    data = {"name": "c", "domain": {"lengths": [1.0, 1.0, 1.0], "cells": list(cells),
            "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-0.5, 0, 0]},
                                 "high": {"velocity": [0.5, 0, 0]}}}},
            "fluid": {"density": 1.0, "viscosity": 1.0}, "initial": {"kind": initial},
            "time": {"steps": steps}, "reference": {"kind": "shear_rheology"}}
    if particles:
        data["particles"] = particles
    return load_scene(data, list(extra))


def test_plane_couette_has_relative_viscosity_one():
    """Plane Couette flow from its linear profile is steady and exact on the MAC grid: mu_r = 1 at
    both walls to round-off, no spread, strain = gamma_dot x window."""
    ref = Simulation(_couette(), 1).run()["diagnostics"]["reference"]
    assert ref["shear_rate"] == pytest.approx(1.0)
    assert ref["mu_r"] == pytest.approx(1.0, abs=1e-12)
    assert ref["mu_r_low_wall"] == pytest.approx(1.0, abs=1e-12)
    assert ref["mu_r_high_wall"] == pytest.approx(1.0, abs=1e-12)
    assert ref["mu_r_std"] < 1e-12 and ref["error"] < 1e-12
    assert ref["window"]["strain"] == pytest.approx(ref["window"]["duration"] * 1.0)


def test_couette_start_up_reaches_relative_viscosity_one():
    """Start-up from rest: the wall stress relaxes to mu gamma_dot (Stokes' first problem between
    plates decays as exp(-pi^2 nu t / H^2)); after t = 0.6 H^2/nu mu_r over the last 20 % is 1
    within 1e-3 and the high wall's stress, higher at start, has come down to the low wall's."""
    scene = _couette(["time.steps=null", "time.end=0.6", "averaging.fraction=0.2"], initial="rest")
    ref = Simulation(scene, 1).run()["diagnostics"]["reference"]
    assert ref["mu_r"] == pytest.approx(1.0, abs=1e-3)
    assert ref["mu_r_low_wall"] == pytest.approx(ref["mu_r_high_wall"], abs=1e-3)


def test_krieger_dougherty_values():
    """Krieger & Dougherty (1959) with phi_max 0.63 and [eta] 2.5: 1 at phi = 0, the Einstein slope
    2.5 at small phi, and 1.3747 at the seed's phi = 0.121."""
    assert krieger_dougherty(0.0) == 1.0
    assert (krieger_dougherty(1e-6) - 1.0) / 1e-6 == pytest.approx(2.5, rel=1e-5)
    assert krieger_dougherty(0.121) == pytest.approx((1 - 0.121 / 0.63) ** (-1.575), rel=1e-12)


@pytest.mark.parametrize("kind", sorted(REGISTRIES["forcing"].names()))
def test_suspension_stress_balance_and_solid_fraction(kind):
    """Two fixed spheres in the sheared box raise the wall stress above mu gamma_dot, and at steady
    state the stress is the same on both walls (the box's x-momentum balance), within 1 %; phi is
    the sum of the sphere volumes over the box."""
    items = [{"position": [0.5, 0.5, 0.35], "radius": 0.2, "density": 2.0, "constraint": "fixed"},
             {"position": [0.0, 0.0, 0.65], "radius": 0.2, "density": 2.0, "constraint": "fixed"}]
    scene = _couette(["time.steps=null", "time.end=0.5", "averaging.fraction=0.2",
                      f"forcing.kind={kind}"],
                     particles={"groups": [{"kind": "list", "items": items}]},
                     cells=(16, 16, 16))
    ref = Simulation(scene, 2).run()["diagnostics"]["reference"]
    assert ref["phi"] == pytest.approx(2 * 4 / 3 * np.pi * 0.2**3)
    assert ref["mu_r"] > 1.05
    assert ref["mu_r_low_wall"] == pytest.approx(ref["mu_r_high_wall"], rel=0.01)


def test_rheology_needs_sliding_walls():
    with pytest.raises(ConfigError, match="sliding"):
        load_scene({"name": "c", "domain": {"lengths": [1, 1, 1], "cells": [4, 4, 8],
                    "boundaries": {"z": "wall"}}, "fluid": {"density": 1, "viscosity": 1},
                    "time": {"steps": 2}, "reference": {"kind": "shear_rheology"}})


def test_an_aggregate_is_also_compared_as_one_solid_sphere(tmp_path):
    """With an aggregate group the reference adds Krieger–Dougherty at phi_envelope, the
    aggregate counted as one solid sphere of its outer diameter (the seed, ch. 6: at 10 1/s both
    aggregates give that value); a list of spheres beside it counts as itself. A scene without
    aggregates has no such entry."""
    import h5py

    idx = np.array(list(np.ndindex(5, 5, 5)), float)
    packing = tmp_path / "pk.h5"
    with h5py.File(packing, "w") as f:
        f.create_dataset("position", data=(idx + 0.5) * 0.11)
        f.create_dataset("radius", data=0.05)
    lone = {"position": [0.1, 0.1, 0.5], "radius": 0.05, "density": 2.0, "constraint": "fixed"}
    groups = [{"kind": "aggregate", "packing": str(packing), "outer_diameter": 0.45,
               "density": 2.0, "constraint": "fixed"}, {"kind": "list", "items": [lone]}]
    sets = ["time.steps=1", "forcing.kind=volume_fraction"]
    ref = Simulation(_couette(sets, {"groups": groups}, cells=(8, 8, 8)),
                     1).run()["diagnostics"]["reference"]
    spheres = ref["phi"] / (4 / 3 * np.pi * 0.05**3)  # box volume 1
    assert spheres == pytest.approx(round(spheres)) and round(spheres) > 20
    envelope = np.pi / 6 * 0.45**3 + 4 / 3 * np.pi * 0.05**3
    assert ref["phi_envelope"] == pytest.approx(envelope, rel=1e-12)
    assert ref["mu_r_krieger_dougherty_envelope"] == pytest.approx(krieger_dougherty(envelope))
    plain = Simulation(_couette(sets, {"groups": groups[1:]}, cells=(8, 8, 8)),
                       1).run()["diagnostics"]["reference"]
    assert "phi_envelope" not in plain
