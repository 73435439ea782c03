"""The bound on DEM sub-steps per fluid step (dem.max_substeps) and the DLVO step estimate.

References: the sub-step count ceil(dt / dt_DEM) with dt_DEM = pi sqrt(m*/k) / steps_per_contact
(the oscillation period of a stiffness k, ``dem/solver.py``), for the lightest pair m* = m/2 and
the largest radius R; the DLVO force F = -A R/(6 h^2) + kappa R Z exp(-kappa h), h -> max(h, h0)
(Israelachvili, seed fig. 1-18, 1-21, eqs. (27), (33)), whose stiffness |dF/dh| is largest at
h0: A R/(3 h0^3) + kappa^2 R Z exp(-kappa h0) (docs/interactions.md).
"""

import copy
import math

import numpy as np
import pytest
import yaml

from ibmflow.cli import main
from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.dem import DemSolver
from ibmflow.dem.limits import SubstepLimitError
from ibmflow.fluid.timestepper import viscous_dt_limit
from ibmflow.grid import Grid
from ibmflow.interactions.dlvo import (DLVO, dlvo_force, double_layer_weight,
                                       interaction_constant, screened_debye_length)
from ibmflow.interactions.spring_dashpot import SpringDashpot
from ibmflow.interactions.van_der_waals import VanDerWaals
from ibmflow.particles import ParticleState
from ibmflow.simulation import Simulation

R, RHO = 0.5e-6, 2500.0
M = 4 / 3 * math.pi * R**3 * RHO
A, H0, PSI0 = 1e-21, 4e-10, 0.05
SPC = 32
Z = interaction_constant(PSI0)  # eq. (33)

DRY = {
    "domain": {"lengths": ["4 um", "4 um", "4 um"], "cells": 2},
    "time": {"steps": 2, "dt": "1 us"},
    "particles": {"groups": [{"kind": "list", "items": [
        {"position": ["1 um", "2 um", "2 um"], "radius": "0.5 um", "density": "2500 kg/m^3"},
        {"position": ["3 um", "2 um", "2 um"], "radius": "0.5 um", "density": "2500 kg/m^3"}]}]},
    "interactions": [
        {"kind": "spring_dashpot", "normal_stiffness": "1 N/m", "restitution": 0.9},
        {"kind": "dlvo", "hamaker": A, "cutoff": H0, "surface_potential": PSI0,
         "debye_length": "0.2 nm", "outer_range": "20 nm"}],
}


def dlvo_stiffness(lam, reff=R):
    kappa = 1.0 / lam
    return A * reff / (3 * H0**3) + kappa**2 * reff * Z * math.exp(-kappa * H0)


def substeps(dt, k, meff=M / 2):
    return math.ceil(dt / (math.pi * math.sqrt(meff / k) / SPC))


def scene(lam=2e-10, **dem):
    d = copy.deepcopy(DRY)
    d["interactions"][1]["debye_length"] = lam
    if dem:
        d["dem"] = dem
    return d


def errors(data):
    with pytest.raises(ConfigError) as exc:
        load_scene(data)
    return exc.value.errors


# --- the DLVO step -------------------------------------------------------------------------------
@pytest.mark.parametrize("lam", [1e-8, 1e-9, 2e-10, 1e-10, 1e-11, 1e-13])
def test_dlvo_stiffness_is_taken_at_the_cutoff(lam):
    p = DLVO.Params(hamaker=A, cutoff=H0, surface_potential=PSI0, debye_length=lam)
    k = dlvo_stiffness(lam)
    # dt = pi sqrt(m*/k) / steps_per_contact with k at h0, 1e-12 relative
    assert DLVO.max_dt(p, M / 2, R, SPC) == pytest.approx(math.pi * math.sqrt(M / 2 / k) / SPC,
                                                          rel=1e-12)
    # k bounds the force's slope on h >= h0 (below h0 the force is flat): central differences
    hs = H0 * np.geomspace(1.0, 1e3, 4000)
    f = np.array([dlvo_force(A, H0, math.inf, 1 / lam, Z, R, h) for h in hs])
    slope = np.abs(np.diff(f) / np.diff(hs))
    assert slope.max() <= k * (1 + 1e-6)


