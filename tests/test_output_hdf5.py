"""HDF5 snapshots and their XDMF sidecar: one temporal collection, every dataset it names exists
with the shape it states; cell-centred fluid fields, particles as points."""

import xml.etree.ElementTree as ET

import h5py
import pytest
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


def test_snapshots_carry_dimension_scales(tmp_path, example):
    """x, y, z (cell centres, m) are attached to the fluid datasets as dimension scales, in the
    stored (z, y, x) order, so xarray opens a snapshot with coordinates."""
    out = tmp_path / "run"
    assert main(["run", example("taylor_green.yaml"), "--set", "domain.cells=[8,6,4]",
                 "--set", "domain.lengths=[2.0,2.0,4.0]", "--set", "time.steps=2", "--quiet",
                 "--threads", "1", "--set", "output.hdf5={every: 1}", "--out", str(out)]) == 0
    snap = out / "snapshots" / "snap_000000002.h5"
    with h5py.File(snap, "r") as f:
        for name, dims in (("velocity", ("z", "y", "x", "component")), ("pressure", ("z", "y", "x"))):
            d = f[name]
            assert tuple(dim.label for dim in d.dims) == dims
            for i, dim in enumerate(d.dims):
                assert len(dim) == 1 and dim[0].name == f"/{dims[i]}"
        for ax, n, L in (("x", 8, 2.0), ("y", 6, 2.0), ("z", 4, 4.0)):
            assert f[ax].attrs["units"] == "m"
            assert np.allclose(f[ax][...], (np.arange(n) + 0.5) * L / n)
        assert f["pressure"].shape == (4, 6, 8)  # the stored layout is unchanged
    assert check_datasets(out / "snapshots" / "snapshots.xdmf") == 3 * 2  # the sidecar still reads
    xr = pytest.importorskip("xarray")
    pytest.importorskip("h5netcdf")
    with xr.open_dataset(snap, engine="h5netcdf") as ds:
        assert ds["pressure"].dims == ("z", "y", "x")
        assert ds["velocity"].dims == ("z", "y", "x", "component")
        assert np.allclose(ds["x"].values, (np.arange(8) + 0.5) * 0.25)
        assert ds["x"].attrs["units"] == "m" and ds["pressure"].attrs["units"] == "Pa"
        with h5py.File(snap, "r") as f:
            assert np.array_equal(ds["pressure"].values, f["pressure"][...])
