"""Base model and SI quantity types shared by every configuration section.

Values are SI floats. At the edge a string with a unit is accepted ("12 um", "1.002 mPa s",
"0.998 g/cm^3"); it is converted to SI and checked for the dimension the field expects. Float
fields stay in pydantic's lax mode on purpose: PyYAML (YAML 1.1) reads ``1e-6`` as a string.
"""

from __future__ import annotations

import math
import re
from decimal import Decimal
from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, ValidationError,
                      WithJsonSchema, model_validator)
from pydantic_core import InitErrorDetails, PydanticCustomError

__all__ = [
    "Model",
    "Length",
    "Time",
    "Velocity",
    "Density",
    "Viscosity",
    "PressureGradient",
    "Mass",
    "Force",
    "Stiffness",
    "Energy",
    "AngularVelocity",
    "Acceleration",
    "Dimensionless",
    "parse_quantity",
    "UNITS",
]


class Model(BaseModel):
    """Every configuration model forbids unknown keys, so a misspelt key is an error; float
    fields refuse inf and NaN; a boolean is accepted only where the field is a boolean, and a
    boolean field takes only true or false (not 1, 0 or "yes")."""

    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True,
                              allow_inf_nan=False)

    @model_validator(mode="wrap")
    @classmethod
    def _strict_booleans(cls, data: Any, handler: Any) -> Any:
        bad = _boolean_errors(cls, data)
        if not bad:
            return handler(data)
        both = bad
        try:
            handler(data)
        except ValidationError as exc:  # report the other errors of this section too
            keys = {b["loc"][0] for b in bad}
            both = bad + [e for e in exc.errors(include_url=False)
                          if not e["loc"] or e["loc"][0] not in keys]
        try:
            error = ValidationError.from_exception_data(cls.__name__, both)
        except (TypeError, KeyError, ValueError):
            error = ValidationError.from_exception_data(cls.__name__, bad)
        raise error


_KINDS: dict[tuple[type, str], set[str]] = {}


def _boolean_errors(cls: type[BaseModel], data: Any) -> list:
    if not isinstance(data, dict):
        return []
    bad = []
    for key, value in data.items():
        field = cls.model_fields.get(key) if isinstance(key, str) else None
        if field is None or value is None:
            continue
        kinds = _KINDS.get((cls, key))
        if kinds is None:
            kinds = _KINDS[(cls, key)] = _leaf_kinds(field.annotation)
        loc: tuple = (key,)
        if kinds == {"bool"} and not isinstance(value, bool):
            msg = "expected true or false"
        elif "bool" not in kinds and "number" in kinds and isinstance(value, bool):
            msg = "expected a number, not a boolean"
        elif "bool" not in kinds and "number" in kinds and isinstance(value, (list, tuple)) \
                and any(isinstance(v, bool) for v in value):
            i = next(i for i, v in enumerate(value) if isinstance(v, bool))
            msg, loc, value = "expected a number, not a boolean", (key, i), value[i]
        else:
            continue
        bad.append(InitErrorDetails(type=PydanticCustomError("strict_boolean", msg),
                                    loc=loc, input=value))
    return bad


def _leaf_kinds(tp: Any) -> set[str]:
    """'bool', 'number', 'other' for the leaf types of an annotation (through unions,
    Annotated, tuples and lists)."""
    if tp is bool:
        return {"bool"}
    if tp in (int, float):
        return {"number"}
    if tp is Any:
        return {"bool", "other"}
    origin = get_origin(tp)
    if origin is Literal:
        return {"bool" if isinstance(a, bool) else "other" for a in get_args(tp)}
    if origin is Annotated:
        return _leaf_kinds(get_args(tp)[0])
    args = [a for a in get_args(tp) if a is not type(None) and a is not Ellipsis]
    if args and origin is not dict:
        return set().union(*(_leaf_kinds(a) for a in args))
    return {"other"}


