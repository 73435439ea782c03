"""Dry DEM scenes end to end through the ``ibmflow`` command: the Hertz-Mindlin plugin from its
installed entry point (validate, schema, run), and the dry packing example."""

import json
import math
import os
import subprocess
import sys
from importlib.metadata import entry_points
from pathlib import Path

import pytest
import yaml

from ibmflow.cli import main
from ibmflow.config.loader import load_scene

HERTZ_INSTALLED = any(ep.name == "hertz_mindlin" for ep in entry_points(group="ibmflow.interactions"))
needs_hertz = pytest.mark.skipif(not HERTZ_INSTALLED, reason="ibmflow-hertz is not installed "
                                 "(pip install -e plugins/ibmflow-hertz)")


def ibmflow(*args, cwd=None):
    """The installed console script (``python -m ibmflow.cli`` if it is not beside python)."""
    exe = Path(sys.executable).with_name("ibmflow")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "ibmflow.cli"]
    env = {k: v for k, v in os.environ.items() if k != "IBMFLOW_DISABLE_PLUGIN_AUTOLOAD"}
    return subprocess.run(cmd + list(args), capture_output=True, text=True, env=env, cwd=cwd,
                          timeout=600)


@needs_hertz
def test_hertz_dry_example_settles_at_the_hertz_overlap(tmp_path, example):
    path = example("hertz_dry.yaml")
    res = ibmflow("run", path, "--out", str(tmp_path / "run"), "--threads", "1")
    assert res.returncode == 0, res.stderr
    assert "particles 4" in res.stdout and "packing fraction" in res.stdout
    part = json.loads((tmp_path / "run" / "summary.json").read_text())["diagnostics"]["particles"]
    scene = load_scene(path)
    hm = scene.interactions[0]
    r, rho, g = 0.5e-6, 2500.0, -scene.gravity[2]
    m = 4.0 / 3.0 * math.pi * r**3 * rho
    estar = hm.youngs_modulus / (2.0 * (1.0 - hm.poisson_ratio**2))
    # at rest on the floor 4/3 E* sqrt(R) delta^(3/2) = m g (sphere-wall: R_eff = R, Hertz 1882)
    delta = (3.0 * m * g / (4.0 * estar * math.sqrt(r))) ** (2.0 / 3.0)
    assert r - part["mean_position"][2] == pytest.approx(delta, rel=1e-6)
    assert part["wall_contacts"] == 4 and part["contacts"] == 0
    assert part["kinetic_energy"] < 1e-12 * m * g * r  # at rest
    assert part["dem_substeps"] > 0


@needs_hertz
def test_plugin_parameters_in_validate_and_schema(tmp_path, example):
    res = ibmflow("validate", example("hertz_dry.yaml"))
    assert res.returncode == 0, res.stderr
    data = yaml.safe_load(Path(example("hertz_dry.yaml")).read_text())
    data["interactions"][0]["youngs_modulus"] = -1.0
    data["interactions"][0]["poisson_ratio"] = 0.7
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(data))
    res = ibmflow("validate", str(bad))
    assert res.returncode == 2
    assert "interactions.0.youngs_modulus" in res.stderr and "interactions.0.poisson_ratio" in res.stderr
    res = ibmflow("schema")
    assert res.returncode == 0, res.stderr
    defs = json.loads(res.stdout)["$defs"]
    hertz = next(d for d in defs.values()
                 if d.get("properties", {}).get("kind", {}).get("const") == "hertz_mindlin")
    assert {"youngs_modulus", "poisson_ratio", "restitution", "friction",
            "impact_velocity"} <= set(hertz["properties"])
    assert "youngs_modulus" in hertz["required"]
    res = ibmflow("plugins")
    assert "hertz_mindlin" in res.stdout and "plugin ibmflow-hertz" in res.stdout


def test_dry_packing_example(tmp_path, example, capsys):
    # the example at 200 spheres in a narrower column (same physics, a third of the run)
    out = tmp_path / "run"
    code = main(["run", example("dry_packing.yaml"), "--out", str(out), "--threads", "1",
                 "--progress", "0", "--set", "particles.groups.0.count=200",
                 "--set", "domain.lengths=[5e-6, 5e-6, 25e-6]",
                 "--set", "particles.groups.0.region.lower=[0, 0, 3e-6]",
                 "--set", "particles.groups.0.region.upper=[5e-6, 5e-6, 25e-6]",
                 "--set", "time.end=2.8e-4"])
    assert code == 0
    text = capsys.readouterr().out
    for word in ("packing fraction", "coordination number", "kinetic energy"):
        assert word in text
    part = json.loads((out / "summary.json").read_text())["diagnostics"]["particles"]
    assert part["count"] == 200
    # random packings of frictional spheres: 0.55-0.64 and 4-6 contacts per sphere
    # (e.g. Silbert et al. 2002, PRE 65 031304; Song, Wang & Makse 2008, Nature 453 629)
    assert 0.55 < part["packing_fraction"] < 0.64
    assert 4.0 < part["coordination_number"] < 6.0
    m = 4.0 / 3.0 * math.pi * 0.5e-6**3 * 2500.0
    released = 200 * m * 5000 * (14e-6 - part["bed_height"] / 2)  # from the region's mid-height
    # settled: the last rattlers on the top still move at a few cm/s in some realisations
    assert part["kinetic_energy"] < 1e-4 * released
    assert part["bed_height"] == pytest.approx(200 * m / 2500 / (0.6 * 25e-12), rel=0.1)
