"""Guards: a non-finite value, a CFL number above the limit or divergence above the threshold
stops the run in the step it happens, naming the quantity, the cell and its position, and the
step; the last good state is saved as a checkpoint."""

import re

import numpy as np
import pytest
from output_scenes import dry_scene

from ibmflow.config.loader import load_scene
from ibmflow.output.checkpoint import read_checkpoint
from ibmflow.run import run_scene
from ibmflow.simulation import InstabilityError, Simulation

TGV = ["domain.cells=[16,16,2]", "time.steps=6"]


def run_with(monkeypatch, tmp_path, scene, corrupt=None, at_step=3):
    """Run ``scene``; ``corrupt(sim)`` runs inside step ``at_step``, after the fluid step."""
    if corrupt is not None:
        real = Simulation.advance

        def advance(sim, dt):
            real(sim, dt)
            if sim.step_count == at_step - 1:  # the step counter moves on after advance
                corrupt(sim)

        monkeypatch.setattr(Simulation, "advance", advance)
    with pytest.raises(InstabilityError) as info:
        run_scene(scene, threads=1, out_dir=tmp_path)
    return info.value


def assert_last_good(tmp_path, step):
    state, meta = read_checkpoint(tmp_path / "checkpoints" / "last_good.h5")
    assert int(state["step"]) == step and "unstable" in meta["reason"]
    for key, value in state.items():
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            assert np.all(np.isfinite(value)), key
    return state


def test_nan_stops_in_the_step_with_cell_position_and_step(monkeypatch, tmp_path, example):
    scene = load_scene(example("taylor_green.yaml"), TGV)

    def nan(sim):
        sim.fluid.u[4, 5, 1] = np.nan  # interior cell (3, 4, 0): its +x face at x = 4 h

    exc = run_with(monkeypatch, tmp_path, scene, nan)
    msg = str(exc)
    h = 2 * np.pi / 16
    assert exc.quantity == "velocity" and exc.step == 3
    assert "unstable at step 3" in msg and "non-finite velocity" in msg
    assert f"cell (3, 4, 0), x = ({4 * h:.4g}, {4.5 * h:.4g}," in msg
    assert "(u, 1 of 512 cells)" in msg
    state = assert_last_good(tmp_path, 2)
    assert str(tmp_path / "checkpoints" / "last_good.h5") in msg
    assert np.array_equal(state["fluid/u"], exc.last_good["fluid/u"])
    # the last good state restarts: 4 more steps from it end where an unbroken run ends
    monkeypatch.undo()
    sim, _ = run_scene(scene, threads=1, out_dir=tmp_path / "again",
                       restart=tmp_path / "checkpoints" / "last_good.h5")
    ref, _ = run_scene(scene, threads=1)
    for key, value in ref.state_dict().items():
        assert np.array_equal(value, sim.state_dict()[key]), key


def test_cfl_above_the_rk3_bound_stops_the_first_step(tmp_path, example):
    # a fixed dt four times too large: crank_nicolson lets it past the viscous dt check
    scene = load_scene(example("taylor_green.yaml"), TGV + ["time.dt=0.5", "time.viscous=crank_nicolson"])
    with pytest.raises(InstabilityError) as info:
        run_scene(scene, threads=1, out_dir=tmp_path)
    msg = str(info.value)
    assert info.value.quantity == "CFL" and "unstable at step 1" in msg
    cfl = float(re.search(r"advective CFL number ([0-9.]+) exceeds the limit 1.732", msg).group(1))
    assert cfl > 1.732
    assert re.search(r"at [uvw] = -?[0-9.]+ m/s at cell \(\d+, \d+, 0\), x = \(", msg)
    assert_last_good(tmp_path, 0)


def test_cfl_limit_from_the_scene(tmp_path, example):
    scene = load_scene(example("taylor_green.yaml"), TGV + ["output.guard.cfl=0.01"])
    with pytest.raises(InstabilityError, match=r"exceeds the limit 0.010"):
        run_scene(scene, threads=1, out_dir=tmp_path)


def test_divergence_above_threshold(monkeypatch, tmp_path, example):
    scene = load_scene(example("taylor_green.yaml"), TGV)

    def kick(sim):
        sim.fluid.u[4, 5, 1] += 1e-3  # finite, but no longer solenoidal

    exc = run_with(monkeypatch, tmp_path, scene, kick)
    assert exc.quantity == "divergence" and exc.step == 3
    div = float(re.search(r"max \|div u\| ([0-9.e+-]+) 1/s exceeds", str(exc)).group(1))
    assert div == pytest.approx(1e-3 / (2 * np.pi / 16), rel=1e-2)
    assert "cell (3, 4, 0), x = (" in str(exc)
    assert_last_good(tmp_path, 2)
    # switched off, the same kick goes through
    scene = load_scene(example("taylor_green.yaml"), TGV + ["output.guard.divergence=null"])
    real = Simulation.advance
    monkeypatch.setattr(Simulation, "advance", lambda sim, dt: (real(sim, dt), kick(sim)))
    sim, summary = run_scene(scene, threads=1)
    assert summary["steps"] == 6


