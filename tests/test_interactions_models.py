"""Every registered interaction model (built-ins and installed plugins): the contract, by loop."""

import math

import numpy as np
import pytest
from pydantic import ValidationError

from ibmflow.registry import REGISTRIES

# Seed glass spheres (SEED.md ch. 6): d = 1 um, rho = 2500 kg/m^3
R = 0.5e-6
M = 4 / 3 * math.pi * R**3 * 2500.0

EXAMPLE_PARAMS = {
    "spring_dashpot": dict(normal_stiffness=1.0, restitution=0.9, friction=0.3),
    "van_der_waals": dict(hamaker=1e-22, cutoff=4e-10, outer_range=50e-9),
    "dlvo": dict(hamaker=1e-20, cutoff=4e-10, outer_range=100e-9, surface_potential=0.05,
                 ionic_strength=1e-3),
    "lubrication": dict(viscosity=8.5e-3, inner_cutoff=5e-9, outer_range=50e-9),
    "hertz_mindlin": dict(youngs_modulus=1e6, poisson_ratio=0.3, restitution=0.9, friction=0.3),
}


def example(name):
    return REGISTRIES["interactions"].get(name).Params(**EXAMPLE_PARAMS[name])


@pytest.fixture(params=[n for n in REGISTRIES["interactions"].names() if n in EXAMPLE_PARAMS])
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
    h = -1e-10 if name in ("spring_dashpot", "hertz_mindlin") else 2e-9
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
        cls.Params(**{**EXAMPLE_PARAMS[name], field: value})


def test_lubrication_requires_viscosity():
    cls = REGISTRIES["interactions"].get("lubrication")
    args = dict(EXAMPLE_PARAMS["lubrication"])
    del args["viscosity"]
    with pytest.raises(ValidationError, match="viscosity"):
        cls.Params(**args)


def test_unit_strings_and_yaml_floats():
    cls = REGISTRIES["interactions"].get("van_der_waals")
    p = cls.Params(hamaker="0.1 zJ", cutoff="0.4 nm", outer_range="1e-8")
    assert p.hamaker == pytest.approx(1e-22, rel=1e-15)
    assert p.cutoff == pytest.approx(4e-10, rel=1e-15)
    assert p.outer_range == 1e-8
