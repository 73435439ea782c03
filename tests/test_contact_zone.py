"""Markers near another particle's surface left out of the implicit marker solve
(``forcing.contact_zone``): which markers, and what it changes for a touching pair in shear."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ibmflow.config.loader import load_scene
from ibmflow.forcing.markers import contact_zone, sphere_markers
from ibmflow.simulation import Simulation
from seed_glass import SEED_CONTACTS, SEED_FLUID

R = 0.5e-6


def test_contact_zone_flags_the_markers_within_its_width_of_another_surface():
    """Three spheres of unit radius in a box periodic along x only: 0 and 1 touch across the
    periodic side x = 0 (gap 0.1), 2 is 0.15 from 1 along z, a fourth is far. Every marker within
    0.25 of another sphere's surface, and only those, is flagged with that sphere, counted
    against a direct evaluation over all pairs with the nearest periodic image."""
    L = np.array([10.0, 10.0, 10.0])
    per = np.array([True, False, False])
    pos = np.array([[0.5, 5.0, 5.0], [8.4, 5.0, 5.0], [8.4, 5.0, 7.15], [4.0, 2.0, 2.0]])
    r = np.ones(4)
    d = sphere_markers(200)
    start = np.arange(5) * len(d)
    mk_dir, mk_r = np.tile(d, (4, 1)), np.full(4 * len(d), 0.96)
    width = 0.25
    zm, zq = contact_zone(pos, r, start, mk_dir, mk_r, L, per, width)
    want = set()
    for p in range(4):
        for q in range(4):
            if p == q:
                continue
            sep = pos[p] - pos[q]
            sep[0] -= L[0] * round(sep[0] / L[0])
            for m in range(start[p], start[p + 1]):
                if np.linalg.norm(sep + mk_r[m] * mk_dir[m]) < r[q] + width:
                    want.add((m, q))
    got = set(zip(zm.tolist(), zq.tolist()))
    assert got == want
    assert {q for _, q in got} == {0, 1, 2} and len(got) > 10
    assert contact_zone(pos, r, start, mk_dir, mk_r, L, per, 0.0)[0].size == 0


def _pair_in_shear(cells: int, zone: float, ms: float):
    """Two glass spheres of 1 um, 1 nm apart along the extensional axis (45 deg in the x-z
    plane) at the centre of a 6 um box of the seed's fluid sheared at 2500 1/s between walls
    normal to z, spring-dashpot and van der Waals, the seed's rheology settings (direct forcing
    in the backward-Euler solve, CFL 0.9, retraction 0.4 h)."""
    off = (2 * R + 1e-9) / 2 / math.sqrt(2)
    item = [{"position": [3e-6 + s * off, 3e-6, 3e-6 + s * off], "radius": R,
             "density": "2.5 g/cm^3"} for s in (-1, 1)]
    d = {"domain": {"lengths": ["6 um"] * 3, "cells": cells,
                    "boundaries": {"z": {"kind": "wall", "low": {"velocity": ["-7.5 mm/s", 0, 0]},
                                         "high": {"velocity": ["7.5 mm/s", 0, 0]}}}},
         "fluid": SEED_FLUID,
         "particles": {"groups": [{"kind": "list", "items": item}]},
         "interactions": SEED_CONTACTS,
         "dem": {"max_substeps": 10**6},
         "forcing": {"kind": "direct_forcing", "solver": "cg", "retraction": 0.4,
                     "viscous_tolerance": 1e-2, "viscous_preconditioner": "reference",
                     "contact_zone": zone},
         "time": {"dt": "auto", "cfl": 0.9, "viscous": "backward_euler", "scheme": "euler",
                  "end": f"{ms} ms"}}
    return Simulation(load_scene(d), 1)


def _gap(sim) -> float:
    p = sim.particles.position
    return float(np.linalg.norm(p[1] - p[0]) - 2 * R)


def test_a_touching_pair_pulled_apart_by_shear_separates_once_its_shared_nodes_are_out():
    """The pair on the extensional axis of a 2500 1/s shear at 5 cells per diameter, over
    0.1 ms. The flow pulls it apart with about 6 pi mu a^2 gamma = 1e-10 N, eight times the
    van der Waals adhesion at contact (A a / (24 h0^2) = 1.3e-11 N), and two spheres in shear
    separate at a rate that falls to zero only at contact (Batchelor & Green 1972, J. Fluid
    Mech. 56, 375: 1 - A(r) ~ 4.08 h / a). With every marker in the solve the kernels of the
    two spheres share grid nodes within 0.8 h of each other, the solve holds them together, and
    the gap stays within 1 nm of contact. With the markers within 1.5 h of the other surface
    left out the pair separates: the gap must exceed 10 nm (it reaches 37 nm at 0.08 ms;
    docs/forcing.md, 'Near contact'), and those markers carry no impulse."""
    held = _pair_in_shear(30, 0.0, 0.1)
    held.run()
    free = _pair_in_shear(30, 1.5, 0.1)
    scheme = free.forcing.scheme
    free.run()
    print("gap held, free (nm):", _gap(held) * 1e9, _gap(free) * 1e9)
    assert _gap(held) < 1e-9
    assert _gap(free) > 10e-9
    zm = scheme.zone[0]
    assert zm.size > 0 and not np.any(scheme._X[0][zm])


@pytest.mark.slow
def test_the_pair_separates_alike_at_5_and_10_cells_per_diameter():
    """The same pair over 0.45 ms (a strain of 1.1). With the near markers left out the gap no
    longer depends on the kernel's width: at 5 and 10 cells per diameter it must agree within
    15 % (measured 214 and 228 nm; docs/forcing.md, 'Near contact'). With every marker in it is
    16 nm at 5 cells and 24 nm at 10 (the 5-cell pair held together until a strain of 1)."""
    gaps = []
    for cells in (30, 60):
        sim = _pair_in_shear(cells, 1.5, 0.45)
        sim.run()
        gaps.append(_gap(sim))
    print("gap at 5, 10 cells per diameter (nm):", [g * 1e9 for g in gaps])
    assert gaps[0] > 100e-9 and abs(gaps[0] / gaps[1] - 1) < 0.15


def test_contact_zone_outside_the_implicit_solve_is_refused_at_its_field():
    """The markers are left out only of the marker system inside the implicit viscous step: an
    explicit step is refused at forcing.contact_zone."""
    from ibmflow.config.loader import ConfigError

    scene = _pair_in_shear(10, 1.5, 0.01).scene
    with pytest.raises(ConfigError) as exc:
        load_scene(scene.model_dump(mode="json"), ["time.viscous=explicit"])
    msgs = dict(exc.value.errors)
    assert "implicit viscous step" in msgs["forcing.contact_zone"], msgs