def test_non_finite_particle_velocity(monkeypatch, tmp_path):
    scene = load_scene(dry_scene(tmp_path))

    def nan(sim):
        sim.particles.velocity[7, 2] = np.inf

    exc = run_with(monkeypatch, tmp_path, scene, nan, at_step=5)
    assert exc.quantity == "particle velocity" and exc.step == 5
    assert "non-finite particle velocity at particle 7" in str(exc)
    state = assert_last_good(tmp_path, 4)
    assert np.isfinite(state["dem/particles/velocity"]).all()


def test_healthy_run_passes_the_guards(example):
    scene = load_scene(example("taylor_green.yaml"), TGV)
    sim, summary = run_scene(scene, threads=1)
    assert summary["steps"] == 6 and 0 < sim.last_cfl < 1.732


def test_cli_exits_3_with_the_message(tmp_path, example, capsys):
    from ibmflow.cli import main

    code = main(["run", example("taylor_green.yaml"), "--out", str(tmp_path), "--threads", "1",
                 *[a for s in TGV + ["time.dt=0.5", "time.viscous=crank_nicolson"]
                   for a in ("--set", s)]])
    assert code == 3
    err = capsys.readouterr().err
    assert "error: unstable at step 1" in err and "CFL number" in err and "last_good.h5" in err
    assert not (tmp_path / "summary.json").exists()


def test_a_sphere_through_a_wall_stops_the_run_naming_it(example):
    """A heavy sphere settling onto the floor with no contact model: once it is half its radius
    into the wall the run stops, naming the particle, the wall and the missing contact model,
    instead of going on (and exiting 0) with the sphere inside the wall."""
    import pytest

    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import InstabilityError, Simulation

    scene = load_scene(example("settling_sphere.yaml"), [
        "domain.cells=[8,8,24]", "forcing.kind=volume_fraction", "time.end=30",
        "particles.groups.0.items.0.position=[2.0,2.0,1.2]", "averaging.start=0"])
    with pytest.raises(InstabilityError, match=r"particle 0 has gone through the low z wall.*"
                                               r"no contact model"):
        Simulation(scene, 1).run()


def test_spheres_through_each_other_stop_the_run_naming_them(example):
    """A heavy sphere settling onto a fixed one with no contact model: once they overlap by more
    than half a radius the run stops, naming both particles, the overlap and the missing contact
    model (nothing in the scene repels them; an IB lubrication layer is unresolved at 2 cells
    per diameter)."""
    import pytest

    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import InstabilityError, Simulation

    scene = load_scene(example("settling_sphere.yaml"), [
        "domain.cells=[8,8,24]", "forcing.kind=volume_fraction", "time.end=30", "reference=null",
        "particles.groups.0.items=[{position: [2.0, 2.0, 1.5], radius: 0.5, density: 1.5, "
        "constraint: fixed}, {position: [2.0, 2.0, 4.0], radius: 0.5, density: 1.5}]"])
    sim = Simulation(scene, 1)
    with pytest.raises(InstabilityError, match=r"particles 0 and 1 have gone through each other "
                                               r"\(overlap .*no contact model"):
        sim.run()
    gap = abs(sim.particles.position[1, 2] - sim.particles.position[0, 2])
    assert gap < 1.0 - 0.25  # the state it stopped on: more than half a radius of overlap


def test_the_cfl_guard_measures_the_field_the_step_starts_from(example):
    """Crank-Nicolson at dt = 0.5 on a strongly viscous Taylor-Green vortex (nu = 1, 16 cells):
    the step starts at an advective CFL number of 2.5, beyond the RK3 bound sqrt(3), and damps the
    field it leaves to a CFL number below 1. The guard must judge the start field: it stops the
    run instead of letting the damped end field pass it."""
    import pytest

    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import InstabilityError, Simulation

    scene = load_scene(example("taylor_green.yaml"), [
        "domain.cells=[16,16,2]", "time.steps=1", "time.dt=0.5", "time.viscous=crank_nicolson",
        "fluid.viscosity=1.0", "reference=null"])
    sim = Simulation(scene, 1)
    with pytest.raises(InstabilityError, match=r"advective CFL number 2.5 exceeds the limit 1.732"):
        sim.run()


def test_a_non_finite_state_is_never_kept_as_last_good(example):
    import numpy as np
    import pytest

    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import InstabilityError, Simulation

    sim = Simulation(load_scene(example("taylor_green.yaml"), TGV), 1)
    sim.fluid.velocity[0][2, 3, 0] = np.nan
    with pytest.raises(InstabilityError, match=r"state at step 0 holds non-finite values in fluid/u"):
        sim.step()
    assert sim.guard.last_good.state is None and sim.step_count == 0
