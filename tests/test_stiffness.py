"""Stiff viscous limit: Crank–Nicolson with dt: auto runs 100x above the explicit limit."""

import pytest

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.simulation import Simulation


def test_crank_nicolson_runs_far_above_explicit_limit(example):
    # 1 cm/s in a 10 um water duct: cell Reynolds number ~ 3e-3, so the advective dt at CFL 0.5 is
    # over 100 times the explicit viscous limit
    scene = load_scene(example("square_duct.yaml"), [
        "time.viscous=crank_nicolson", "driving.value=0.01", "output.progress.every=0"])
    sim = Simulation(scene)
    assert sim.choose_dt() / sim.viscous_limit >= 100
    summary = sim.run()
    assert summary["stop_reason"] == "steady"
    assert sim.dt / sim.viscous_limit >= 100
    ref = summary["diagnostics"]["reference"]
    # same accuracy as the explicit run: within 0.5 % of White's series at 32 cells
    assert ref["umax_over_ubulk_error"] < 5e-3 and ref["f_re_error"] < 5e-3


def test_explicit_dt_above_limit_refused(example):
    with pytest.raises(ConfigError) as info:
        load_scene(example("square_duct.yaml"), ["time.dt=1e-6"])
    (loc, msg), = info.value.errors
    assert loc == "time.dt"
    assert "stability limit" in msg and "crank_nicolson" in msg
    # the message states the limit in seconds
    sim_limit = float(msg.split("limit ")[1].split(" s")[0])
    assert 0 < sim_limit < 1e-6