def test_dlvo_step_is_bounded_in_the_debye_length():
    # kappa^2 exp(-kappa h0) peaks at kappa = 2/h0: k <= A R/(3 h0^3) + 4 e^-2 R Z / h0^2
    kmax = A * R / (3 * H0**3) + 4 * math.exp(-2) * R * Z / H0**2
    for lam in np.geomspace(1e-14, 1e-7, 300):
        p = DLVO.Params(hamaker=A, cutoff=H0, surface_potential=PSI0, debye_length=float(lam))
        assert DLVO.max_dt(p, M / 2, R, SPC) >= math.pi * math.sqrt(M / 2 / kmax) / SPC * (1 - 1e-12)


# --- refused at validation -----------------------------------------------------------------------
def test_debye_length_needing_more_than_the_bound_is_refused():
    n = substeps(1e-6, dlvo_stiffness(2e-10))
    assert n > 1000  # 2335 with these figures
    (loc, msg), = errors(scene(2e-10))
    assert loc == "interactions.1.debye_length"
    assert msg.startswith("dlvo: debye_length = 2e-10 m")
    assert f"needs {n} DEM sub-steps" in msg and "dem.max_substeps = 1000" in msg
    assert "time.dt" in msg and "raise dem.max_substeps" in msg


def test_the_advised_debye_lengths_fit():
    (_, msg), = errors(scene(2e-10))
    thick = float(msg.split("use debye_length >= ")[1].split(" m")[0])
    thin = float(msg.split(" or <= ")[1].split(" m")[0])
    load_scene(scene(thick))
    load_scene(scene(thin))
    # a little inside the advised range needs 1001 or more (the advice is 3-digit tight)
    for lam in (thick * 0.99, thin * 1.01):
        (loc, msg), = errors(scene(lam))
        assert int(msg.split("needs ")[1].split()[0]) > 1000


def test_ionic_strength_is_named_when_given():
    d = scene()
    del d["interactions"][1]["debye_length"]
    d["interactions"][1]["ionic_strength"] = 1.0  # 1/kappa = 0.304 nm (REFERENCES.md)
    (loc, msg), = errors(d)
    assert loc == "interactions.1.ionic_strength" and "use ionic_strength <=" in msg


def test_short_debye_length_is_no_longer_stiff():
    # 1e-13 m: screened by the cutoff; the step is van_der_waals + contact's, well inside 1000
    scene_ = load_scene(scene(1e-13))
    assert scene_.dem.max_substeps == 1000


def test_stiff_contact_names_its_stiffness():
    d = scene(1e-9)
    d["interactions"][0]["normal_stiffness"] = 1000.0
    n = substeps(1e-6, 1000.0)
    errs = dict(errors(d))
    assert f"needs {n} DEM sub-steps" in errs["interactions.0.normal_stiffness"]


def test_auto_dt_uses_its_largest_step():
    d = {"domain": {"lengths": ["16 um"] * 3, "cells": 16},
         "fluid": {"density": 1000.0, "viscosity": 1e-3},
         "time": {"steps": 2, "dt": "auto"}, "forcing": {"kind": "volume_fraction"},
         "particles": {"groups": [{"kind": "list", "items": [
             {"position": ["8 um"] * 3, "radius": "2 um", "density": RHO}]}]},
         "interactions": [DRY["interactions"][1]], "dem": {"max_substeps": 30}}
    # with particles dt: auto is at most cfl x the explicit viscous limit (Simulation.choose_dt)
    dt = 0.5 * viscous_dt_limit(Grid((16,) * 3, (16e-6,) * 3, (True,) * 3), 1e-6)
    m = 4 / 3 * math.pi * (2e-6) ** 3 * RHO  # one sphere: m* = m
    n = substeps(dt, dlvo_stiffness(2e-10, 2e-6), m)
    assert n > 30
    (loc, msg), = errors(d)
    assert loc == "interactions.0.debye_length"
    assert f"needs {n} DEM sub-steps per fluid step" in msg and "dt: auto" in msg
    d["time"]["dt_max"] = dt * 30 / n  # a bound of the auto step that fits
    load_scene(d)


def test_validate_and_run_exit_2(tmp_path, capsys):
    path = tmp_path / "stiff.yaml"
    path.write_text(yaml.safe_dump(scene(2e-10)))
    assert main(["validate", str(path)]) == 2
    assert "interactions.1.debye_length" in capsys.readouterr().err
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    assert "interactions.1.debye_length" in capsys.readouterr().err


