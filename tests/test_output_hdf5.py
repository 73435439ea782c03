"""HDF5 snapshots and their XDMF sidecar: one temporal collection, every dataset it names exists
with the shape it states; cell-centred fluid fields, particles as points."""

import xml.etree.ElementTree as ET

import h5py
import numpy as np
from output_scenes import PARTICLE_SCENE, dry_scene

from ibmflow.cli import main
from ibmflow.output.checkpoint import read_checkpoint


def hdf_items(grid):
    """(attribute name or 'geometry', DataItem) of every HDF DataItem in a Uniform grid."""
    for el in grid:
        if el.tag in ("Attribute", "Geometry"):
            for item in el.iter("DataItem"):
                if item.get("Format") == "HDF":
                    yield el.get("Name", "geometry"), item


def check_datasets(xdmf):
    """Open every HDF5 dataset the XDMF names and compare its shape with Dimensions."""
    checked = 0
    for item in ET.parse(xdmf).getroot().iter("DataItem"):
        if item.get("Format") != "HDF":
            continue
        file, path = item.text.strip().split(":")
        dims = tuple(int(d) for d in item.get("Dimensions").split())
        with h5py.File(xdmf.parent / file, "r") as f:
            assert f[path].shape == dims, (file, path)
            assert f[path].dtype == np.float64 and item.get("Precision") == "8"
        checked += 1
    return checked


def temporal_steps(xdmf):
    domain = ET.parse(xdmf).getroot().find("Domain")
    (collection,) = domain.findall("Grid")
    assert collection.get("GridType") == "Collection"
    assert collection.get("CollectionType") == "Temporal"
    return collection.findall("Grid")


def test_particle_scene_snapshots(tmp_path, example):
    out = tmp_path / "run"
    assert main(["run", example("zick_homsy.yaml"), *PARTICLE_SCENE, "--threads", "1", "--quiet",
                 "--set", "output.hdf5={every: 10}", "--set", "output.checkpoint={every: 20}",
                 "--out", str(out)]) == 0
    xdmf = out / "snapshots" / "snapshots.xdmf"
    steps = temporal_steps(xdmf)
    assert [s.get("Name") for s in steps] == ["step_0", "step_10", "step_20"]
    times = [float(s.find("Time").get("Value")) for s in steps]
    assert times[0] == 0.0 and times[1] < times[2]
    for step in steps:
        grids = {g.get("Name"): g for g in step.findall("Grid")}
        assert set(grids) == {"fluid", "particles"}
        fluid = grids["fluid"]
        topo = fluid.find("Topology")
        assert topo.get("TopologyType") == "3DCoRectMesh" and topo.get("Dimensions") == "17 17 17"
        assert fluid.find("Geometry").get("GeometryType") == "ORIGIN_DXDYDZ"
        attrs = {a.get("Name"): a for a in fluid.findall("Attribute")}
        assert set(attrs) == {"velocity", "pressure"}
        assert all(a.get("Center") == "Cell" for a in attrs.values())
        assert attrs["velocity"].get("AttributeType") == "Vector"
        assert attrs["velocity"].find("DataItem").get("Dimensions") == "16 16 16 3"
        part = grids["particles"]
        assert part.find("Topology").get("TopologyType") == "Polyvertex"
        assert part.find("Topology").get("NumberOfElements") == "1"
        names = {n for n, _ in hdf_items(part)}
        assert names == {"geometry", "radius", "velocity", "angular_velocity"}
    assert check_datasets(xdmf) == 3 * 6
    # the last snapshot is the final state: cell averages of the faces, stored (z, y, x, comp)
    state, _ = read_checkpoint(out / "checkpoints")
    assert int(state["step"]) == 20
    with h5py.File(out / "snapshots" / "snap_000000020.h5", "r") as f:
        u = f["velocity"][...]
        u_faces = state["fluid/u"]
        centred = 0.5 * (u_faces[1:-1, 1:-1, 1:-1] + u_faces[:-2, 1:-1, 1:-1])
        assert np.array_equal(u[..., 0], centred.transpose(2, 1, 0))
        assert np.array_equal(f["pressure"][...], state["fluid/phi"].transpose(2, 1, 0) * 1.0)
        assert np.array_equal(f["particles/radius"][...], [0.124])
        assert np.array_equal(f["particles/position"][...], state["particles/position"])


def test_dry_dem_snapshots_are_particles_only(tmp_path):
    out = tmp_path / "run"
    assert main(["run", dry_scene(tmp_path), "--set", "time.steps=20", "--threads", "1", "--quiet",
                 "--set", "output.hdf5={every: 10}", "--out", str(out)]) == 0
    xdmf = out / "snapshots" / "snapshots.xdmf"
    steps = temporal_steps(xdmf)
    assert len(steps) == 3
    for step in steps:
        assert [g.get("Name") for g in step.findall("Grid")] == ["particles"]
        assert step.find("Grid/Topology").get("NumberOfElements") == "40"
    assert check_datasets(xdmf) == 3 * 4
