"""Every registered interaction model (built-ins and installed plugins): the contract, by loop.

Each model supplies its own ``example`` parameters, so a new model or plugin gets these tests with
no edit here (test_a_temporary_plugin_gets_the_contract_tests)."""

import math
import os
import subprocess
import sys

import numpy as np
import pytest
from pydantic import ValidationError

from ibmflow.registry import REGISTRIES

# Seed glass spheres (SEED.md ch. 6): d = 1 um, rho = 2500 kg/m^3
R = 0.5e-6
M = 4 / 3 * math.pi * R**3 * 2500.0

NAMES = REGISTRIES["interactions"].names()


def example(name):
    cls = REGISTRIES["interactions"].get(name)
    assert isinstance(getattr(cls, "example", None), dict), \
        f"{name} supplies no example parameters (a dict attribute 'example')"
    return cls.Params(**cls.example)


@pytest.fixture(params=NAMES)
def model(request):
    return request.param, REGISTRIES["interactions"].get(request.param)


def call(cls, params, h, n=(1.0, 0.0, 0.0), v=(0.0, 0.0, 0.0), dt=1e-9, hist=None):
    hist = np.zeros((1, max(cls.history_size, 1))) if hist is None else hist
    return np.array(cls.pair(cls.pack(params), h, *n, *v, R / 2, M / 2, dt, hist, 0, 0))


def test_builtins_registered():
    names = REGISTRIES["interactions"].names()
    for name in ("spring_dashpot", "van_der_waals", "dlvo", "lubrication"):
        assert name in names


def test_contract(model):
    name, cls = model
    p = example(name)
    assert p.kind == name
    packed = cls.pack(p)
    assert packed.dtype == np.float64 and packed.ndim == 1
    assert cls.reach(p, R) >= 0.0
    assert cls.max_dt(p, M / 2, R / 2, 20) > 0.0
    # nothing beyond the reach, even when approaching
    far = cls.reach(p, R) * 1.5 + 1e-7
    assert np.all(call(cls, p, far, v=(-1e-3, 0, 0)) == 0.0)


def test_force_along_normal_and_frame_independent(model):
    # central, head-on: the force is parallel to n and turns with it
    name, cls = model
    p = example(name)
    # a long-range model acts at a gap, a contact model at an overlap
    h = 2e-9 if np.any(call(cls, p, 2e-9, v=(-1e-3, 0, 0)) != 0.0) else -1e-10
    f1 = call(cls, p, h, n=(1, 0, 0), v=(-1e-3, 0, 0))
    f2 = call(cls, p, h, n=(0, 0, -1), v=(0, 0, 1e-3))
    assert f1[1] == f1[2] == 0.0
    assert np.isclose(f2[2], -f1[0], rtol=1e-14, atol=0)


def test_round_trip_json_schema(model):
    name, cls = model
    p = example(name)
    assert cls.Params.model_validate_json(p.model_dump_json()) == p
    assert "kind" in cls.Params.model_json_schema()["properties"]


def test_unknown_kind_names_the_registered_ones():
    with pytest.raises(KeyError, match="unknown interactions kind 'hooke'.*spring_dashpot"):
        REGISTRIES["interactions"].get("hooke")


@pytest.mark.parametrize("name, field, value", [
    ("spring_dashpot", "normal_stiffness", -1.0),
    ("spring_dashpot", "restitution", 0.0),
    ("spring_dashpot", "restitution", 1.5),
    ("spring_dashpot", "friction", -0.1),
    ("van_der_waals", "hamaker", -1e-21),
    ("van_der_waals", "cutoff", 1e-6),  # larger than the outer range
    ("dlvo", "cutoff", 1e-6),
    ("lubrication", "inner_cutoff", 1e-6),
    ("lubrication", "viscosity", 0.0),
])
def test_bad_input_names_the_field(name, field, value):
    cls = REGISTRIES["interactions"].get(name)
    with pytest.raises(ValidationError, match=field):
        cls.Params(**{**cls.example, field: value})


def test_lubrication_requires_viscosity():
    cls = REGISTRIES["interactions"].get("lubrication")
    args = dict(cls.example)
    del args["viscosity"]
    with pytest.raises(ValidationError, match="viscosity"):
        cls.Params(**args)


def test_unit_strings_and_yaml_floats():
    cls = REGISTRIES["interactions"].get("van_der_waals")
    p = cls.Params(hamaker="0.1 zJ", cutoff="0.4 nm", outer_range="1e-8")
    assert p.hamaker == pytest.approx(1e-22, rel=1e-15)
    assert p.cutoff == pytest.approx(4e-10, rel=1e-15)
    assert p.outer_range == 1e-8


PLUGIN = """
from typing import Literal

import numpy as np
from numba import njit

from ibmflow.config.base import Model
from ibmflow.interactions import Interaction


@njit(cache=False)
def _pair(P, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, off):
    if h >= P[1]:
        return 0.0, 0.0, 0.0
    f = P[0] * (P[1] - h)
    return f * nx, f * ny, f * nz


def soft(name, reach):
    class Soft(Interaction):
        class Params(Model):
            kind: Literal[name] = name
            stiffness: float = 1e-3
            range: float = 1e-6

        example = dict(stiffness=1e-3, range=1e-6)
        history_size = 0
        pair = staticmethod(_pair)

        @staticmethod
        def pack(params):
            return np.array([params.stiffness, params.range])

        @staticmethod
        def reach(params, rmax):
            return reach * params.range

        @staticmethod
        def max_dt(params, meff, reff, steps_per_contact):
            return 1e-3

    return Soft


Good = soft("soft_good", 1.0)
Short = soft("soft_short", 0.5)  # its reach is half its range: a force beyond the reach
"""


def test_a_temporary_plugin_gets_the_contract_tests(tmp_path):
    # two interaction plugins installed for this test only (entry points of a fake
    # distribution): this file's tests run on them with no edit to it; the one with a reach
    # shorter than its range fails its contract test, the other passes all of them
    (tmp_path / "soft_plugin_test.py").write_text(PLUGIN)
    dist = tmp_path / "soft_plugin_test-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: soft-plugin-test\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[ibmflow.interactions]\n"
                                           "soft_good = soft_plugin_test:Good\n"
                                           "soft_short = soft_plugin_test:Short\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(tmp_path)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    env.pop("IBMFLOW_DISABLE_PLUGIN_AUTOLOAD", None)
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-k", "soft_ and not temporary", __file__, "-rA"],
                          capture_output=True, text=True, env=env, timeout=600,
                          cwd=str(tmp_path))
    out = done.stdout + done.stderr
    lines = out.splitlines()
    good = [x for x in lines if "[soft_good]" in x]
    assert good and all(x.startswith("PASSED") for x in good), out[-3000:]
    assert any("test_contract[soft_good]" in x for x in good), out[-3000:]
    assert any(x.startswith("FAILED") and "test_contract[soft_short]" in x for x in lines), \
        out[-3000:]
