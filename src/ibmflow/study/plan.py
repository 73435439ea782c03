"""The points of a study: parameter values, the scene each resolves to (its ``--set`` overrides and
derived values) and the hash that names its folder; the records of points and searches."""

from __future__ import annotations

import hashlib
import json
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from ibmflow.compare import _MISSING, _cell, lookup
from ibmflow.config.loader import ConfigError, load_scene
from ibmflow.runner import run_time
from ibmflow.study.config import Study, is_scene_key
from ibmflow.study.expr import ExprError

FINAL = ("ok", "invalid", "unstable", "failed")  # kept on resume (--retry-failed: only ok)
RESULT = "result.json"


class StudyError(ValueError):
    pass


def scene_value(value: Any) -> str:
    """A value as YAML for ``--set`` (floats keep every digit and read back as floats)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10**9, allow_unicode=True)
    if text.endswith("\n...\n"):
        text = text[:-5]
    return text.strip()


def describe_point(params: dict) -> str:
    return ", ".join(f"{k}={_cell(v)}" for k, v in params.items()) or "(base scene)"


@dataclass
class Point:
    params: dict[str, Any]
    derived: dict[str, float]
    sets: list[str]
    hash: str
    folder: Path
    order: tuple
    origins: list[str] = field(default_factory=list)
    status: str = "pending"
    message: str = ""
    summary: dict = field(default_factory=dict)
    threads: int | None = None
    cached: bool = False
    requested: bool = False
    done: threading.Event = field(default_factory=threading.Event)

    def metric(self, path: str):
        if not self.summary:
            return _MISSING
        if path == "run_time_s":
            return run_time(self.summary)
        return lookup(self.summary, path)[0]


@dataclass
class SearchResult:
    combo: dict[str, Any]
    order: int
    status: str = "pending"
    root: float | None = None
    metric: float | None = None
    runs: int = 0
    message: str = ""


@dataclass
class StudyResult:
    points: list[Point]
    searches: list[SearchResult]
    ran: int
    interrupted: bool
    figures: list[Path]


def sign_change(values: dict[float, float]) -> tuple[float, float] | None:
    """The first pair of neighbouring abscissae, in increasing order, whose values change sign
    (the narrowest bracket the known values give), or None."""
    xs = sorted(values)
    for x0, x1 in zip(xs, xs[1:]):
        if values[x0] * values[x1] <= 0.0:
            return x0, x1
    return None


def bracket_note(values: dict[float, float], along: str) -> str:
    """Where the known values still bracket the root, and the secant's estimate there."""
    pair = sign_change(values)
    if pair is None:
        return ""
    (x0, x1), (f0, f1) = pair, (values[pair[0]], values[pair[1]])
    est = x0 - f0 * (x1 - x0) / (f1 - f0) if f1 != f0 else 0.5 * (x0 + x1)
    return f"; the root lies in {along} = [{x0:.6g}, {x1:.6g}], linear estimate {est:.6g}"


class StopStudy(Exception):
    pass


class RootFound(Exception):
    def __init__(self, x: float):
        self.x = x


class PointEnded(Exception):
    def __init__(self, status: str, message: str):
        self.status, self.message = status, message


class Planner:
    """Turns parameter values into points: overrides, derived values, the scene and its hash."""

    def __init__(self, path: Path, study: Study, exprs, constants):
        from ibmflow import __version__

        self.version = __version__
        self.study, self.exprs, self.constants = study, exprs, constants
        self.base = (path.parent / study.scene).resolve()
        self.sets = [f"{k}={scene_value(v)}" for k, v in study.set.items()]
        load_scene(self.base, self.sets)  # the base scene with set: (ConfigError names the field)

    def resolve(self, params: dict[str, Any]) -> tuple[list[str], dict[str, float], str]:
        sets = self.sets + [f"{k}={scene_value(v)}" for k, v in params.items() if is_scene_key(k)]
        derived: dict[str, float] = {}
        inter: list = []

        def look(name: str) -> float:
            if name in derived:
                return derived[name]
            if name in self.constants:
                return self.constants[name]
            if name in params and not is_scene_key(name):
                return float(params[name])
            if not inter:  # scene keys: the scene with set: and the varied values, in SI
                try:
                    inter.append(load_scene(self.base, sets).model_dump(mode="json"))
                except ConfigError as exc:
                    raise ConfigError(exc.errors, f"{exc.source} at {describe_point(params)} (before "
                                                  f"derive)") from None
            v, why = lookup(inter[0], name)
            if v is _MISSING:
                raise ExprError(f"{name}: not in the scene ({why})")
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ExprError(f"{name} is {_cell(v)!r}, not a number")
            return float(v)

        for key, e in self.exprs.items():
            try:
                value = e.evaluate(look)
            except ExprError as exc:
                raise ConfigError([(f"derive.{key}", f"{exc} (at {describe_point(params)})")],
                                  "study") from None
            derived[key] = value
            if is_scene_key(key):
                sets.append(f"{key}={scene_value(value)}")
        try:
            scene = load_scene(self.base, sets)
        except ConfigError as exc:
            raise ConfigError(exc.errors, f"{exc.source} at {describe_point(params)}") from None
        text = json.dumps({"scene": scene.model_dump(mode="json"), "ibmflow": self.version},
                          sort_keys=True, separators=(",", ":"))
        return sets, derived, hashlib.sha256(text.encode()).hexdigest()[:16]
