"""Protocols: a scene run in stages (rest, then shear), each with its own walls and gravity and
its own end (a duration, a step count, or a criterion), the state carried through, checkpoints
across stages, the windowed means over the last stage."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.simulation import Simulation

COUETTE = {
    "name": "couette_stages",
    "domain": {"lengths": [1.0, 1.0, 1.0], "cells": [4, 4, 16],
               "boundaries": {"z": {"kind": "wall", "low": {"velocity": [-0.5, 0, 0]},
                                    "high": {"velocity": [0.5, 0, 0]}}}},
    "fluid": {"density": 1.0, "viscosity": 1.0},
    "time": {"dt": "auto", "cfl": 0.9},
    "stages": [{"name": "rest", "duration": 0.3, "walls": {"z": {"low": {"velocity": [0, 0, 0]},
                                                                  "high": {"velocity": [0, 0, 0]}}}},
               {"name": "shear", "duration": 1.0}],
    "reference": {"kind": "plane_couette"},
}


def test_rest_then_shear_each_stage_on_its_own_walls():
    """Stage 1 holds the walls still: the fluid stays at rest (exactly); stage 2 slides them at
    -+0.5 and the flow reaches plane Couette: the start-up from rest is odd about the mid-plane,
    its slowest mode decays as exp(-4 pi^2 nu t / H^2), 1e-17 after t = 1 (error below 1e-10
    asserted). Each stage ends on its time."""
    sim = Simulation(load_scene(COUETTE), 1)
    seen = []
    sim.add_callback(lambda s: seen.append((s.stages.stage.name, float(np.max(np.abs(s.fluid.u))))))
    summary = sim.run()
    rest = [u for name, u in seen if name == "rest"]
    assert rest and max(rest[:-1]) == 0.0
    st = summary["diagnostics"]["stages"]
    assert [s["name"] for s in st] == ["rest", "shear"]
    assert st[0]["end"] == pytest.approx(0.3, rel=1e-12) and st[0]["ended_by"] == "duration"
    assert st[1]["end"] == pytest.approx(1.3, rel=1e-12)
    assert summary["stop_reason"] == "stages"
    assert summary["diagnostics"]["reference"]["error"] < 1e-10


def test_until_a_criterion_bounded_by_a_duration():
    """A sphere dropped onto the bottom wall (no fluid, spring-dashpot) settles: the stage ends
    at the first step after until.after where its speed is below 1e-4 m/s, before its bound; at
    the step before, it was still above. A second stage then pulls it sideways (gravity along x)."""
    scene = {
        "name": "drop",
        "domain": {"lengths": [4e-6, 4e-6, 4e-6], "cells": [2, 2, 2],
                   "boundaries": {"z": "wall"}},
        "time": {"dt": "0.05 us"},
        "gravity": [0, 0, -9.81e3],
        "particles": {"groups": [{"kind": "list", "items": [
            {"position": [2e-6, 2e-6, 1.0e-6], "radius": 0.5e-6, "density": 2500}]}]},
        "interactions": [{"kind": "spring_dashpot", "normal_stiffness": 1.0, "restitution": 0.3,
                          "friction": 0.3}],
        "stages": [{"name": "settle", "duration": "100 us",
                    "until": {"quantity": "max_particle_speed", "below": 1e-4, "after": "1 us"}},
                   {"name": "pull", "steps": 10, "gravity": [9.81e3, 0, -9.81e3]}],
    }
    sim = Simulation(load_scene(scene), 1)
    speeds = []
    sim.add_callback(lambda s: speeds.append((s.stages.index, s.time,
                                              float(np.linalg.norm(s.particles.velocity[0])))))
    summary = sim.run()
    st = summary["diagnostics"]["stages"]
    assert st[0]["ended_by"] == "until" and 1e-6 <= st[0]["end"] < 100e-6
    settle = [(t, v) for i, t, v in speeds if t <= st[0]["end"] * (1 + 1e-12)]
    assert settle[-1][1] < 1e-4 and settle[-2][1] >= 1e-4
    assert st[1]["steps"] == 10 and st[1]["ended_by"] == "steps"
    assert sim.particles.velocity[0, 0] > 0  # the second stage's gravity acted


def test_restart_across_stages_is_bitwise():
    """A checkpoint taken in the first stage and one in the second resume to the same state as
    the run without a stop (every array equal)."""
    whole = Simulation(load_scene(COUETTE), 1)
    whole.run()
    for stop in (5, 40):
        first = Simulation(load_scene(COUETTE), 1)
        for _ in range(stop):
            first.step()
        state = first.state_dict()
        again = Simulation(load_scene(COUETTE), 1)
        again.load_state_dict(state)
        assert again.stages.index == first.stages.index
        assert np.array_equal(again.grid.wall_velocity, first.grid.wall_velocity)
        again.run()
        assert again.step_count == whole.step_count
        for a, b in zip(again.fluid.velocity, whole.fluid.velocity):
            assert np.array_equal(a, b)


def test_windowed_means_cover_the_last_stage():
    """averaging.fraction applies to the last stage: with fraction 1 the window starts where it
    starts, not at t = 0 (the rest stage would pull the mean wall stress down)."""
    sim = Simulation(load_scene(dict(COUETTE, averaging={"fraction": 1.0})), 1)
    sim.run()
    assert sim.averaging.start == pytest.approx(0.3, rel=1e-12)


@pytest.mark.parametrize("stage, where, says", [
    ({"name": "a", "duration": 1.0, "walls": {"x": {"low": {"velocity": [0, 0, 0]}}}},
     "stages.0.walls.x", "periodic"),
    ({"name": "a", "duration": 1.0, "walls": {"z": {"low": {"velocity": [0, 0, 1.0]}}}},
     "stages.0.walls.z.low.velocity", "wall-normal"),
    ({"name": "a", "duration": 1.0, "until": {"quantity": "max_particle_speed", "below": 1.0}},
     "stages.0.until.quantity", "needs particles"),
    ({"name": "a"}, "stages.0", "give duration or steps"),
    ({"name": "a", "duration": 1.0, "until": {"quantity": "max_particle_speed", "below": 1.0,
                                              "after": 2.0}}, "stages.0", "shorter"),
])
def test_bad_stages_are_refused_naming_the_field(stage, where, says):
    with pytest.raises(ConfigError) as exc:
        load_scene(dict(COUETTE, stages=[stage]))
    errors = dict(exc.value.errors)
    assert any(k.startswith(where) and says in v for k, v in errors.items()), errors


def test_a_scene_needs_an_end_or_stages():
    with pytest.raises(ConfigError) as exc:
        load_scene(dict(COUETTE, stages=[]))
    assert any("give end" in v for _, v in exc.value.errors)
    assert math.isfinite(load_scene(COUETTE).stages[0].duration)