_PREFIX = {"": 1.0, "k": 1e3, "c": 1e-2, "m": 1e-3, "u": 1e-6, "µ": 1e-6, "n": 1e-9, "p": 1e-12,
           "f": 1e-15, "z": 1e-21}

# Base units per dimension, as (symbol, factor to SI). Prefixes apply to the first symbol.
_BASE: dict[str, list[tuple[str, float]]] = {
    "length": [("m", 1.0)],
    "time": [("s", 1.0)],
    "mass": [("g", 1e-3), ("kg", 1.0)],
    "velocity": [("m/s", 1.0)],
    "density": [("kg/m^3", 1.0), ("g/cm^3", 1e3), ("kg/m3", 1.0), ("g/cm3", 1e3)],
    "viscosity": [("Pa s", 1.0), ("Pa*s", 1.0), ("Pa.s", 1.0), ("P", 0.1)],
    "pressure_gradient": [("Pa/m", 1.0)],
    "force": [("N", 1.0)],
    "stiffness": [("N/m", 1.0)],
    "energy": [("J", 1.0)],
    "frequency": [("1/s", 1.0), ("Hz", 1.0), ("s^-1", 1.0), ("rad/s", 1.0)],
    "acceleration": [("m/s^2", 1.0)],
    "dimensionless": [("", 1.0)],
}
UNITS = {dim: [sym for sym, _ in syms] for dim, syms in _BASE.items()}

_NUMBER = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_QUANTITY = re.compile(rf"^\s*({_NUMBER})\s*(.*?)\s*$")


def _unit_factor(unit: str, dimension: str) -> float | None:
    unit = unit.replace("μ", "µ")
    for sym, factor in _BASE[dimension]:
        if unit == sym:
            return factor
        for pre, pfac in _PREFIX.items():
            if pre and unit == pre + sym:
                return float(Decimal(repr(pfac)) * Decimal(repr(factor)))
    return None


def parse_quantity(value: Any, dimension: str) -> Any:
    """Turn ``"12 um"`` into ``1.2e-05``; numbers and non-strings pass through unchanged."""
    if not isinstance(value, str):
        return value
    m = _QUANTITY.match(value)
    if not m:
        raise ValueError(f"expected a number or 'number unit' for a {dimension}, got {value!r}")
    number, unit = m.group(1), m.group(2)
    if unit == "":
        return float(number)  # a bare number is SI
    factor = _unit_factor(unit, dimension)
    if factor is None:
        allowed = ", ".join(repr(s) for s in UNITS[dimension] if s) or "no unit"
        raise ValueError(
            f"unit {unit!r} is not a {dimension}; allowed: {allowed} (SI prefixes k, c, m, u, n, p, f, z)"
        )
    # decimal arithmetic, so "10 um" is exactly the double nearest 1e-5
    return float(Decimal(number) * Decimal(repr(factor)))


def _finite(v: float) -> float:
    if not math.isfinite(v):
        raise ValueError("must be a finite number")
    return v


def _quantity(dimension: str, unit: str) -> Any:
    pattern = rf"^\s*{_NUMBER}\s*\S*.*$"
    schema = {"anyOf": [{"type": "number"}, {"type": "string", "pattern": pattern}],
              "units": unit}
    return Annotated[
        float,
        AfterValidator(_finite),
        BeforeValidator(lambda v: parse_quantity(v, dimension)),
        WithJsonSchema(schema),
    ]


Length = _quantity("length", "m")
Time = _quantity("time", "s")
Mass = _quantity("mass", "kg")
Velocity = _quantity("velocity", "m/s")
Density = _quantity("density", "kg/m^3")
Viscosity = _quantity("viscosity", "Pa s")
PressureGradient = _quantity("pressure_gradient", "Pa/m")
Force = _quantity("force", "N")
Stiffness = _quantity("stiffness", "N/m")
Energy = _quantity("energy", "J")
AngularVelocity = _quantity("frequency", "1/s")
Acceleration = _quantity("acceleration", "m/s^2")
Dimensionless = _quantity("dimensionless", "1")