# --- just inside the bound runs ------------------------------------------------------------------
def test_just_inside_the_bound_runs():
    n = substeps(1e-6, dlvo_stiffness(2e-10))
    with pytest.raises(ConfigError):
        load_scene(scene(2e-10, max_substeps=n - 1))
    sim = Simulation(load_scene(scene(2e-10, max_substeps=n)))
    sim.run()
    assert sim.step_count == 2 and sim.dem.substeps == n


# --- the DEM solver and the dry path -------------------------------------------------------------
def pair(gap=25e-9, v=0.2):
    x1 = 2e-6 - R - gap / 2
    return ParticleState(np.array([[x1, 2e-6, 2e-6], [4e-6 - x1, 2e-6, 2e-6]]),
                         np.array([[v / 2, 0, 0], [-v / 2, 0, 0]]), np.zeros((2, 3)), [R, R],
                         [RHO, RHO], [0, 0])


CONTACT = SpringDashpot.Params(normal_stiffness=1.0, restitution=0.9)


def test_solver_refuses_an_advance_beyond_its_bound():
    s = pair()
    dem = DemSolver(s, [CONTACT], [4e-6] * 3, [True] * 3, max_substeps=10)
    n = substeps(1e-7, 1.0)
    x0 = s.position.copy()
    with pytest.raises(SubstepLimitError, match=f"interactions.0.normal_stiffness: .*needs {n} "):
        dem.advance(1e-7)
    assert np.array_equal(s.position, x0) and dem.time == 0.0  # nothing stepped
    dem.advance(1e-7 * 10 / n)
    assert dem.substeps == 10


def test_screened_double_layer_is_van_der_waals():
    # 1/kappa = 1e-12 m: the double layer is exp(-391) of the van der Waals force at h >= h0
    # (docs/interactions.md), so a head-on collision is van_der_waals + contact to the last bit
    vdw = VanDerWaals.Params(hamaker=A, cutoff=H0, outer_range=20e-9)
    dl = DLVO.Params(hamaker=A, cutoff=H0, outer_range=20e-9, surface_potential=PSI0,
                     debye_length=1e-12)
    assert double_layer_weight(dl) < 1e-150 and screened_debye_length(dl) > 1e-11
    out = []
    for model in (vdw, dl):
        s = pair()
        dem = DemSolver(s, [CONTACT, model], [4e-6] * 3, [True] * 3)
        dem.advance(2.5e-7)
        out.append((s.position.copy(), s.velocity.copy(), dem.substeps))
    assert out[0][2] == out[1][2]
    assert np.array_equal(out[0][0], out[1][0]) and np.array_equal(out[0][1], out[1][1])
    assert out[0][1][0, 0] < 0  # rebounded


def test_past_the_viscous_limit_the_bound_is_the_advective_step():
    """Direct forcing inside a backward-Euler solve steps at the advective CFL, far past the
    explicit viscous limit: the sub-step bound is checked at load against cfl x sqrt(3) /
    sum(U / h) with U the sliding walls' speed (``TimeStepControl._auto``), not against the
    viscous limit (which once let a 10 1/s shear pass the load and stop after its rest stage)."""
    u, box, n = 60e-6, 4e-6, 16
    d = {"domain": {"lengths": [box] * 3, "cells": n,
                    "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-u, 0, 0]},
                                         "high": {"velocity": [u, 0, 0]}}}},
         "fluid": {"density": "1000 kg/m^3", "viscosity": "8.5 mPa s"},
         "particles": {"groups": [{"kind": "list", "items": [
             {"position": ["2 um", "2 um", "2 um"], "radius": "0.5 um",
              "density": "2500 kg/m^3"}]}]},
         "forcing": {"kind": "direct_forcing", "solver": "cg"},
         "interactions": [DRY["interactions"][0]],
         "time": {"steps": 2, "dt": "auto", "cfl": 0.9, "viscous": "backward_euler",
                  "scheme": "euler"}}
    dt = 0.9 * math.sqrt(3) / (3 * u / (box / n))  # RK3's imaginary-axis bound sqrt(3)
    assert dt > 1e4 * viscous_dt_limit(Grid((n,) * 3, (box,) * 3, (True, True, False)), 8.5e-6)
    need = substeps(dt, 1.0, M)  # a sphere on a wall: m* = m
    d["dem"] = {"max_substeps": need - 1}
    with pytest.raises(ConfigError, match=f"needs {need} DEM sub-steps .* advective limit"):
        load_scene(d)
    d["dem"] = {"max_substeps": need}
    load_scene(d)
