"""Bad input ends in exit 2 with a message naming the field (or the file and line), what was
given and what is allowed; never a traceback, and nothing written before the scene is accepted."""

from __future__ import annotations

import copy
import time
import warnings

import numpy as np
import pytest
import yaml

from ibmflow.cli import main
from ibmflow.config.base import parse_quantity
from ibmflow.config.loader import ConfigError, SceneWarning, _message, load_scene
from ibmflow.registry import REGISTRIES, PluginError

BASE = {
    "domain": {"lengths": [1e-5, 1e-5, 1e-5], "cells": [8, 8, 8],
               "boundaries": {"x": "periodic", "y": "periodic", "z": "wall"}},
    "fluid": {"density": 998.0, "viscosity": 1e-3},
    "driving": {"kind": "bulk_velocity", "axis": "x", "value": 0.01},
    "time": {"steps": 10, "dt": "auto"},
}
SPRING = {"kind": "spring_dashpot", "normal_stiffness": 1.0, "restitution": 0.9, "friction": 0.3}
DRY = {  # two spheres resting on a wall, no fluid
    "domain": {"lengths": ["4 um", "4 um", "4 um"], "cells": [2, 2, 2],
               "boundaries": {"z": "wall"}},
    "gravity": [0, 0, -1e4],
    "time": {"steps": 3, "dt": "1 us"},
    "particles": {"groups": [{"kind": "list", "items": [
        {"position": ["1 um", "2 um", "1 um"], "radius": "0.5 um", "density": 2500},
        {"position": ["3 um", "2 um", "1 um"], "radius": "0.5 um", "density": 2500}]}]},
    "interactions": [SPRING],
}


def errors_of(data, *overrides):
    with pytest.raises(ConfigError) as info:
        load_scene(data, list(overrides))
    return info.value.errors


def with_(data, path, value):
    data = copy.deepcopy(data)
    node = data
    keys = path.split(".")
    for k in keys[:-1]:
        node = node[int(k)] if isinstance(node, list) else node[k]
    node[int(keys[-1]) if isinstance(node, list) else keys[-1]] = value
    return data


def run_cli(capsys, *argv):
    try:
        code = main(list(argv))
    except SystemExit as exc:  # argparse
        code = exc.code
    streams = capsys.readouterr()
    assert "Traceback" not in streams.err
    return code, streams.out + streams.err


def write(tmp_path, content, name="scene.yaml"):
    p = tmp_path / name
    if isinstance(content, bytes):
        p.write_bytes(content)
    else:
        p.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return p


# --- files and YAML ----------------------------------------------------------------------------
@pytest.mark.parametrize("content, expect", [
    ("name: café\n".encode("latin-1"), "not UTF-8"),
    (bytes(range(256)) * 4, "not UTF-8"),
    ("domain: {}\n".encode("utf-16"), "UTF-16"),
    (b"domain:\n  lengths: [1, 1, 1]\x00\n", "character #x0000"),
])
def test_non_utf8_and_binary_files(tmp_path, capsys, content, expect):
    p = write(tmp_path, content)
    code, text = run_cli(capsys, "validate", str(p))
    assert code == 2 and expect in text
    assert f"{p}:" in text  # the file, with line and column


def test_yaml_syntax_error_gives_file_and_line(tmp_path, capsys):
    p = write(tmp_path, "domain:\n  lengths: [1, 1, 1]\n  cells: [4, 4\ntime: {steps: 1}\n")
    code, text = run_cli(capsys, "validate", str(p))
    assert code == 2 and f"{p}:4:5: not valid YAML" in text and "line 3" in text


def test_duplicate_keys_name_the_key_and_lines(tmp_path, capsys):
    p = write(tmp_path, "domain: {lengths: [1, 1, 1], cells: 4}\nfluid:\n  density: 1\n"
                        "  viscosity: 1\n  density: 2\ntime: {steps: 1}\n")
    code, text = run_cli(capsys, "validate", str(p))
    assert code == 2 and f"{p}:5:3" in text
    assert "duplicate key 'density' (first given at line 3)" in text
    # a merge key (<<) may be overridden: that is not a duplicate
    data = yaml.safe_load("base: &d {density: 1, viscosity: 1}\nfluid: {<<: *d, density: 2}\n")
    from ibmflow.config.yamlsafe import load_text

    assert load_text("base: &d {density: 1, viscosity: 1}\nfluid: {<<: *d, density: 2}\n") == data


