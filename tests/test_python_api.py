"""The Python API: ``import ibmflow`` is cheap and exposes load_scene, Simulation, run_scene;
fields come back as cell-centred numpy arrays and, with xarray, as a Dataset with coordinates;
the code of docs/python.md runs as written."""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from output_scenes import dry_scene

ROOT = Path(__file__).resolve().parents[1]
TGV = ["domain.cells=[16,16,2]", "time.steps=3"]


def test_import_is_cheap_and_exposes_the_api():
    probe = ("import json, sys, ibmflow\n"
             "before = sorted(m for m in sys.modules if m.split('.')[0] == 'numba'"
             " or m in ('ibmflow.simulation', 'ibmflow.config.loader'))\n"
             "names = {n: callable(getattr(ibmflow, n)) for n in"
             " ('load_scene', 'Simulation', 'run_scene', 'to_xarray')}\n"
             "print(json.dumps({'before': before, 'names': names, 'all': ibmflow.__all__,"
             " 'dir': dir(ibmflow)}))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    res = json.loads(done.stdout.strip().splitlines()[-1])
    assert res["before"] == []  # nothing heavy at import
    assert res["names"] == {"load_scene": True, "Simulation": True, "run_scene": True,
                            "to_xarray": True}
    assert {"load_scene", "Simulation", "run_scene"} <= set(res["all"]) & set(res["dir"])
    import ibmflow

    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        ibmflow.nope  # noqa: B018


def test_load_step_and_read_the_fields(example):
    import ibmflow
    from ibmflow.config.loader import load_scene
    from ibmflow.simulation import Simulation

    assert ibmflow.load_scene is load_scene and ibmflow.Simulation is Simulation
    scene = ibmflow.load_scene(example("zick_homsy.yaml"),
                               ["domain.cells=[16,12,8]", "particles.groups.0.radius=0.2",
                                "time.steps=2", "time.steady_tolerance=null",
                                "fluid.density=3.0"])
    sim = ibmflow.Simulation(scene, threads=1)
    while not sim.finished():
        sim.step()
    assert sim.step_count == 2
    f = sim.fields()
    assert set(f) == {"x", "y", "z", "u", "v", "w", "pressure", "solid_fraction"}
    for ax, n in zip("xyz", (16, 12, 8)):
        assert np.allclose(f[ax], (np.arange(n) + 0.5) / n)
    vel = sim.fluid.cell_centred_velocity()
    for c, name in enumerate("uvw"):
        assert f[name].shape == (16, 12, 8) and np.array_equal(f[name], vel[c])
    assert np.array_equal(f["pressure"], 3.0 * sim.fluid.phi)  # Pa: rho times the kinematic
    assert np.isclose(np.mean(f["u"]), 0.01)  # the driven bulk velocity
    # the solid fraction: one sphere in the middle, the same as the Rerun slices show
    from ibmflow.output.slices import solid_fraction_plane

    phi = f["solid_fraction"]
    assert phi.min() == 0.0 and phi.max() == 1.0
    assert phi[8, 6, 4] == 1.0 and phi[0, 0, 0] == 0.0
    for axis in range(3):
        for k in (0, 3, 5):
            assert np.allclose(np.take(phi, k, axis=axis), solid_fraction_plane(sim, axis, k))
    volume = phi.sum() * sim.grid.cell_volume
    assert volume == pytest.approx(4 / 3 * np.pi * 0.2**3, rel=0.1)
    # copies: stepping on leaves them as they were
    u0 = f["u"].copy()
    sim.step()
    assert np.array_equal(f["u"], u0)
    part = sim.fields(["u", "pressure"])
    assert set(part) == {"x", "y", "z", "u", "pressure"}
    with pytest.raises(ValueError, match="no field 'speed'.*it has u, v, w, pressure"):
        sim.fields(["speed"])


def test_fields_as_an_xarray_dataset(example):
    xr = pytest.importorskip("xarray")
    import ibmflow

    sim = ibmflow.Simulation(ibmflow.load_scene(example("taylor_green.yaml"), TGV), threads=1)
    sim.step()
    ds = sim.to_xarray()
    assert isinstance(ds, xr.Dataset)
    assert set(ds.data_vars) == {"u", "v", "w", "pressure"}  # no particles: no solid fraction
    assert ds["u"].dims == ("x", "y", "z") and ds["u"].shape == (16, 16, 2)
    for ax in "xyz":
        assert ds[ax].attrs["units"] == "m"
        assert np.array_equal(ds[ax].values, sim.fields()[ax])
    assert ds["u"].attrs["units"] == "m/s" and ds["pressure"].attrs["units"] == "Pa"
    assert float(ds["time"]) == sim.time and ds["time"].attrs["units"] == "s"
    assert ds.attrs["step"] == 1 and ds.attrs["scene"] == "taylor_green"
    # label-based selection by coordinate, in m
    x0 = float(ds.x[3])
    assert np.array_equal(ds["u"].sel(x=x0).values, sim.fields()["u"][3])
    assert ibmflow.to_xarray(sim).identical(ds)


def test_to_xarray_without_xarray(example, monkeypatch):
    import ibmflow

    sim = ibmflow.Simulation(ibmflow.load_scene(example("taylor_green.yaml"), TGV), threads=1)
    monkeypatch.setitem(sys.modules, "xarray", None)
    with pytest.raises(ImportError, match=r"ibmflow\[xarray\]"):
        sim.to_xarray()


def test_run_scene_from_a_path_or_dict_with_overrides(example, tmp_path):
    import ibmflow

    sim, summary = ibmflow.run_scene(example("taylor_green.yaml"), TGV, threads=1)
    assert summary["steps"] == 3 and summary["stop_reason"] == "steps"
    assert summary["diagnostics"]["reference"]["kind"] == "taylor_green"
    assert isinstance(sim, ibmflow.Simulation)
    import yaml

    data = yaml.safe_load(Path(dry_scene(tmp_path)).read_text())
    sim, summary = ibmflow.run_scene(data, ["time.steps=4"], threads=1)
    assert summary["steps"] == 4 and summary["diagnostics"]["particles"]["count"] == 40
    with pytest.raises(ValueError, match="no fluid, so no fields"):
        sim.fields()
    with pytest.raises(ibmflow.ConfigError):
        ibmflow.run_scene(data, ["time.steps=-1"])
    with pytest.raises(ValueError, match="pass them to load_scene"):
        ibmflow.run_scene(sim.scene, ["time.steps=2"])


def test_the_python_page_runs_as_written(tmp_path):
    """Every python block of docs/python.md, in order, in one interpreter (the last reads a run
    folder this test does not have, and is left out)."""
    text = (ROOT / "docs" / "python.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 6
    keep = [b for b in blocks if "runs/" not in b]
    if subprocess.run([sys.executable, "-c", "import xarray, matplotlib"]).returncode != 0:
        keep = [b for b in keep if "to_xarray" not in b]
    code = "\n".join(keep)
    env = dict(os.environ, MPLBACKEND="Agg", NUMBA_NUM_THREADS="1")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=300, cwd=ROOT, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
