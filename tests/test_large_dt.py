"""Implicit viscous steps past the explicit limit with particles: direct forcing's marker system
solved inside the implicit viscous solve, with the particles' motion in it, keeps a fixed
sphere's drag (Zick & Homsy 1982, simple cubic array, phi = 0.064) at its explicit-dt value; a
free sphere stepped at many relaxation times turns with the flow; a sheared suspension keeps its
viscosity; schemes that cannot are refused, naming why."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.fluid.timestepper import viscous_dt_limit
from ibmflow.simulation import Simulation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
ZH = ["domain.cells=[16,16,16]", "time.end=1.0", "time.steady_tolerance=null"]


def _drag(sets):
    sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ZH + sets), 2)
    summary = sim.run()
    return summary["diagnostics"]["reference"]["K"], summary, sim


def test_fixed_sphere_drag_at_10_and_100_times_the_explicit_viscous_limit():
    """K (the drag normalised by Stokes' law) with Crank–Nicolson at dt = 10 and 100 x 0.9 of the
    explicit viscous limit is within 1 % of the explicit-dt answer (issue acceptance, 8 cells per
    diameter; the marker system coupled through (1 - cn L)^-1, the old pressure gradient inside
    the implicit solve). Before, the forcing acted after the implicit solve and the drag fell many
    times too low past the limit."""
    k_explicit, _, sim = _drag([])
    limit = viscous_dt_limit(sim.grid, sim.scene.fluid.nu)
    for mode, factor, scheme in (("crank_nicolson", 10, "rk3"), ("crank_nicolson", 100, "rk3"),
                                 ("backward_euler", 100, "rk3"), ("crank_nicolson", 100, "euler")):
        k, summary, _ = _drag([f"time.viscous={mode}", f"time.dt={factor * 0.9 * limit}",
                               f"time.scheme={scheme}"])
        assert k == pytest.approx(k_explicit, rel=0.01), (mode, factor, k, k_explicit)
        assert summary["steps"] < 1500 / factor  # the large step is taken


def test_dt_auto_steps_past_the_viscous_limit_and_says_what_set_it():
    """dt: auto past the explicit limit: the advective CFL number (no bound in multiples of the
    explicit limit: mu_r within 0.3 % up to CFL 0.9, docs/forcing.md), and the summary says
    which limit set it; one IMEX Euler stage (time.scheme: euler) at a cell Reynolds number
    u h / nu of 600 is held to its advection bound 2 nu / |u|^2 instead."""
    for speed, factor in ((1.0, 10), (1e-4, 1e5)):
        sets = ["time.viscous=crank_nicolson", "time.end=1e6", f"driving.value={speed}"]
        sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ZH[:1] + sets), 1)
        limit = viscous_dt_limit(sim.grid, sim.scene.fluid.nu)
        dt = sim.choose_dt()
        assert sim.dt_limit == "advective CFL"
        assert factor * limit < dt
    euler = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ZH[:1] + [
        "time.viscous=crank_nicolson", "time.scheme=euler", "time.end=1e6", "driving.value=1.0",
        "fluid.viscosity=1e-4"]), 1)
    dt = euler.choose_dt()
    assert euler.dt_limit == "forward-Euler advection bound"
    # cfl x 2 nu / |u|^2, the driving's velocity scale 2.5 u_bulk bounding each component
    assert dt == pytest.approx(0.9 * 2 * 1e-4 / (3 * 2.5**2), rel=1e-12)
    held = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", ZH[:1] + [
        "time.viscous=explicit", "time.end=100"]), 1)
    held.choose_dt()
    assert held.dt_limit == "explicit viscous limit"


@pytest.mark.parametrize("sets, says", [
    (["forcing.kind=volume_fraction"], "volume_fraction forces the fluid outside the implicit"),
    (["forcing.kind=ghost_cell"], "ghost_cell forces the fluid outside the implicit"),
    (["forcing.solver=passes"], "use solver: cg"),
])
def test_what_cannot_take_a_large_dt_is_refused_naming_why(sets, says):
    sets = ZH[:1] + ["time.viscous=crank_nicolson", "time.dt=0.01"] + sets
    with pytest.raises(ConfigError) as exc:
        load_scene(EXAMPLES / "zick_homsy.yaml", sets)
    msg = dict(exc.value.errors)["time.dt"]
    assert "exceeds" in msg and "explicit viscous limit" in msg and says in msg, msg


CONTACT = "interactions=[{kind: spring_dashpot, normal_stiffness: 1000, restitution: 0.9, friction: 0.3}]"


@pytest.mark.parametrize("ratio, dem", [(10, False), (100, False), (1000, False), (100, True)])
def test_free_sphere_in_couette_flow_at_many_relaxation_times(ratio, dem):
    """A free sphere (density ratio 1.5, d = 0.5) at the centre of plane Couette flow (gap 3,
    walls at -+0.075, nu = 100, 16 x 16 x 24 cells) with Crank–Nicolson at dt = 10, 100 and 1000
    relaxation times tau_p = rho_p d^2 / (18 mu), 64 to 6400 x the explicit viscous limit: it
    turns at omega = gamma/2 within 2 % (Stokes; the explicit-dt run at this resolution gives
    0.9866 of it) and does not drift (below 1 % of the wall speed; issue acceptance). Without the
    implicit drag the update overshoots by dt/tau_p and diverges. With a contact model the DEM
    moves the sphere, its sub-steps taking the drag linearised about the step's start: the
    same answer at 100 tau_p."""
    import numpy as np

    base = ["domain.cells=[16,16,24]", "fluid.viscosity=100", "time.steady_tolerance=null",
            "reference=null", "time.viscous=crank_nicolson"]
    tau = 1.5 * 0.5**2 / (18 * 100.0)
    dt = ratio * tau
    sim = Simulation(load_scene(EXAMPLES / "couette_sphere.yaml",
                                base + [f"time.dt={dt}", f"time.end={60 * dt}"]
                                + ([CONTACT] if dem else [])), 1)
    assert (sim.dem is not None) == dem
    w = sim.run()["diagnostics"]["particles"]["windowed"]["particle0"]
    shear = 0.15 / 3.0
    assert w["angular_velocity"]["mean"][1] == pytest.approx(shear / 2, rel=0.02)
    assert np.linalg.norm(w["velocity"]["mean"]) < 0.01 * 0.075


def _suspension(mode, factor, end, count=6, box=3e-6, cells=15, threads=1, run=True,
                scheme="rk3", rate=2500.0):
    """The seed's glass spheres (d = 1 um, 2.5 g/cm^3, ch. 6) at random (seed 0), at least
    0.6 h from the walls, in water-glycerol (0.996 g/cm^3, 8.5 mPa s) sheared at ``rate``,
    spring-dashpot and van der Waals as in the seed, 5 cells per diameter."""
    u = rate * box / 2
    gap = 0.6 * box / cells
    scene = {
        "name": "suspension",
        "domain": {"lengths": [box] * 3, "cells": [cells] * 3,
                   "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-u, 0, 0]},
                                        "high": {"velocity": [u, 0, 0]}}}},
        "fluid": {"density": "0.996 g/cm^3", "viscosity": "8.5 mPa s"},
        "initial": {"kind": "couette"},
        "particles": {"groups": [{"kind": "random", "count": count, "radius": "0.5 um",
                                  "density": "2.5 g/cm^3", "seed": 0,
                                  "region": {"lower": [0, 0, gap],
                                             "upper": [box, box, box - gap]}}]},
        "forcing": {"kind": "direct_forcing", "solver": "cg"},
        "interactions": [
            {"kind": "spring_dashpot", "normal_stiffness": "1 N/m", "restitution": 0.9,
             "friction": 0.3},
            {"kind": "van_der_waals", "hamaker": 1.0e-22, "cutoff": "0.4 nm",
             "outer_range": "20 nm"}],
        "time": {"end": end, "dt": "auto", "cfl": 0.9, "viscous": "explicit"},
        "dem": {"max_substeps": 10**6},
        "averaging": {"start": end / 2},
        "reference": {"kind": "shear_rheology"},
    }
    sim = Simulation(load_scene(scene), threads)
    if mode != "explicit":
        scene["time"].update(viscous=mode, dt=factor * 0.9 * sim.viscous_limit, scheme=scheme)
        sim = Simulation(load_scene(scene), threads)
    if not run:
        return None, sim
    ref = sim.run()["diagnostics"]["reference"]
    return ref, sim


@pytest.fixture(scope="module")
def explicit_suspension():
    return _suspension("explicit", 1, 1e-6)[0]


@pytest.mark.parametrize("factor", [10, 100])
def test_sheared_suspension_past_the_viscous_limit_keeps_its_viscosity(factor,
                                                                     explicit_suspension):
    """Six free spheres with contacts and adhesion in the 3 um sheared box (phi = 0.116): mu_r
    over t = 0.5-1 us with Crank–Nicolson at 10 and 100 x 0.9 of the explicit viscous limit is
    within 0.5 % of the explicit-dt run's (measured -0.06 % at 9 and 90 x) and steady (spread
    below 0.5 % of the mean). With the particles' motion outside the marker system (Stokes drag
    linearised) it oscillated at 9 x, spread 2.4 %, and the 50-sphere suspension blew up near a
    wall; with the constraint met before the projection, mu_r at 90 x was still 6 % low after
    50 steps."""
    ref, sim = _suspension("crank_nicolson", factor, 1e-6)
    assert sim.step_count < 1300 / factor
    assert ref["mu_r"] == pytest.approx(explicit_suspension["mu_r"], rel=0.005)
    assert ref["mu_r_std"] < 0.005 * ref["mu_r"]


@pytest.mark.parametrize("rate, factors, tols", [
    (2500.0, (3e3, 1e4, 3e4), (0.005, 0.01)),
    pytest.param(100.0, (3e3, 3e5), (0.005,), marks=pytest.mark.slow)])
def test_steps_up_to_the_advective_cfl_keep_the_viscosity_over_a_strain_window(rate, factors,
                                                                              tols):
    """The 6-sphere suspension sheared to a strain of 1, mu_r over strains 0.5-1: one IMEX Euler
    stage per step (time.scheme: euler, Crank–Nicolson) at 10^4 x 0.9 of the explicit viscous
    limit (2500 1/s, 45 steps) gives the 3000 x answer within 0.5 % (measured +0.03 %), at
    3 x 10^4 x (CFL 0.5, 15 steps) within 1 % (measured -0.52 %; +0.27 % while direct forcing
    cut its kernels at the walls, which held the spheres near them back), at 3 x 10^5 x
    (100 1/s, CFL 0.35, 38 steps) within 0.5 %. Six spheres are no ensemble: their paths part
    with dt, and over a window of strain 1-2 the 3 x 10^4 x value is 2 % off. Large steps
    skip the start-up (the box's viscous time is about 1 us), so the window starts well after
    it."""
    end = 4e-4 * 2500.0 / rate
    mu = []
    for factor in factors:
        ref, sim = _suspension("crank_nicolson", factor, end, scheme="euler", rate=rate,
                               threads=2)
        assert sim.step_count < 1.1 * end / (factor * 0.9 * sim.viscous_limit) + 2
        mu.append(ref["mu_r"])
    for m, tol in zip(mu[1:], tols):
        assert m == pytest.approx(mu[0], rel=tol), mu


def test_the_one_stage_step_refuses_what_it_cannot_take():
    """time.scheme: euler needs an implicit viscous term, and a forcing inside the implicit
    solve; otherwise the scene is refused, naming the field and why."""
    for sets, says in ((["time.scheme=euler"], "stable only with the viscous term implicit"),
                       (["time.scheme=euler", "time.viscous=crank_nicolson",
                         "forcing.kind=volume_fraction"], "forces the fluid outside")):
        with pytest.raises(ConfigError) as exc:
            load_scene(EXAMPLES / "zick_homsy.yaml", ZH[:1] + sets)
        msg = dict(exc.value.errors)["time.scheme"]
        assert says in msg, msg


def test_the_marker_solve_converges_at_1000_times_the_viscous_limit():
    """The 6-sphere suspension at 1000 x 0.9 of the explicit viscous limit: with the
    least-squares commutator in the preconditioner every step's marker solve meets its
    tolerance (1e-3; measured at most 9.95e-4, 7.0 iterations per stage on average); with each
    particle's marker system alone it stopped at the cap of 50 iterations at residuals up to
    1.05e-2 (49 iterations on average)."""
    _, sim = _suspension("crank_nicolson", 1000, 1e-5, run=False)
    sc = sim.forcing.scheme
    iterations, residuals = [], []
    for _ in range(12):
        sim.step()
        iterations.append(sc.last_iterations)
        residuals.append(sc.step_residual)
    assert max(residuals) <= sc.params.viscous_tolerance, residuals
    assert np.mean(iterations) < 15, iterations


def test_a_marker_solve_that_fails_stops_the_run_naming_it():
    """A marker system left far from its constraint (here one iteration allowed) stops the run at
    once, with the residual, the dt as a multiple of the explicit limit and what to change."""
    from ibmflow.simulation import InstabilityError

    sets = ZH[:1] + ["time.viscous=crank_nicolson", "time.end=100",
                     "forcing.viscous_max_iterations=1", "forcing.viscous_tolerance=1e-6"]
    sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", sets), 1)
    limit = viscous_dt_limit(sim.grid, sim.scene.fluid.nu)
    sim = Simulation(load_scene(EXAMPLES / "zick_homsy.yaml", sets + [f"time.dt={100 * limit}"]), 1)
    with pytest.raises(InstabilityError) as exc:
        sim.run()
    msg = str(exc.value)
    assert exc.value.quantity == "marker solve" and exc.value.step == 1, msg
    assert "relative residual" in msg and "x the explicit viscous limit" in msg, msg


def test_an_impulsive_start_with_one_stage_crank_nicolson_does_not_overshoot():
    """Plane Couette flow from rest, walls started impulsively, one stage per step at 9 x the
    viscous time of the gap (advective CFL 0.6): the first two steps take backward Euler (Rannacher 1984), so the
    flow never exceeds the wall speed (Couette's exact profile is reached at once); plain
    Crank–Nicolson gives 2 u_Couette - u_0 there, nearly twice the wall speed."""
    sets = ["time.viscous=crank_nicolson", "time.scheme=euler", "time.dt=1.5e-4", "time.end=3e-3",
            "time.steady_tolerance=null", "reference=null"]
    peaks = []
    for damp in (True, False):
        sim = Simulation(load_scene(EXAMPLES / "plane_couette.yaml", sets), 1)
        if not damp:
            sim.fluid.damped_steps = 0
        sim.step()
        peaks.append(float(np.max(np.abs(sim.grid.interior(sim.fluid.u)))))
    wall = 3e-3
    assert peaks[0] <= wall * (1 + 1e-6), peaks
    assert peaks[1] > 1.5 * wall, peaks  # what the damping removes


def test_a_sphere_settling_at_many_relaxation_times_reaches_its_terminal_velocity():
    """A heavy sphere (density ratio 1.5, d = 1, Re 0.03) settling in a closed box, stepped at
    100 relaxation times tau_p = rho_p d^2 / (18 mu) with the particle's motion in the marker
    solve: its velocity over the second half equals that at 10 tau_p within 1 % (measured
    0.015 %). The loads' free flight g dt is 100 x the terminal velocity: with the tolerance
    relative to |b| and no rigid start (before) it was 1.9 % slow.""" 
    tau = 1.5 * 1.0 / (18 * 10.0)
    speeds = []
    for ratio in (10, 100):
        dt = ratio * tau
        sim = Simulation(load_scene(EXAMPLES / "settling_sphere.yaml", [
            "domain.cells=[16,16,48]", "fluid.viscosity=10", "time.viscous=crank_nicolson",
            f"time.dt={dt}", f"time.end={2000 * tau}", "averaging.start=null",
            "averaging.fraction=0.5", "reference=null"]), 1)
        w = sim.run()["diagnostics"]["particles"]["windowed"]["particle0"]
        speeds.append(w["velocity"]["mean"][2])
    assert speeds[0] < 0
    assert speeds[1] == pytest.approx(speeds[0], rel=0.01), speeds


def test_the_guard_holds_one_stage_steps_to_their_own_stability_bound():
    """One IMEX Euler stage is stable past the RK3 CFL bound while dt |u|^2 <= 2 nu: plane
    Couette at CFL 2.8 runs; at a viscosity 10^7 times lower the guard stops it, naming the
    bound."""
    from ibmflow.simulation import InstabilityError

    sets = ["time.viscous=crank_nicolson", "time.scheme=euler", "time.dt=7.5e-4",
            "time.end=3e-3", "time.steady_tolerance=null", "reference=null"]
    sim = Simulation(load_scene(EXAMPLES / "plane_couette.yaml", sets), 1)
    sim.run()
    assert sim.last_cfl > 2.5  # past the RK3 bound sqrt(3)
    sim = Simulation(load_scene(EXAMPLES / "plane_couette.yaml", sets + [
        "fluid.viscosity=8.5e-10", "initial={kind: couette}"]), 1)
    with pytest.raises(InstabilityError) as exc:
        sim.run()
    assert "stability bound of forward-Euler advection" in str(exc.value)


def test_the_sheared_suspension_at_the_largest_dt_closes_its_energy_budget():
    """Issue 9's suspension (6 um box, 50 spheres of 1 um at random, phi = 0.12, 5 cells per
    diameter, contacts and van der Waals) at 2.5 x 10^4 x 0.9 of the explicit viscous limit
    (one IMEX Euler stage, Crank–Nicolson; the advective CFL is near 0.9), sheared at 2500 1/s
    to a strain of 1, window 0.5-1: wall work = viscous dissipation + contact dissipation +
    change of kinetic energy within 2 % of the wall work (issue acceptance; measured -0.57 %,
    -0.44 % at 3 x 10^3 x), mu_r from the dissipation within 2 % of the wall stress's, no pair
    overlapping by more than 1 % of the radius, no guard stop."""
    ref, sim = _suspension("crank_nicolson", 2.5e4, 4e-4, count=50, box=6e-6, cells=30,
                           scheme="euler", threads=2)
    assert sim.stop_reason == "end time"
    e = ref["energy"]
    assert abs(e["residual_relative"]) < 0.02, e
    assert e["mu_r_dissipation"] == pytest.approx(ref["mu_r"], rel=0.02)
    assert e["max_overlap_over_radius"] < 0.01


def test_the_scene_speed_scale_covers_every_stage_s_walls_and_the_particles():
    """The floor of the implicit marker solve's reference velocity (``SPEED_FLOOR`` of it): the
    seed's rheology case rests with its walls still, then shears at +-15 mm/s; the scale is
    15 mm/s from the start, so the resting stage's solve is measured against 15 um/s and not
    against a flow that is round-off of the adhesion's free flight."""
    from ibmflow.timestep import scene_speed_scale

    sim = Simulation(load_scene(EXAMPLES / "seed_rheology.yaml",
                                ["domain.cells=[24,24,24]", "particles.groups.0.count=4"]), 1)
    assert np.max(np.abs(sim.grid.wall_velocity)) == 0.0  # the rest stage's walls
    assert sim.forcing.scheme.speed_scale == pytest.approx(15e-3, rel=1e-12)
    for v, w, scale in ((0.0, 0.0, 0.0), (-0.5, 0.0, 0.5), (0.0, 2.0, 1.0)):
        scene = load_scene(EXAMPLES / "settling_sphere.yaml", [  # radius 0.5, walls at rest
            "domain.cells=[8,8,24]", f"particles.groups.0.items.0.velocity=[0,0,{v}]",
            f"particles.groups.0.items.0.angular_velocity=[{w},0,0]"])
        sim = Simulation(scene, 1)
        assert scene_speed_scale(scene, sim.grid, sim.particles) == pytest.approx(scale)


def test_the_resting_seed_suspension_meets_its_marker_solve_at_a_quarter_of_the_cfl():
    """The seed's 400 spheres (8 cells per diameter) resting with adhesion at CFL 0.225: the
    flow at the markers is 1e-3 of the loads' free flight there, and measured against it the
    solve stopped the run at step 2 at relative residual 0.498 (slip 0.06 um/s) before the
    scene's speed floor. Now it goes on, and the rheology reference says that a run ending at
    rest has no shear rate instead of dividing by it."""
    scene = load_scene(EXAMPLES / "seed_rheology.yaml",
                       ["domain.cells=[96,96,96]", "time.cfl=0.225", "time.steps=3"])
    sim = Simulation(scene, 2)
    ref = sim.run()["diagnostics"]["reference"]
    assert sim.step_count == 3 and sim.stop_reason != "unstable"
    from ibmflow.forcing.direct_forcing import MARKER_FAILURE

    assert sim.forcing.scheme.solve_stats[3] < MARKER_FAILURE  # the worst residual
    assert ref["shear_rate"] == 0.0 and "no shear rate" in ref["note"]
