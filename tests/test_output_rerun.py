"""Rerun stream: ``ibmflow run --rerun out.rrd`` writes a recording headless; read it back."""

from collections import defaultdict

import pytest

from output_scenes import PARTICLE_SCENE, dry_scene

from ibmflow.cli import main


def read_recording(path):
    """{entity: set of logged steps}, {entity: set of column names} of an .rrd file."""
    from rerun.chunk import RrdReader

    steps, cols = defaultdict(set), defaultdict(set)
    for chunk in RrdReader(path).store().stream().to_chunks():
        batch = chunk.to_record_batch()
        cols[chunk.entity_path].update(batch.schema.names)
        if "step" in batch.schema.names:
            steps[chunk.entity_path].update(batch.column("step").to_pylist())
    return steps, cols


def test_recording_has_particles_slices_and_series(tmp_path, example):
    pytest.importorskip("rerun")
    rrd = tmp_path / "out.rrd"
    section = ("output.rerun={every: 5, slices: [{field: speed}, {field: solid_fraction, axis: y}],"
               " scalars: [kinetic_energy, lift_force, max_divergence]}")
    assert main(["run", example("zick_homsy.yaml"), *PARTICLE_SCENE, "--set", section,
                 "--threads", "1", "--out", str(tmp_path / "run"), "--quiet",
                 "--rerun", str(rrd)]) == 0
    assert rrd.exists() and not list(tmp_path.glob(".out.rrd.*"))  # renamed when complete
    steps, cols = read_recording(rrd)
    logged = {0, 5, 10, 15, 20}  # the initial state, then every 5 of 20 steps
    for entity in ("/particles", "/slices/speed_z50", "/slices/solid_fraction_y50",
                   "/diagnostics/kinetic_energy", "/diagnostics/lift_force",
                   "/diagnostics/max_divergence"):
        assert steps[entity] == logged, entity
        assert {"step", "sim_time"} <= cols[entity], entity
    assert {"Points3D:positions", "Points3D:radii", "Points3D:colors"} <= cols["/particles"]
    assert "Image:buffer" in cols["/slices/speed_z50"]
    assert "Scalars:scalars" in cols["/diagnostics/lift_force"]
    assert "Boxes3D:half_sizes" in cols["/domain"]


def test_dry_dem_recording_as_ellipsoids(tmp_path):
    pytest.importorskip("rerun")
    rrd = tmp_path / "dry.rrd"
    assert main(["run", dry_scene(tmp_path), "--set", "time.steps=30", "--threads", "1", "--quiet",
                 "--set", "output.rerun={every: 10, particles: ellipsoids, scalars: "
                          "[particle_kinetic_energy, kinetic_energy]}",
                 "--out", str(tmp_path / "run"), "--rerun", str(rrd)]) == 0
    steps, cols = read_recording(rrd)
    assert steps["/particles"] == {0, 10, 20, 30}
    assert "Ellipsoids3D:half_sizes" in cols["/particles"]
    assert steps["/diagnostics/particle_kinetic_energy"] == {0, 10, 20, 30}
    # no fluid: no slices, and the fluid's series is not logged
    assert not [e for e in steps if e.startswith("/slices")]
    assert "/diagnostics/kinetic_energy" not in steps



def test_no_viewer_to_connect_to_costs_a_warning_not_the_results(tmp_path, example, capsys):
    """--rerun connect=ADDR with nothing listening there: the run warns at once, goes on without
    the stream, exits 0 and writes its summary and time series."""
    pytest.importorskip("rerun")
    import socket
    import time

    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = tmp_path / "run"
    t0 = time.monotonic()
    code = main(["run", example("taylor_green.yaml"), "--set", "domain.cells=[16,16,2]",
                 "--set", "time.steps=6", "--set", "output.diagnostics={every: 2}", "--quiet",
                 "--threads", "1", "--out", str(out),
                 "--rerun", f"connect=rerun+http://127.0.0.1:{port}/proxy"])
    err = capsys.readouterr().err
    assert code == 0, err
    assert f"warning: Rerun stream to rerun+http://127.0.0.1:{port}/proxy failed" in err
    assert (out / "summary.json").exists()
    assert len((out / "timeseries.csv").read_text().splitlines()) == 1 + 4  # steps 0, 2, 4, 6
    assert time.monotonic() - t0 < 30  # no endless wait for a viewer
