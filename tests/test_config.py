"""Scene configuration: YAML quirks, unit strings, cross-checks, malformed input, schema drift."""

import copy
import json
import os
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ibmflow.cli import main
from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.config.schema import builtin_schema_text

ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "domain": {"lengths": [1e-5, 1e-5, 1e-5], "cells": [8, 8, 8],
               "boundaries": {"x": "periodic", "y": "periodic", "z": "wall"}},
    "fluid": {"density": 998.0, "viscosity": 1e-3},
    "driving": {"kind": "bulk_velocity", "axis": "x", "value": 0.01},
    "time": {"steps": 10, "dt": "auto"},
}


def test_base_scene_is_valid():
    load_scene(BASE)


def test_yaml_scientific_notation_and_unit_strings():
    text = """
domain: {lengths: [1e-5, 1.0e-5, "10 um"], cells: [8, 8, 8], boundaries: {z: wall}}
fluid: {density: "0.998 g/cm^3", viscosity: "1.002 mPa s"}
time: {end: 1e-3, dt: 2.5e-7}
"""
    data = yaml.safe_load(text)
    assert isinstance(data["domain"]["lengths"][0], str)  # PyYAML 1.1 reads 1e-5 as a string
    scene = load_scene(data)
    assert scene.domain.lengths == (1e-5, 1e-5, 1e-5)
    assert scene.fluid.density == pytest.approx(998.0)
    assert scene.fluid.viscosity == pytest.approx(1.002e-3)
    assert scene.time.dt == 2.5e-7


def errors_of(data):
    with pytest.raises(ConfigError) as info:
        load_scene(data)
    return info.value.errors


def with_(path, value, base=BASE):
    data = copy.deepcopy(base)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    last = keys[-1]
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return data


@pytest.mark.parametrize("path,value,where", [
    ("fluid.viscosity", -1e-3, "fluid.viscosity"),
    ("fluid.viscosity", 0, "fluid.viscosity"),
    ("fluid.density", "1 m", "fluid.density"),
    ("domain.cells", [8, 0, 8], "domain"),
    ("time.cfl", 1.5, "time.cfl"),
    ("driving.axis", "z", "driving.axis"),
    ("driving.kind", "shear", "driving"),
    ("domain.boundaries.x", {"kind": "periodic", "low": {"velocity": [0, 1, 0]}},
     "domain.boundaries.x.low"),
    ("domain.boundaries.z", {"kind": "wall", "low": {"velocity": [0, 0, 1.0]}}, "domain"),
])
def test_bad_values_name_their_field(path, value, where):
    errs = errors_of(with_(path, value))
    assert any(loc.startswith(where) for loc, _ in errs), errs


def test_error_messages_are_clear():
    (loc, msg), = errors_of(with_("domain.cells", [8, 0, 8]))
    assert loc == "domain.cells.1" and "greater than or equal to 1" in msg
    (loc, msg), = errors_of(with_("fluid.colour", "blue"))
    assert loc == "fluid.colour" and "unknown key" in msg
    (loc, msg), = errors_of(with_("driving.axis", "z"))
    assert "periodic" in msg


def test_lengths_must_match_cells_and_spacing():
    data = with_("domain.spacing", 1.3e-6)
    errs = errors_of(data)
    assert errs[0][0] == "domain" and "do not match" in errs[0][1]
    data = copy.deepcopy(BASE)
    del data["domain"]["cells"]
    data["domain"]["spacing"] = 3e-6
    assert "whole number of cells" in errors_of(data)[0][1]
    data["domain"]["spacing"] = 1.25e-6
    assert load_scene(data).domain.n == (8, 8, 8)


# --- hypothesis: malformed scenes always end in a ConfigError naming the field -----------------
LEAVES = ["domain.lengths.0", "domain.cells.1", "fluid.density", "fluid.viscosity", "driving.value",
          "time.steps", "time.dt", "domain.boundaries.z"]
NON_NUMBER = st.one_of(st.text("abc ", max_size=8), st.lists(st.integers(), max_size=3), st.none())
JUNK = st.one_of(st.text(st.characters(blacklist_categories=("Nd",)), max_size=8), st.lists(st.integers(), max_size=3),
                 st.dictionaries(st.text(max_size=4), st.integers(), max_size=2), st.none(),
                 st.floats(allow_nan=True, allow_infinity=True).filter(lambda x: x != x or x <= 0))


