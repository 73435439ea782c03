"""Rerun stream: ``ibmflow run --rerun out.rrd`` writes a recording headless; read it back."""

from collections import defaultdict

import numpy as np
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


def read_values(path, entity, column):
    """[(step or None for static, value)] of one column of one entity, in log order."""
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(path).store().stream().to_chunks():
        if chunk.entity_path != entity:
            continue
        batch = chunk.to_record_batch()
        if column not in batch.schema.names:
            continue
        steps = (batch.column("step").to_pylist() if "step" in batch.schema.names
                 else [None] * batch.num_rows)
        out += [(s, v) for s, v in zip(steps, batch.column(column).to_pylist()) if v is not None]
    return sorted(out, key=lambda sv: -1 if sv[0] is None else sv[0])


def slice_images(path, entity):
    """{step: float32 image} of a DepthImage slice, and {step: (colormap, depth_range)}."""
    import numpy as np

    fmt = dict(read_values(path, entity, "DepthImage:format"))
    images = {}
    for step, buf in read_values(path, entity, "DepthImage:buffer"):
        (f,) = fmt[step]
        raw = bytes(buf[0])
        assert f["color_model"] is None and len(raw) == 4 * f["width"] * f["height"]  # float32
        images[step] = np.frombuffer(raw, np.float32).reshape(f["height"], f["width"])
    cmap = dict(read_values(path, entity, "DepthImage:colormap"))
    rng = dict(read_values(path, entity, "DepthImage:depth_range"))
    return images, {s: (cmap[s][0], tuple(rng[s][0])) for s in images}


def test_recording_has_particles_slices_and_series(tmp_path, example):
    pytest.importorskip("rerun")
    rrd = tmp_path / "out.rrd"
    section = ("output.rerun={every: 5, slices: [{field: speed}, {field: solid_fraction, axis: y},"
               " {field: u, axis: x, range: [-0.01, 0.03]}],"
               " scalars: [kinetic_energy, lift_force, max_divergence], arrows: [hydro_force]}")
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
    # slices: float32 images with the viridis colour map and one range for the whole run
    assert "Image:buffer" not in cols["/slices/speed_z50"]  # not an RGB picture
    images, maps = slice_images(rrd, "/slices/speed_z50")
    assert set(images) == logged and all(im.shape == (16, 16) for im in images.values())
    viridis = 6  # rerun's Colormap.Viridis
    assert {cm for cm, _ in maps.values()} == {viridis}
    assert images[0].max() == 0.0  # at rest: no range yet
    start = min(s for s, im in images.items() if im.max() > im.min())
    (rng,) = {r for s, (_, r) in maps.items() if s >= start}  # fixed from then on
    first = images[start]
    assert rng == pytest.approx((first.min(), first.max()), rel=1e-6)
    assert images[20].max() != first.max()  # the field moved on; the range did not
    _, maps = slice_images(rrd, "/slices/u_x50")
    assert {r for _, r in maps.values()} == {(-0.01, 0.03)}  # the slice's range option
    images, maps = slice_images(rrd, "/slices/solid_fraction_y50")
    assert {r for _, r in maps.values()} == {(0.0, 1.0)}
    assert images[0].max() == 1.0 and images[0].min() == 0.0
    assert "Scalars:scalars" in cols["/diagnostics/lift_force"]
    assert "Boxes3D:half_sizes" in cols["/domain"]
    # series named with their units
    for name, unit in (("kinetic_energy", "m^2/s^2"), ("lift_force", "N"),
                       ("max_divergence", "1/s")):
        assert read_values(rrd, f"/diagnostics/{name}", "SeriesLines:names") == \
            [(None, [f"{name} ({unit})"])]
    # arrows of the hydrodynamic force, the longest two diameters at the first log
    vectors = dict(read_values(rrd, "/particles/arrows/hydro_force", "Arrows3D:vectors"))
    assert set(vectors) == logged - {0}  # no force before the first step
    (scale,) = [v[0] for _, v in read_values(rrd, "/particles/arrows/hydro_force", "arrow_scale")]
    assert float(np.linalg.norm(vectors[5][0])) == pytest.approx(4 * 0.124, rel=1e-6)
    assert scale > 0 and "/particles/arrows/velocity" not in steps  # not asked for


def test_dry_dem_recording_as_ellipsoids(tmp_path):
    pytest.importorskip("rerun")
    rrd = tmp_path / "dry.rrd"
    assert main(["run", dry_scene(tmp_path), "--set", "time.steps=30", "--threads", "1", "--quiet",
                 "--set", "output.rerun={every: 10, particles: ellipsoids, scalars: "
                          "[particle_kinetic_energy, kinetic_energy], arrows: [velocity]}",
                 "--out", str(tmp_path / "run"), "--rerun", str(rrd)]) == 0
    steps, cols = read_recording(rrd)
    assert steps["/particles"] == {0, 10, 20, 30}
    # velocity arrows: from the first log where anything moves, at a scale kept from then on
    vectors = dict(read_values(rrd, "/particles/arrows/velocity", "Arrows3D:vectors"))
    assert set(vectors) == {10, 20, 30} and all(len(v) == 40 for v in vectors.values())
    (scale,) = [v[0] for _, v in read_values(rrd, "/particles/arrows/velocity", "arrow_scale")]
    assert max(np.linalg.norm(vectors[10], axis=1)) == pytest.approx(2e-6, rel=1e-5)
    assert read_values(rrd, "/particles/arrows/velocity", "arrow_scale_unit") == \
        [(None, ["m per m/s"])]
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