@pytest.mark.parametrize("text", [
    "name: " + "[" * 5000 + "]" * 5000 + "\n",
    "".join(" " * i + f"k{i}:\n" for i in range(2000)),
])
def test_deeply_nested_yaml_is_refused(tmp_path, capsys, text):
    p = write(tmp_path, text)
    code, out = run_cli(capsys, "validate", str(p))
    assert code == 2 and "nested deeper than 64 levels" in out and f"{p}:" in out


def test_python_dicts_deep_or_recursive_are_refused():
    deep: dict = {}
    node = deep
    for _ in range(5000):
        node["a"] = {}
        node = node["a"]
    assert "nested deeper than 64 levels" in errors_of({**BASE, "name": deep})[0][1]
    loop: list = []
    loop.append(loop)
    assert "contains itself" in errors_of({**BASE, "gravity": loop})[0][1]


BOMB = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
    f"{c}: &{c} [{', '.join(['*' + p] * 10)}]\n" for p, c in zip("abcdefgh", "bcdefghi"))


def test_alias_bomb_is_refused_without_expanding_it(tmp_path, capsys):
    p = write(tmp_path, BOMB + "name: *i\ndomain: {lengths: [1, 1, 1], cells: 4}\n"
                               "fluid: {density: 1, viscosity: 1}\ntime: {steps: 1}\n")
    t0 = time.perf_counter()
    code, out = run_cli(capsys, "validate", str(p))
    assert time.perf_counter() - t0 < 2.0
    assert code == 2 and "expands to more than 1000000 values" in out
    # the same structure built in Python (shared lists) is refused too, as quickly
    node: object = ["x"] * 10
    for _ in range(8):
        node = [node] * 10
    t0 = time.perf_counter()
    errs = errors_of({**BASE, "name": node})
    assert time.perf_counter() - t0 < 2.0 and "more than 1000000 values" in errs[0][1]


def test_messages_never_print_the_whole_input():
    huge = ["x" * 10**6] * 10**5
    t0 = time.perf_counter()
    msg = _message({"type": "string_type", "msg": "Input should be a valid string", "input": huge})
    assert time.perf_counter() - t0 < 0.1 and len(msg) < 200 and "got [" in msg


# --- memory --------------------------------------------------------------------------------------
def test_scene_larger_than_memory_is_refused_up_front(tmp_path, capsys, example, monkeypatch):
    from ibmflow.config import resources

    monkeypatch.setattr(resources, "available_memory", lambda: 500_000)
    out = tmp_path / "out"
    code, text = run_cli(capsys, "run", example("square_duct.yaml"), "--out", str(out))
    assert code == 2 and not out.exists()
    # 4 x 32 x 32 cells at 165 bytes each
    assert "domain.cells: the run needs about 676 kB of memory (675,840 bytes" in text
    assert "more than this machine has (500 kB)" in text
    monkeypatch.setattr(resources, "available_memory", lambda: 10**6)
    assert run_cli(capsys, "validate", example("square_duct.yaml"))[0] == 0
    # particles are counted before any is placed: a trillion is refused at once
    monkeypatch.undo()
    t0 = time.perf_counter()
    errs = errors_of(with_(DRY, "particles.groups", [{"kind": "random", "count": 10**12,
                                                       "radius": 1e-9, "density": 1}]))
    assert time.perf_counter() - t0 < 2.0
    assert errs[0][0] == "particles" and "1e+12 particles" in errs[0][1].replace(".000e", "e")


# --- non-finite values ---------------------------------------------------------------------------
DLVO = {"kind": "dlvo", "hamaker": 1e-22, "cutoff": 4e-10, "surface_potential": 0.025,
        "debye_length": 1e-8}


