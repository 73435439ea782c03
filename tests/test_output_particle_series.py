"""particles.h5: particle trajectories as extendable HDF5 datasets, appended in blocks, readable
while the run writes them; refused where the scene cannot supply a quantity; an XDMF sidecar."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest
import yaml
from output_scenes import DRY_SCENE

from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.output.particle_series import read_particle_series, write_particle_xdmf
from ibmflow.output.wiring import install_outputs
from ibmflow.simulation import Simulation


def _dry(extra: str = ""):
    return load_scene(yaml.safe_load(DRY_SCENE + extra))


def test_records_are_readable_while_the_run_writes_them(tmp_path):
    """Blocks of 4 records: after 6 records (steps 0..5) a reader of the open file sees the first
    block only, and every record once the run has closed the file."""
    scene = _dry("output:\n  particle_series: {every: 1, block: 4, flush_seconds: 1000}\n")
    sim = Simulation(scene, 1)
    outs = install_outputs(sim, scene.output, tmp_path)
    for _ in range(5):
        sim.step()
        for cb in sim.callbacks:
            cb.func(sim)
    live = read_particle_series(tmp_path / "particles.h5")
    assert list(live["step"]) == [0, 1, 2, 3]
    assert live["position"].shape == (4, 40, 3)
    outs.close(sim, True)
    done = read_particle_series(tmp_path / "particles.h5")
    assert list(done["step"]) == [0, 1, 2, 3, 4, 5]
    # the last record is the state the run ended in
    assert np.array_equal(done["position"][-1], sim.particles.position)
    assert np.array_equal(done["velocity"][-1], sim.particles.velocity)
    fc, tc = sim.dem.contact_force()
    assert np.array_equal(done["contact_force"][-1], fc)
    assert np.array_equal(done["contact_torque"][-1], tc)
    assert np.array_equal(done["time"], np.cumsum([0.0] + [1e-7] * 5))


def test_a_subset_with_units_and_axes(tmp_path):
    scene = _dry("output:\n  particle_series: {every: 2, select: [3, 17], "
                 "quantities: [position, contact_force]}\n")
    sim = Simulation(scene, 1)
    outs = install_outputs(sim, scene.output, tmp_path)
    sim.run()
    outs.close(sim, True)
    with h5py.File(tmp_path / "particles.h5", "r") as f:
        assert sorted(f) == ["contact_force", "particle_id", "position", "radius", "step", "time"]
        assert list(f["particle_id"]) == [3, 17]
        assert f["position"].shape == (41, 2, 3)  # steps 0, 2, ..., 80
        assert f["position"].attrs["units"] == "m" and f["contact_force"].attrs["units"] == "N"
        assert f["time"].attrs["units"] == "s"
        assert f["position"].dims[0][0].name == "/time"
        assert f["position"].dims[1][0].name == "/particle_id"
        assert f["position"].maxshape == (None, 2, 3)  # extendable along time
        assert np.array_equal(f["position"][-1], sim.particles.position[[3, 17]])


def test_the_xdmf_lists_every_record_as_points(tmp_path):
    scene = _dry("output:\n  particle_series: {every: 20}\n")
    sim = Simulation(scene, 1)
    outs = install_outputs(sim, scene.output, tmp_path)
    sim.run()
    outs.close(sim, True)
    root = ET.parse(tmp_path / "particles.xdmf").getroot()
    grids = root.findall("./Domain/Grid/Grid")
    assert [float(g.find("Time").get("Value")) for g in grids] == \
        pytest.approx(list(read_particle_series(tmp_path / "particles.h5")["time"]))
    last = grids[-1]
    assert last.find("Topology").get("NumberOfElements") == "40"
    slab = last.find("Geometry/DataItem")
    start = slab[0].text.split()[:3]
    assert slab.get("ItemType") == "HyperSlab" and start == [str(len(grids) - 1), "0", "0"]
    assert slab[1].text.strip() == "particles.h5:/position"
    names = {a.get("Name") for a in last.findall("Attribute")}
    assert names == {"radius", "velocity", "angular_velocity", "contact_force", "contact_torque"}
    before = (tmp_path / "particles.xdmf").read_text()
    write_particle_xdmf(tmp_path / "particles.h5")  # rebuilt from the file alone: the same
    assert (tmp_path / "particles.xdmf").read_text() == before


@pytest.mark.parametrize("extra, field, says", [
    ("output:\n  particle_series: {quantities: [position, hydro_force]}\n",
     "output.particle_series.quantities[1]", "hydro_force is not available in this scene (no fluid)"),
    ("output:\n  particle_series: {select: [0, 40]}\n",
     "output.particle_series.select[1]", "particle 40 does not exist: the scene has 40 particles"),
])
def test_what_the_scene_cannot_supply_is_refused(extra, field, says):
    with pytest.raises(ConfigError) as exc:
        _dry(extra)
    assert any(f == field and says in m for f, m in exc.value.errors), exc.value.errors


def test_bad_sections_are_refused_naming_the_field():
    for bad, says in (("{select: [1, 1]}", "given twice"), ("{select: []}", "at least one"),
                      ("{file: ../x.h5}", "file name ending in .h5"),
                      ("{quantities: [speed]}", "quantities")):
        with pytest.raises(ConfigError, match="output.particle_series") as exc:
            _dry(f"output:\n  particle_series: {bad}\n")
        assert says in str(exc.value)


def test_plot_draws_the_trajectories(tmp_path):
    pytest.importorskip("matplotlib")
    from ibmflow.output.plots import plot_run

    scene = _dry("output:\n  particle_series: {every: 10}\n")
    sim = Simulation(scene, 1)
    outs = install_outputs(sim, scene.output, tmp_path)
    sim.run()
    outs.close(sim, True)
    (tmp_path / "particles.xdmf").unlink()
    written = plot_run(tmp_path)
    assert tmp_path / "particles.png" in written
    assert (tmp_path / "particles.png").stat().st_size > 10_000  # a figure, not an empty canvas
    assert (tmp_path / "particles.xdmf").exists()  # rebuilt with the plot
