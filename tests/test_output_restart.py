"""Checkpoints: a run killed mid-way (SIGKILL) and restarted with ``--restart`` ends bitwise
identical to an uninterrupted run; checkpoints are written atomically."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from output_scenes import dry_scene

from ibmflow.cli import main
from ibmflow.output import checkpoint as ck
from ibmflow.output.particle_series import read_particle_series

CLI = [sys.executable, "-c", "import sys; from ibmflow.cli import main; sys.exit(main())"]


def killed_mid_way(args, folder, at_step, timeout=60.0):
    """Start ``ibmflow run args`` and SIGKILL it once the checkpoint of ``at_step`` exists."""
    proc = subprocess.Popen(CLI + args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    target = folder / ck.checkpoint_name(at_step)
    start = time.monotonic()
    while not target.exists():
        if proc.poll() is not None:
            pytest.fail(f"the run ended (rc {proc.returncode}) before it could be killed: "
                        f"{proc.stderr.read().decode()[-2000:]}")
        if time.monotonic() - start > timeout:
            proc.kill()
            pytest.fail("no checkpoint appeared")
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL


def assert_bitwise(a_path, b_path):
    a, _ = ck.read_checkpoint(a_path)
    b, _ = ck.read_checkpoint(b_path)
    assert sorted(a) == sorted(b)
    for key in a:
        assert np.array_equal(a[key], b[key]), key
    return a


def run_killed_and_restarted(tmp_path, scene_args, steps, every, kill_at, particles=False):
    ref, cut = tmp_path / "uninterrupted", tmp_path / "interrupted"
    common = [*scene_args, "--threads", "1", "--quiet", "--set", f"time.steps={steps}",
              "--set", f"output.checkpoint={{every: {every}}}",
              "--set", f"output.diagnostics={{every: {every // 2}}}"]
    if particles:  # blocks of 3 records: a block is pending at most checkpoints
        common += ["--set", f"output.particle_series={{every: {every // 5}, block: 3}}"]
    assert main(["run", *common, "--out", str(ref)]) == 0
    killed_mid_way(["run", *common, "--out", str(cut)], cut / "checkpoints", kill_at)
    left = ck.list_checkpoints(cut / "checkpoints")
    assert left and left[-1][0] < steps  # killed before the end
    for _, path in left:  # whatever was on disk at the kill is a complete checkpoint
        ck.read_checkpoint(path)
    done = subprocess.run(CLI + ["run", *common, "--out", str(cut), "--restart", str(cut)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    final = ck.checkpoint_name(steps)
    state = assert_bitwise(ref / "checkpoints" / final, cut / "checkpoints" / final)
    assert int(state["step"]) == steps
    # the time series continues where the checkpoint left it: no gap, no repeated rows
    assert (ref / "timeseries.csv").read_text() == (cut / "timeseries.csv").read_text()
    if particles:  # the particle series too: the same records, bit for bit
        a, b = (read_particle_series(f / "particles.h5") for f in (ref, cut))
        assert sorted(a) == sorted(b)
        for key in a:
            assert np.array_equal(a[key], b[key]), key
        assert list(a["step"]) == list(range(0, steps + 1, every // 5))
    return state


def test_fluid_restart_is_bitwise(tmp_path, example):
    scene = [example("square_duct.yaml"), "--set", "domain.cells=[4,16,16]",
             "--set", "time.steady_tolerance=null"]
    state = run_killed_and_restarted(tmp_path, scene, steps=120, every=10, kill_at=20)
    assert {"fluid/u", "fluid/v", "fluid/w", "fluid/phi", "fluid/hold_u",
            "fluid/mean_pressure_gradient", "time", "dt"} <= set(state)


def test_dry_dem_restart_is_bitwise(tmp_path):
    state = run_killed_and_restarted(tmp_path, [dry_scene(tmp_path)], steps=1200, every=100,
                                     kill_at=200, particles=True)
    assert len(state["dem/pairs"]) > 0 and np.any(state["dem/hist"] != 0)  # contact history
    assert np.any(state["dem/wall_hist"] != 0)


@pytest.mark.parametrize("kind, density, cells, keep", [
    ("volume_fraction", 1.02, "[8,8,24]", 0.0), ("volume_fraction", 1.001, "[8,8,24]", 0.01),
    ("ghost_cell", 1.001, "[16,16,48]", 0.0)])
def test_coupled_restart_is_bitwise(tmp_path, example, kind, density, cells, keep):
    """A sphere sinking slowly in a closed box (2 and 4 cells per diameter): state, time series
    and particle series of a killed and restarted run match the uninterrupted run (with ghost
    cell the sphere is slow enough, and far enough from the walls, for the pressure correction
    in all but the first step, which needs its last position across the restart; with
    ``keep`` the geometry kept over steps, tests/test_geometry_reuse.py, across the restart)."""
    scene = [example("settling_sphere.yaml"), "--set", f"domain.cells={cells}",
             "--set", f"forcing.kind={kind}", "--set", "time.end=null",
             "--set", f"forcing.geometry_tolerance={keep}",
             "--set", f"particles.groups.0.items.0.density={density}", "--set", "reference=null",
             "--set", "averaging.start=0"]
    state = run_killed_and_restarted(tmp_path, scene, steps=150, every=10, kill_at=20,
                                     particles=True)
    assert {"particles/position", "forcing/hydro_force", "forcing/geometry_at"} <= set(state)
    if keep:  # the geometry was kept over the checkpoint: built where the particle was before
        assert not np.array_equal(state["forcing/geometry_at"], state["forcing/geometry_step_start"])


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "ckpt_000000001.h5"
    good = {"step": np.int64(1), "fluid/u": np.arange(6.0).reshape(2, 3)}
    ck.write_checkpoint(path, good)
    replaced = []
    real_replace = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (replaced.append((a, b)), real_replace(a, b)))
    ck.write_checkpoint(path, {"step": np.int64(2), "fluid/u": np.zeros((2, 3))})
    assert len(replaced) == 1 and str(replaced[0][1]) == str(path)
    assert str(replaced[0][0]) != str(path) and os.path.dirname(replaced[0][0]) == str(tmp_path)
    # a write that fails half-way leaves the previous file whole and no temporary behind
    with pytest.raises(TypeError):
        ck.write_checkpoint(path, {"step": np.int64(3), "fluid/u": np.ones(3), "bad": object()})
    state, _ = ck.read_checkpoint(path)
    assert int(state["step"]) == 2 and np.array_equal(state["fluid/u"], np.zeros((2, 3)))
    assert sorted(p.name for p in tmp_path.iterdir()) == [path.name]


def test_restart_from_a_mismatched_checkpoint_is_refused(tmp_path, example, capsys):
    out = tmp_path / "duct"
    assert main(["run", example("square_duct.yaml"), "--set", "domain.cells=[4,16,16]",
                 "--set", "time.steps=4", "--set", "output.checkpoint={every: 2}", "--quiet",
                 "--threads", "1", "--out", str(out)]) == 0
    code = main(["run", example("square_duct.yaml"), "--set", "domain.cells=[4,16,32]",
                 "--set", "time.steps=8", "--quiet", "--threads", "1", "--out", str(tmp_path / "b"),
                 "--restart", str(out / "checkpoints")])
    assert code == 2
    err = capsys.readouterr().err
    assert "cannot restart" in err and "domain.cells: checkpoint [4, 16, 16], scene [4, 16, 32]" in err
    assert main(["run", dry_scene(tmp_path), "--quiet", "--out", str(tmp_path / "c"),
                 "--restart", str(out / "checkpoints")]) == 2
    assert "written by a different scene: domain.lengths" in capsys.readouterr().err
    assert not (tmp_path / "c" / "scene.json").exists()  # nothing written before the refusal
    # a changed parameter: refused, naming it; accepted when asked, with a warning
    args = [example("square_duct.yaml"), "--set", "domain.cells=[4,16,16]", "--set", "time.steps=6",
            "--set", "fluid.viscosity=2e-3", "--quiet", "--threads", "1",
            "--restart", str(out / "checkpoints")]
    assert main(["run", *args, "--out", str(tmp_path / "d")]) == 2
    assert "fluid.viscosity: checkpoint 0.001002, scene 0.002" in capsys.readouterr().err
    assert main(["run", *args, "--out", str(tmp_path / "d"), "--allow-scene-change"]) == 0
    assert "warning: restarting with a changed scene: fluid.viscosity" in capsys.readouterr().err


def test_restart_from_a_file_that_is_no_checkpoint_is_refused(tmp_path, example, capsys):
    out = tmp_path / "duct"
    base = [example("square_duct.yaml"), "--set", "domain.cells=[4,16,16]", "--set", "time.steps=4",
            "--quiet", "--threads", "1"]
    assert main(["run", *base, "--set", "output.checkpoint={every: 2}", "--out", str(out)]) == 0
    good = (out / "checkpoints" / ck.checkpoint_name(4)).read_bytes()
    bad = {"empty.h5": b"", "random.h5": np.random.default_rng(0).bytes(5000),
           "truncated.h5": good[:3000]}
    for name, data in bad.items():
        (tmp_path / name).write_bytes(data)
    import h5py

    nan = tmp_path / "nan.h5"
    nan.write_bytes(good)
    with h5py.File(nan, "r+") as f:
        u = f["fluid/u"][()]
        u[1, 2, 3] = np.nan
        f["fluid/u"][...] = u
    for name, says in [("empty.h5", "is not a readable checkpoint (0 bytes"),
                       ("random.h5", "is not a readable checkpoint (5000 bytes"),
                       ("truncated.h5", "truncated file"), ("missing.h5", "does not exist"),
                       ("nan.h5", "checkpoint fluid/u holds 1 non-finite values")]:
        target = tmp_path / f"run_{name}"
        assert main(["run", *base, "--out", str(target), "--restart", str(tmp_path / name)]) == 2
        err = capsys.readouterr().err
        assert f"cannot restart from {tmp_path / name}" in err and says in err, err
        assert "Traceback" not in err


def _interrupt_args(example):
    return [example("square_duct.yaml"), "--threads", "1", "--quiet",
            "--set", "domain.cells=[4,16,16]", "--set", "time.steady_tolerance=null",
            "--set", "time.steps=5000", "--set", "output.checkpoint={every: 2500}",
            "--set", "output.diagnostics={every: 7}"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    from conftest import EXAMPLES

    ref = tmp_path_factory.mktemp("uninterrupted")
    assert main(["run", *_interrupt_args(lambda n: os.path.join(EXAMPLES, n)), "--out",
                 str(ref)]) == 0
    return ref


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_saves_a_checkpoint_and_restarts_bitwise(tmp_path, example, sig,
                                                              uninterrupted):
    """Ctrl-C (SIGINT) or SIGTERM mid-run: the run ends after the step in progress, writes a
    checkpoint and the summary so far, prints the --restart command and exits 130; the restart
    ends bitwise as the uninterrupted run, time series included."""
    cut = tmp_path / "interrupted"
    common = _interrupt_args(example)
    proc = subprocess.Popen(CLI + ["run", *common, "--out", str(cut)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    start = time.monotonic()
    while not (cut / "timeseries.csv").exists() and time.monotonic() - start < 60:
        time.sleep(0.01)
    time.sleep(0.3)
    proc.send_signal(sig)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    summary = json.loads((cut / "summary.json").read_text())
    assert summary["stop_reason"] == f"interrupted ({sig.name})" and summary["steps"] < 5000
    ckpt = summary["checkpoint"]
    assert ckpt.endswith(ck.checkpoint_name(summary["steps"])) and f"--restart {ckpt}" in err
    done = subprocess.run(CLI + ["run", *common, "--out", str(cut), "--restart", ckpt],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    final = ck.checkpoint_name(5000)
    assert_bitwise(uninterrupted / "checkpoints" / final, cut / "checkpoints" / final)
    assert (uninterrupted / "timeseries.csv").read_text() == (cut / "timeseries.csv").read_text()


def test_suspension_past_the_viscous_limit_restarts_bitwise(tmp_path, example):
    """The seed's rheology example cut to 8 spheres at 3 cells per diameter: direct forcing
    inside the implicit viscous solve, the fused response (x, y periodic, walls along z) and
    the reference preconditioner, rebuilt from the binned cn after the restart, across the
    rest and shear stages; killed and restarted, it matches the uninterrupted run bit for bit."""
    scene = [example("seed_rheology.yaml"), "--set", "domain.cells=[36,36,36]",
             "--set", "particles.groups.0.count=8", "--set", "stages.0.duration=10 us",
             "--set", "stages.0.until=null", "--set", "stages.1.duration=1 ms",
             "--set", "averaging.fraction=0.5"]
    run_killed_and_restarted(tmp_path, scene, steps=60, every=10, kill_at=20, particles=True)