@pytest.mark.parametrize("path, value, where", [
    ("fluid.density", float("inf"), "fluid.density"),
    ("fluid.viscosity", float("nan"), "fluid.viscosity"),
    ("driving.value", "inf", "driving.value"),
    ("domain.lengths.0", "inf m", "domain.lengths.0"),
    ("domain.lengths.1", "nan um", "domain.lengths.1"),
    ("domain.lengths.2", "1e999 m", "domain.lengths.2"),
    ("time.cfl", float("nan"), "time.cfl"),
    ("output", {"guard": {"cfl": float("inf")}}, "output.guard.cfl"),
])
def test_non_finite_values_are_refused(path, value, where):
    (loc, msg), = errors_of(with_(BASE, path, value))
    assert loc == where
    assert "finite number" in msg or "expected a number or 'number unit'" in msg


@pytest.mark.parametrize("field, value", [
    ("surface_potential", float("nan")), ("surface_potential", float("inf")),
    ("temperature", float("inf")), ("hamaker", float("nan")), ("cutoff", "inf m"),
])
def test_non_finite_model_parameters_are_refused(field, value):
    data = with_(DRY, "interactions", [SPRING, {**DLVO, field: value}])
    (loc, msg), = errors_of(data)
    assert loc == f"interactions.1.{field}"
    assert "finite" in msg or "'inf m'" in msg


def test_non_finite_plugin_parameters_are_refused():
    if "hertz_mindlin" not in REGISTRIES["interactions"]:
        pytest.skip("ibmflow-hertz not installed or plugin autoload disabled")
    hertz = {"kind": "hertz_mindlin", "youngs_modulus": 1e6, "restitution": 0.5}
    for field in ("youngs_modulus", "friction", "poisson_ratio"):
        for bad in (float("inf"), float("nan")):
            (loc, msg), = errors_of(with_(DRY, "interactions", [{**hertz, field: bad}]))
            assert loc == f"interactions.0.{field}" and "finite" in msg


def test_unit_strings_refuse_non_finite_numbers():
    for text in ("inf m", "nan m", "-inf m", "infinity um"):
        with pytest.raises(ValueError, match="expected a number"):
            parse_quantity(text, "length")


# --- particles -----------------------------------------------------------------------------------
def _two(x1, x2, r, lengths=("4 um", "4 um", "4 um")):
    data = with_(DRY, "domain.lengths", list(lengths))
    return with_(data, "particles.groups.0.items", [
        {"position": [x1, "2 um", "2 um"], "radius": r, "density": 2500},
        {"position": [x2, "2 um", "2 um"], "radius": r, "density": 2500}])


def test_overlapping_particles_in_a_dry_scene_are_refused_by_validate(tmp_path, capsys):
    data = _two("1.5 um", "2.2 um", "0.5 um")
    (loc, msg), = errors_of(data)
    assert loc == "particles" and "items[0] and particles.groups[0].items[1] overlap by 3e-07 m" in msg
    (loc, msg), = errors_of({k: v for k, v in data.items() if k != "interactions"})
    assert "overlap" in msg  # without contact models too
    p = write(tmp_path, data)
    out = tmp_path / "out"
    code, text = run_cli(capsys, "run", str(p), "--out", str(out))
    assert code == 2 and "overlap" in text and not out.exists()


def _dry(data):
    return {k: v for k, v in data.items() if k != "interactions"}


def test_touching_spheres_are_accepted_within_a_tolerance():
    # 0.3 - 0.1 rounds to just below 0.2, the sum of the radii: touching, not overlapping
    load_scene(_dry(_two(0.1e-6, 0.3e-6, 0.1e-6)))
    # a row of 20 touching spheres around a periodic axis
    row = with_(DRY, "domain.lengths", ["20 um", "4 um", "4 um"])
    load_scene(with_(row, "particles.groups", [{"kind": "lattice", "n": [20, 1, 1],
                                                  "radius": "0.5 um", "density": 2500}]))
    # touching a wall: 0.2 + 0.1 rounds to just above 0.3, the box
    wall = with_(DRY, "domain.lengths", ["4 um", "4 um", 0.3e-6])
    load_scene(_dry(with_(wall, "particles.groups.0.items", [
        {"position": ["2 um", "2 um", 0.2e-6], "radius": 0.1e-6, "density": 2500}])))
    # beyond the tolerance: refused
    (loc, msg), = errors_of(_dry(_two(0.1e-6, 0.3e-6 - 1e-15, 0.1e-6)))
    assert "overlap" in msg