@st.composite
def malformed(draw):
    kind = draw(st.sampled_from(["junk", "unknown_key", "zero_cells", "bad_viscosity",
                                 "periodic_velocity"]))
    data = copy.deepcopy(BASE)
    if kind == "junk":
        path = draw(st.sampled_from(LEAVES))
        value = draw(JUNK if path != "driving.value" else NON_NUMBER)
        # a value that happens to be valid is not malformed
        if path == "time.dt" and value == "auto":
            value = "often"
        if path == "time.steps" and value is None:
            return with_(path, value), "time"  # no stop criterion left: the section is named
        return with_(path, value), path.rsplit(".", 1)[0] if path[-1].isdigit() else path
    if kind == "unknown_key":
        section = draw(st.sampled_from(["domain", "fluid", "time", "driving", ""]))
        key = "x_" + draw(st.text("abcdefgh", min_size=1, max_size=6))
        node = data if not section else data[section]
        node[key] = 1
        return data, (f"{section}.{key}" if section else key)
    if kind == "zero_cells":
        axis = draw(st.integers(0, 2))
        data["domain"]["cells"][axis] = draw(st.integers(-5, 0))
        return data, f"domain.cells.{axis}"
    if kind == "bad_viscosity":
        data["fluid"]["viscosity"] = draw(st.floats(-1e3, 0.0))
        return data, "fluid.viscosity"
    axis = draw(st.sampled_from(["x", "y"]))
    data["domain"]["boundaries"][axis] = {"kind": "periodic", "high": {"velocity": [1, 0, 0]}}
    return data, f"domain.boundaries.{axis}"


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(malformed())
def test_malformed_scenes_get_field_errors(case):
    data, where = case
    try:
        load_scene(data)
    except ConfigError as exc:
        locs = [loc for loc, _ in exc.errors]
        assert any(loc.startswith(where) for loc in locs), (where, exc.errors)
    else:
        pytest.fail(f"accepted a malformed scene (expected an error at {where}): {data}")


# --- CLI -----------------------------------------------------------------------------------------
def test_validate_exit_codes(tmp_path, capsys, example):
    assert main(["validate", example("square_duct.yaml")]) == 0
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(with_("fluid.viscosity", -1.0)) + "extra_section: 1\n")
    assert main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "fluid.viscosity" in err and "extra_section" in err  # every error, with its path


def test_set_overrides(example):
    scene = load_scene(example("square_duct.yaml"), ["domain.cells=[2,16,16]", "domain.lengths.0=1e-6",
                                                     "time.viscous=crank_nicolson"])
    assert scene.domain.n == (2, 16, 16) and scene.time.viscous == "crank_nicolson"
    with pytest.raises(ConfigError):
        load_scene(example("square_duct.yaml"), ["domain.cells.7=3"])


def test_examples_validate(example):
    for name in sorted(os.listdir(ROOT / "examples")):
        # aggregate.yaml cuts from a dry packing's run: test_aggregates.py gives it a packing
        if name.endswith(".yaml") and name != "aggregate.yaml":
            load_scene(example(name))


def test_committed_schema_matches_models():
    committed = (ROOT / "schemas" / "scene.schema.json").read_text()
    # regenerate with: python -m ibmflow.config.schema > schemas/scene.schema.json
    assert committed == builtin_schema_text()
    schema = json.loads(committed)
    assert "domain" in schema["properties"] and schema["additionalProperties"] is False


def test_schema_command(capsys):
    assert main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "ibmflow scene"


def test_override_through_the_short_form_of_a_kind_section(example):
    """``forcing: direct_forcing`` (the short form) takes ``--set forcing.kind=...`` and
    ``--set forcing.iterations=...`` like the long form."""
    from ibmflow.config.loader import load_scene

    scene = load_scene(example("duct_lift.yaml"), ["forcing=direct_forcing",
                                                   "forcing.kind=volume_fraction"])
    assert scene.forcing.kind == "volume_fraction"
    scene = load_scene(example("duct_lift.yaml"), ["forcing=direct_forcing", "forcing.iterations=3"])
    assert scene.forcing.kind == "direct_forcing" and scene.forcing.iterations == 3


def test_the_readme_particle_scene_is_valid():
    import re

    import yaml

    from ibmflow.config.loader import load_scene

    text = (ROOT / "README.md").read_text()
    block = re.search(r"```yaml\n(name: sphere_on_the_floor.*?)```", text, re.S).group(1)
    scene = load_scene(yaml.safe_load(block))
    assert scene.particles is not None and scene.interactions and scene.output.particle_series
