"""The study file: a base scene, what to vary and derive, the metrics, a search, the figures.

Validated like a scene (pydantic, unknown keys refused, every error named by its field path);
the cross-references between sections (names in expressions, metrics of the search and the
figures) are checked after the models. docs/study.md describes every key.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BeforeValidator, Field, ValidationError, model_validator

from ibmflow.config.base import UNITS, Model, parse_quantity
from ibmflow.config.loader import ConfigError, _errors
from ibmflow.config.yamlsafe import SceneYAMLError, load_text, read_text
from ibmflow.study.expr import FUNCTIONS, RESERVED, Expr, ExprError, parse

__all__ = ["Study", "Grid", "Search", "Figure", "load_study", "FIXED_COLUMNS", "NUMERIC_COLUMNS",
           "is_scene_key"]

# columns every row has besides the parameters, derived values and metrics
FIXED_COLUMNS = ("status", "message", "run_time_s", "wall_time_s", "steps", "cells", "threads",
                 "ns_per_cell_step", "origin", "cached", "hash", "folder")
NUMERIC_COLUMNS = ("run_time_s", "wall_time_s", "steps", "threads", "ns_per_cell_step")
_IDENT = re.compile(r"^[A-Za-z_]\w*$")


class Grid(Model):
    """Evenly spaced values from start to stop, both included (``scale: log``: geometric)."""

    start: float
    stop: float
    num: int = Field(ge=1, le=10_000, description="how many values")
    scale: Literal["linear", "log"] = "linear"

    @model_validator(mode="after")
    def _check(self) -> "Grid":
        if self.scale == "log" and (self.start <= 0 or self.stop <= 0):
            raise ValueError("a log grid needs start and stop > 0")
        if self.num == 1 and self.start != self.stop:
            raise ValueError("num: 1 needs start == stop (or give a list)")
        return self

    def values(self) -> list[float]:
        if self.num == 1:
            return [self.start]
        out = []
        for i in range(self.num):
            f = i / (self.num - 1)
            if self.scale == "log":
                v = math.exp(math.log(self.start) + f * (math.log(self.stop) - math.log(self.start)))
            else:
                v = self.start + f * (self.stop - self.start)
            out.append(float(f"{v:.12g}"))  # 0.3, not 0.30000000000000004
        out[0], out[-1] = self.start, self.stop
        return out


_YAML11_FLOAT = re.compile(r"^[-+]?(?:\d+\.?\d*|\.\d+)[eE][-+]?\d+$")


def _numbers(v: Any) -> Any:
    """``1e-6`` and ``1.0e4``, which YAML 1.1 reads as text, as the numbers they are."""
    if isinstance(v, list):
        return [float(x) if isinstance(x, str) and _YAML11_FLOAT.match(x.strip()) else x for x in v]
    return v


Values = Annotated[Union[Grid, list[Any]], BeforeValidator(_numbers)]


class Search(Model):
    """The root of ``metric - target`` along one parameter, within a bracket, by Brent's method,
    for each combination of the other varied parameters."""

    metric: str = Field(description="a name under metrics")
    along: str = Field(description="the parameter searched (a scene key or a symbol)")
    bracket: tuple[float, float] = Field(description="the interval; the metric must change sign in it")
    target: float = 0.0
    tolerance: float | None = Field(None, gt=0, description="on the parameter (default: bracket "
                                                             "width x 1e-3)")
    metric_tolerance: float = Field(0.0, ge=0, description="|metric - target| at or below it ends "
                                                            "the search")
    max_runs: int = Field(12, ge=3, le=1000, description="runs per search, the bracket included")

    @model_validator(mode="after")
    def _check(self) -> "Search":
        if self.bracket[0] == self.bracket[1]:
            raise ValueError("the bracket's ends must differ")
        return self

    @property
    def xtol(self) -> float:
        a, b = self.bracket
        return self.tolerance if self.tolerance is not None else abs(b - a) * 1e-3


class Figure(Model):
    """A metric (y) against a parameter (x), one line per value of ``lines``."""

    x: str
    y: str = Field(description="a metric, a numeric column such as run_time_s, or root (the search)")
    lines: str | list[str] | None = Field(None, description="one line per value of these parameters")
    error: str | None = Field(None, description="a metric drawn as error bars (e.g. a std)")
    name: str | None = Field(None, pattern=r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$",
                             description="file name without .png (default y_vs_x)")
    title: str | None = None
    logx: bool = False
    logy: bool = False

    @property
    def line_keys(self) -> list[str]:
        return [] if self.lines is None else [self.lines] if isinstance(self.lines, str) else list(self.lines)

    @property
    def stem(self) -> str:
        if self.name:
            return self.name
        return re.sub(r"[^A-Za-z0-9_.-]", "_", f"{self.y}_vs_{self.x}")


class Study(Model):
    name: str | None = None
    description: str | None = None
    scene: str = Field(description="the base scene, a path relative to the study file")
    set: dict[str, Any] = Field(default_factory=dict,
                                description="dotted scene key: value, for every run")
    constants: dict[str, float | str] = Field(default_factory=dict,
                                              description="named numbers for expressions (SI, or "
                                                          "a number with a unit)")
    vary: dict[str, Values] = Field(default_factory=dict,
                                    description="parameter: list of values or {start, stop, num}; "
                                                "runs are the product")
    derive: dict[str, str] = Field(default_factory=dict,
                                   description="key: expression, evaluated in order for each run")
    metrics: dict[str, str] = Field(default_factory=dict,
                                    description="column: dotted path into summary.json")
    search: Search | None = None
    figures: list[Figure] = Field(default_factory=list)
    timeout: float | None = Field(None, gt=0, description="seconds allowed per run")


def is_scene_key(name: str) -> bool:
    """A dotted key, or the name of a scene section, is set in the scene; other names (``Re``)
    are symbols for the expressions."""
    from ibmflow.config.scene import scene_model

    return "." in name or name in scene_model().model_fields


def _quantity(value: float | str) -> float:
    if not isinstance(value, str):
        return float(value)
    for dim in UNITS:
        try:
            return float(parse_quantity(value, dim))
        except ValueError:
            continue
    raise ValueError(f"expected a number or 'number unit' (e.g. '10 um'), got {value!r}")


def _key_error(name: str, what: str) -> str | None:
    if not name or any(part.strip() == "" or part != part.strip() for part in name.split(".")):
        return f"{what} {name!r} is not a dotted key such as fluid.viscosity or a name such as Re"
    if not is_scene_key(name) and not _IDENT.match(name):
        return f"{what} {name!r} is neither a scene key nor a name (letters, digits, _)"
    if name in RESERVED or name in FUNCTIONS:
        return f"{name!r} is reserved in expressions; choose another name"
    return None


def cross_check(study: Study) -> tuple[list[tuple[str, str]], dict[str, Expr], dict[str, float]]:
    """Errors (field path, message), the parsed derive expressions and the constants in SI."""
    errors: list[tuple[str, str]] = []
    constants: dict[str, float] = {}
    for name, value in study.constants.items():
        if not _IDENT.match(name) or is_scene_key(name) or name in RESERVED or name in FUNCTIONS:
            errors.append((f"constants.{name}", "a constant is a name (letters, digits, _) that is "
                                                "no scene section, function or pi/e"))
            continue
        try:
            constants[name] = _quantity(value)
        except ValueError as exc:
            errors.append((f"constants.{name}", str(exc)))
    for key in study.set:
        if not key or not is_scene_key(key) or any(p == "" for p in key.split(".")):
            errors.append((f"set.{key}", "expected a scene key such as domain.cells or "
                                         "fluid.viscosity"))
    for name, values in study.vary.items():
        why = _key_error(name, "parameter")
        if why:
            errors.append((f"vary.{name}", why))
        if isinstance(values, list):
            if not values:
                errors.append((f"vary.{name}", "give at least one value"))
            seen = []
            for v in values:
                if v in seen:
                    errors.append((f"vary.{name}", f"the value {v!r} is given twice"))
                seen.append(v)
            if not is_scene_key(name) and any(isinstance(v, bool) or not isinstance(v, (int, float))
                                              for v in values):
                errors.append((f"vary.{name}", f"{name} is a symbol for expressions, so its values "
                                               f"must be numbers"))
        if name in constants:
            errors.append((f"vary.{name}", f"{name} is also a constant"))
    params = list(study.vary)
    s = study.search
    if s is not None:
        why = _key_error(s.along, "search.along")
        if why:
            errors.append(("search.along", why))
        if s.along in constants:
            errors.append(("search.along", f"{s.along} is a constant"))
        if s.metric not in study.metrics:
            errors.append(("search.metric", f"{s.metric!r} is not a metric; metrics: "
                                            f"{', '.join(study.metrics) or '(none)'}"))
        if s.along not in params:
            params.append(s.along)
    exprs: dict[str, Expr] = {}
    known = set(constants) | set(params)
    for key, text in study.derive.items():
        why = _key_error(key, "derived key")
        if why:
            errors.append((f"derive.{key}", why))
            continue
        if key in params or key in constants:
            errors.append((f"derive.{key}", f"{key} is already a parameter or constant"))
            continue
        try:
            e = parse(text)
        except ExprError as exc:
            errors.append((f"derive.{key}", f"{text!r}: {exc}"))
            continue
        for n in e.names:
            if n == key:
                errors.append((f"derive.{key}", f"{key} is defined by itself"))
            elif n in study.derive and n not in known:
                errors.append((f"derive.{key}", f"{n} is derived after {key}; order derive so that "
                                                f"each uses only what comes before it"))
            elif n not in known and not is_scene_key(n):
                errors.append((f"derive.{key}", f"unknown name {n!r}: not a constant, parameter, "
                                                f"earlier derived value or scene key (names: "
                                                f"{', '.join(sorted(known)) or '(none)'})"))
        exprs[key] = e
        known.add(key)
    columns = set(params) | set(study.derive)
    for name, path in study.metrics.items():
        if not name or name in columns or name in FIXED_COLUMNS:
            errors.append((f"metrics.{name}", f"{name!r} is already a column (a parameter, a "
                                              f"derived value or one of {', '.join(FIXED_COLUMNS)})"))
        if not path.strip() or any(part.strip() == "" for part in path.split(".")):
            errors.append((f"metrics.{name}", f"expected a dotted path into summary.json such as "
                                              f"diagnostics.kinetic_energy, got {path!r}"))
    ys = set(study.metrics) | set(NUMERIC_COLUMNS) | ({"root"} if s is not None else set())
    for i, f in enumerate(study.figures):
        if f.y == "root":
            if s is None:
                errors.append((f"figures.{i}.y", "root is the search's result; the study has no "
                                                 "search"))
            elif f.x not in study.vary or f.x == s.along:
                errors.append((f"figures.{i}.x", f"a root figure's x is a varied parameter other "
                                                 f"than {s.along}"))
        elif f.x not in columns:
            errors.append((f"figures.{i}.x", f"{f.x!r} is not a parameter; parameters: "
                                             f"{', '.join(params + list(study.derive)) or '(none)'}"))
        if f.y not in ys:
            errors.append((f"figures.{i}.y", f"{f.y!r} is not a metric; allowed: "
                                             f"{', '.join(sorted(ys))}"))
        for k in f.line_keys:
            if k not in columns or k == f.x:
                errors.append((f"figures.{i}.lines", f"{k!r} is not a parameter other than x"))
        if f.error is not None and (f.error not in study.metrics or f.y == "root"):
            errors.append((f"figures.{i}.error", f"{f.error!r} is not a metric"))
    stems = [f.stem for f in study.figures]
    for i, stem in enumerate(stems):
        if stem in stems[:i]:
            errors.append((f"figures.{i}.name", f"another figure is also named {stem}.png"))
    return errors, exprs, constants


def load_study(path: str | Path) -> tuple[Study, dict[str, Expr], dict[str, float]]:
    """The validated study, its derive expressions and constants; ConfigError names each field."""
    p = Path(path)
    try:
        data = load_text(read_text(p), str(p))
    except SceneYAMLError as exc:
        raise ConfigError([(exc.loc, exc.message)], str(p)) from None
    if not isinstance(data, dict):
        raise ConfigError([("", f"a study is a mapping of sections (scene, vary, metrics, ...), "
                                f"got {type(data).__name__}")], str(p))
    try:
        study = Study.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_errors(data, exc, Study), str(p)) from None
    errors, exprs, constants = cross_check(study)
    if errors:
        raise ConfigError(errors, str(p))
    return study, exprs, constants