def test_particle_through_a_wall_in_a_dry_scene_is_refused():
    data = with_(DRY, "particles.groups.0.items.0.position", ["1 um", "2 um", "0.3 um"])
    (loc, msg), = errors_of(data)
    assert loc == "particles" and "sticks out of the box along z" in msg


def test_sphere_larger_than_the_periodic_box_is_refused(example):
    (loc, msg), = errors_of(example("couette_sphere.yaml"), "particles.groups.0.items.0.radius=1.2")
    assert loc == "particles" and "overlaps its own periodic image along x" in msg
    assert "diameter 2.4 m, periodic box length 2 m" in msg
    (loc, msg), = errors_of(example("zick_homsy.yaml"), "particles.groups.0.radius=0.51")
    assert "own periodic image" in msg
    load_scene(example("zick_homsy.yaml"), ["particles.groups.0.radius=0.5"])  # touching it


def test_regions_lie_in_the_box_and_tiny_spheres_do_not_overflow_placement():
    region = {"lower": [0, 0, 0], "upper": [1e30, 4e-6, 4e-6]}
    (loc, msg), = errors_of(with_(DRY, "particles.groups", [
        {"kind": "random", "count": 3, "radius": 1e-7, "density": 1, "region": region}]))
    assert loc == "particles" and "region: x from 0 to 1e+30 m lies outside the box" in msg
    tiny = [{"kind": "random", "count": 50, "radius": 1e-30, "density": 2500, "seed": 1}]
    scene = load_scene(_dry(with_(DRY, "particles.groups", tiny)))  # hash grid stays bounded
    assert len(scene.particles.groups) == 1


def test_random_placement_attempts_are_bounded():
    errs = errors_of(with_(DRY, "particles.groups", [{"kind": "random", "count": 3, "radius": 1e-7,
                                                       "density": 1, "max_attempts": 10**9}]))
    assert errs[0][0] == "particles.groups.0.max_attempts" and "100000" in errs[0][1]


# --- command line and API ------------------------------------------------------------------------
@pytest.mark.parametrize("value", ["0", "-2", "two", "1.5"])
def test_threads_must_be_a_positive_whole_number(tmp_path, capsys, example, value):
    out = tmp_path / "out"
    code, text = run_cli(capsys, "run", example("plane_couette.yaml"), "--out", str(out),
                         "--threads", value)
    assert code == 2 and "argument --threads" in text and value.lstrip("-") in text
    assert not out.exists()


def test_compare_threads_must_be_positive(tmp_path, capsys, example):
    code, text = run_cli(capsys, "compare", example("plane_couette.yaml"), "--vary",
                         "domain.cells=[4,4,8]", "--out", str(tmp_path / "c"), "--threads", "0")
    assert code == 2 and "argument --threads: must be at least 1, got 0" in text
    assert not (tmp_path / "c").exists()


def test_simulation_refuses_zero_threads(example):
    from ibmflow.simulation import Simulation

    scene = load_scene(example("plane_couette.yaml"))
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="threads must be a whole number >= 1"):
            Simulation(scene, threads=bad)


@pytest.mark.parametrize("path, value, where, expect", [
    ("output", {"guard": {"keep_last_good": 1}}, "output.guard.keep_last_good", "true or false (got 1)"),
    ("output", {"hdf5": {"particles": "yes"}}, "output.hdf5.particles", "true or false (got 'yes')"),
    ("time.steps", True, "time.steps", "a number, not a boolean (got true)"),
    ("domain.cells", [8, False, 8], "domain.cells.1", "not a boolean (got false)"),
    ("fluid.density", True, "fluid.density", "not a boolean"),
])
def test_booleans_and_numbers_are_not_interchangeable(path, value, where, expect):
    (loc, msg), = errors_of(with_(BASE, path, value))
    assert loc == where and expect in msg
    load_scene(with_(BASE, "output", {"guard": {"keep_last_good": False}}))


# --- messages ------------------------------------------------------------------------------------
def test_union_paths_are_rewritten():
    (loc, msg), = errors_of(with_(BASE, "time.dt", -1))
    assert (loc, msg) == ("time.dt", "must be > 0 or 'auto' (got -1)")
    (loc, msg), = errors_of(with_(BASE, "time.dt", "soon"))
    assert loc == "time.dt" and "'auto'" in msg and "'soon'" in msg
    errs = errors_of(with_(BASE, "output", {"guard": {"divergence": -1}}))
    assert errs == [("output.guard.divergence", "must be > 0 or 'auto' (got -1)")]
    # a list given where 'all' or a list is allowed: the error inside the list, not 'all'
    data = with_(DRY, "output", {"particle_series": {"select": [0, -1]}})
    (loc, msg), = errors_of(data)
    assert loc == "output.particle_series.select.1" and "greater than or equal to 0" in msg
    (loc, msg), = errors_of(with_(BASE, "domain.cells", "many"))
    assert loc == "domain.cells" and "function-after" not in msg and "[" not in loc


def test_unknown_keys_list_what_is_allowed_and_the_nearest():
    (loc, msg), = errors_of(with_(BASE, "time.stedy_tolerance", 1e-6))
    assert loc == "time.stedy_tolerance"
    assert "allowed here: end, steps, dt, cfl, dt_max, viscous, scheme, advection, steady_tolerance" in msg
    assert "did you mean 'steady_tolerance'?" in msg
    data = {**BASE, "particles": {"groups": [{"kind": "lattice", "n": [1, 1, 1], "radius": 1e-6,
                                              "density": 1, "regoin": None}]},
            "forcing": {"kind": "direct_forcing", "iteratons": 2}}
    errs = dict(errors_of(data))
    assert "did you mean 'region'?" in errs["particles.groups.0.regoin"]
    assert "did you mean 'iterations'?" in errs["forcing.iteratons"]
    (loc, msg), = errors_of({**BASE, "fluidd": {}})
    assert loc == "fluidd" and "did you mean 'fluid'?" in msg


def test_window_and_reference_scales_are_checked_at_validation(example):
    (loc, msg), = errors_of(example("square_duct.yaml"), "averaging.start=1")
    assert loc == "averaging.start" and "after the end of the run (time.end = 0.002 s)" in msg
    for name, field in (("square_duct", "driving.value"), ("zick_homsy", "driving.value"),
                        ("taylor_green", "initial.amplitude")):
        (loc, msg), = errors_of(example(f"{name}.yaml"), f"{field}=0")
        assert loc == field and f"{name} reports its error relative to {field}, which is 0" in msg


# --- warnings ------------------------------------------------------------------------------------
def test_attraction_without_contact_repulsion_warns(tmp_path, capsys):
    vdw = {"kind": "van_der_waals", "hamaker": 1e-22, "cutoff": 4e-10}
    with pytest.warns(SceneWarning, match="van_der_waals attracts and no model repels at contact"):
        load_scene(with_(DRY, "interactions", [vdw]))
    with pytest.warns(SceneWarning, match="dlvo attracts"):
        load_scene(with_(DRY, "interactions", [DLVO]))
    p = write(tmp_path, with_(DRY, "interactions", [vdw]))
    code, text = run_cli(capsys, "validate", str(p))
    assert code == 0 and "warning: interactions: van_der_waals attracts" in text
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        load_scene(with_(DRY, "interactions", [SPRING, vdw]))  # a contact model: no warning
        lub = {"kind": "lubrication", "viscosity": 1e-3, "inner_cutoff": 1e-8, "outer_range": 1e-7}
        load_scene(with_(DRY, "interactions", [lub]))  # not attractive


# --- plugins -------------------------------------------------------------------------------------
BAD_PLUGINS = '''
from typing import Literal
import numpy as np
from numba import njit
from ibmflow.config.base import Model
from ibmflow.interactions.base import Interaction, stiffness_dt


@njit
def linear_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    if h >= 0.0:
        return 0.0, 0.0, 0.0
    f = -p[0] * h
    return f * nx, f * ny, f * nz


@njit
def raising_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    if h < 0.0:
        raise ValueError("overlap not handled")
    return 0.0, 0.0, 0.0


def not_compiled(x):
    return x


@njit
def uncompilable_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    return not_compiled(p), 0.0, 0.0


@njit
def nan_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    return np.nan, 0.0, 0.0


@njit
def sticky_pair(p, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, c):
    return -1e-12 * nx, -1e-12 * ny, -1e-12 * nz


def _params(name):
    return type("Params", (Model,), {"__annotations__": {"kind": Literal[name], "stiffness": float},
                                     "kind": name, "stiffness": 1.0})


class Linear(Interaction):
    Params = _params("linear")
    pair = linear_pair

    @staticmethod
    def pack(params):
        return np.array([params.stiffness])

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        return stiffness_dt(params.stiffness, meff, steps_per_contact)


class BadPack(Linear):
    Params = _params("bad_pack")

    @staticmethod
    def pack(params):
        return np.array([params.stiffness / 0.0])


class BadMaxDt(Linear):
    Params = _params("bad_max_dt")

    @staticmethod
    def max_dt(params, meff, reff, steps_per_contact):
        raise RuntimeError("no step for you")


class BadPair(Linear):
    Params = _params("bad_pair")
    pair = raising_pair


class NoCompile(Linear):
    Params = _params("no_compile")
    pair = uncompilable_pair


class NanPair(Linear):
    Params = _params("nan_pair")
    pair = nan_pair


class Sticky(Linear):
    Params = _params("sticky")
    pair = sticky_pair
'''
KINDS = {"linear": "Linear", "bad_pack": "BadPack", "bad_max_dt": "BadMaxDt",
         "bad_pair": "BadPair", "no_compile": "NoCompile", "nan_pair": "NanPair",
         "sticky": "Sticky"}


@pytest.fixture
def bad_plugins(tmp_path, monkeypatch):
    monkeypatch.delenv("IBMFLOW_DISABLE_PLUGIN_AUTOLOAD", raising=False)
    monkeypatch.syspath_prepend(str(tmp_path))
    (tmp_path / "fake_bad_plugins.py").write_text(BAD_PLUGINS)
    dist = tmp_path / "fake_bad_plugins-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-bad-plugins\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[ibmflow.interactions]\n" + "".join(
        f"{k} = fake_bad_plugins:{v}\n" for k, v in KINDS.items()))
    reg = REGISTRIES["interactions"]
    reg.refresh()
    yield reg
    reg.refresh()


@pytest.mark.parametrize("kind, what, error", [
    ("bad_pack", "pack()", "ZeroDivisionError: float division by zero"),
    ("bad_max_dt", "max_dt()", "RuntimeError: no step for you"),
    ("bad_pair", "pair function (at gap", "ValueError: overlap not handled"),
    ("no_compile", "pair function (numba compile)", "TypingError"),
    ("nan_pair", "pair function", "non-finite force"),
])
def test_failing_plugin_is_named_with_its_package(bad_plugins, tmp_path, capsys, kind, what, error):
    p = write(tmp_path, with_(DRY, "interactions", [{"kind": kind}]))
    code, text = run_cli(capsys, "validate", str(p))
    assert code == 2
    assert f"interactions.0: plugin {kind} from package fake-bad-plugins failed in {what}" in text
    assert error in text
    out = tmp_path / "out"
    code, text = run_cli(capsys, "run", str(p), "--out", str(out))
    assert code == 2 and "fake-bad-plugins" in text and not out.exists()


def test_working_plugin_passes_and_plugin_forces_are_judged(bad_plugins, tmp_path, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("error", SceneWarning)
        load_scene(with_(DRY, "interactions", [{"kind": "linear"}]))  # repels at contact
    with pytest.warns(SceneWarning, match="sticky attracts"):
        load_scene(with_(DRY, "interactions", [{"kind": "sticky"}]))


def test_dem_solver_names_a_failing_plugin(bad_plugins):
    from ibmflow.dem import DemSolver
    from ibmflow.particles import ParticleState

    s = ParticleState(np.array([[1e-6, 1e-6, 1e-6]]), np.zeros((1, 3)), np.zeros((1, 3)), [5e-7],
                      [2500.0], [0])
    params = bad_plugins.get("bad_pack").Params()
    with pytest.raises(PluginError, match=r"plugin bad_pack from package fake-bad-plugins failed "
                                          r"in pack\(\): ZeroDivisionError"):
        DemSolver(s, [params], [4e-6] * 3, [True] * 3)
