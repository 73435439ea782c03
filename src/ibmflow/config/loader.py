"""Load a scene from YAML (or a dict), apply ``--set`` overrides, validate, cross-check.

Every problem is reported as ``field.path: message`` (``file:line:column: message`` for the YAML
itself); validation never ends in a traceback. Input is never expanded or printed whole: aliases
are bounded before the scene is built (``yamlsafe``) and values in messages are cut short.
"""

from __future__ import annotations

import copy
import difflib
import math
import reprlib
import types
import typing
import warnings
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from ibmflow.config.checks import cross_check, scene_warnings
from ibmflow.config.scene import BaseScene, scene_model
from ibmflow.config.yamlsafe import (MAX_DEPTH, MAX_VALUES, SceneYAMLError, load_text,
                                     read_text)

__all__ = ["ConfigError", "SceneWarning", "load_scene", "validate_scene", "apply_override",
           "read_yaml", "scene_warnings"]

MAX_LISTED = 50  # errors printed; the rest are counted


class SceneWarning(UserWarning):
    """A scene that is valid but probably not what was meant."""


class ConfigError(Exception):
    """A scene failed validation; ``errors`` is a list of (field path, message)."""

    def __init__(self, errors: list[tuple[str, str]], source: str = "scene"):
        self.errors = errors
        self.source = source
        super().__init__(self.format())

    def format(self) -> str:
        lines = [f"{self.source}: {len(self.errors)} error(s)"]
        lines += [f"  {loc or '(top level)'}: {msg}" for loc, msg in self.errors[:MAX_LISTED]]
        if len(self.errors) > MAX_LISTED:
            lines.append(f"  ... and {len(self.errors) - MAX_LISTED} more")
        return "\n".join(lines)


def read_yaml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        data = load_text(read_text(p), str(p))
    except SceneYAMLError as exc:
        raise ConfigError([(exc.loc, exc.message)], str(p)) from None
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError([("", f"a scene is a mapping of sections, got {type(data).__name__}")], str(p))
    return data


def apply_override(data: dict[str, Any], assignment: str) -> None:
    """Apply ``a.b.0=value`` (value parsed as YAML) to the raw scene dict in place."""
    if "=" not in assignment:
        raise ConfigError([("--set", f"expected dotted.key=value, got {assignment!r}")])
    key, raw = assignment.split("=", 1)
    parts = key.strip().split(".")
    try:
        value = load_text(raw, f"--set {key.strip()}")
    except SceneYAMLError as exc:
        if not exc.syntax:
            raise ConfigError([(key.strip(), exc.message)]) from None
        value = raw  # not YAML: the text as it is
    node: Any = data
    for i, part in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise ConfigError([(key, f"index {part!r} is not valid for a list of {len(node)}")])
            idx: Any = int(part)
        elif isinstance(node, dict):
            idx = part
        else:
            raise ConfigError([(key, f"{'.'.join(parts[:i])} is not a section")])
        if last:
            node[idx] = value
        else:
            if isinstance(node, dict) and idx not in node:
                node[idx] = {}
            if isinstance(node, dict) and isinstance(node[idx], tuple):
                node[idx] = list(node[idx])
            if isinstance(node, dict) and isinstance(node[idx], str):
                # the short form of a kind-tagged section (``forcing: direct_forcing``)
                node[idx] = {"kind": node[idx]}
            node = node[idx]


_PRIMITIVE_TAGS = {"int", "float", "str", "bool", "none", "list", "dict", "tuple", "set"}


def _is_tag(node: Any, part: Any) -> bool:
    """Whether a location part is a tag pydantic inserts for a union member (not a key)."""
    if not isinstance(part, str) or (isinstance(node, dict) and part in node):
        return False
    # field names are identifiers; pydantic's tags are not ('constrained-float', "literal['auto']")
    return not part.isidentifier() or part in _PRIMITIVE_TAGS or part[:1].isupper()


def _clean(data: Any, loc: tuple) -> tuple[str, int | None]:
    """Dotted field path of a pydantic error location without the tags pydantic inserts, and
    the index in ``loc`` of the first union-member tag (None if the error is in no union)."""
    out: list[str] = []
    node, first_tag = data, None
    for i, part in enumerate(loc):
        if isinstance(node, str) and part == node:
            node = {"kind": node}  # shorthand "periodic" for {kind: periodic}
            continue
        if isinstance(node, dict) and isinstance(part, str) and part not in node \
                and node.get("kind") == part:
            continue  # discriminated-union tag
        if _is_tag(node, part):
            first_tag = i if first_tag is None else first_tag
            continue
        out.append(str(part))
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, (list, tuple)) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            node = None
    return ".".join(out), first_tag


def _loc(data: Any, loc: tuple) -> str:
    """Dotted path of a pydantic error location, without the union tags pydantic inserts."""
    return _clean(data, loc)[0]


_REPR = reprlib.Repr()
_REPR.maxstring = _REPR.maxother = 50
_REPR.maxlist = _REPR.maxtuple = _REPR.maxset = 4
_REPR.maxdict = 3
_REPR.maxlevel = 2
_REPR.maxlong = 24


def _short(value: Any) -> str:
    """A value for a message, cut short (never the whole input)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if value is None:
        return "null"
    try:
        text = _REPR.repr(value)
    except Exception:  # a value whose repr fails is named by its type
        return f"a {type(value).__name__}"
    return text if len(text) <= 80 else text[:76] + " ..."


def _message(err: dict) -> str:
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if err["type"] not in ("missing", "extra_forbidden", "value_error", "union_tag_invalid"):
        msg += f" (got {_short(err.get('input'))})"
    if err["type"] == "extra_forbidden":
        msg = "unknown key (misspelt, or not allowed here)"
    if err["type"] in ("model_type", "model_attributes_type", "dict_type"):
        msg = f"expected a section (a mapping of keys to values) (got {_short(err.get('input'))})"
    return msg


def _describe(err: dict) -> str:
    """What a union member allows, for 'must be A or B'."""
    t, ctx = err["type"], err.get("ctx") or {}
    bounds = {"greater_than": ("gt", ">"), "greater_than_equal": ("ge", ">="),
              "less_than": ("lt", "<"), "less_than_equal": ("le", "<=")}
    if t in bounds:
        key, sign = bounds[t]
        bound = ctx.get(key)
        return f"{sign} {bound:g}" if isinstance(bound, (int, float)) else f"{sign} {bound}"
    if t == "literal_error":
        return str(ctx.get("expected", err["msg"]))
    simple = {"finite_number": "a finite number", "float_type": "a number",
              "float_parsing": "a number", "int_type": "a whole number",
              "int_parsing": "a whole number", "int_from_float": "a whole number",
              "string_type": "a string", "bool_type": "true or false",
              "bool_parsing": "true or false", "list_type": "a list", "tuple_type": "a list",
              "dict_type": "a mapping", "model_type": "a mapping", "model_attributes_type":
              "a mapping", "none_required": "null"}
    if t in simple:
        return simple[t]
    msg = err["msg"]
    for head in ("Value error, ", "Input should be ", "expected "):
        if msg.startswith(head):
            msg = msg[len(head):]
    return msg.split(", got ")[0]


def _unwrap(tp: Any) -> Any:
    while True:
        origin = typing.get_origin(tp)
        if origin is typing.Annotated:
            tp = typing.get_args(tp)[0]
            continue
        if origin in (typing.Union, types.UnionType):
            members = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(members) == 1:
                tp = members[0]
                continue
        return tp


def _step(tp: Any, part: Any) -> tuple[Any, bool]:
    """The type one location part further into ``tp`` (None: unknown), and whether it was a tag."""
    tp = _unwrap(tp)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        field = tp.model_fields.get(part) if isinstance(part, str) else None
        return (field.annotation if field is not None else None), False
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        for member in typing.get_args(tp):
            m = _unwrap(member)
            kind = getattr(m, "model_fields", {}).get("kind")
            if kind is not None and typing.get_args(kind.annotation) == (part,):
                return m, True
        return None, True
    if origin is list and isinstance(part, int):
        return typing.get_args(tp)[0], False
    if origin is tuple and isinstance(part, int):
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return args[0], False
        return (args[part] if part < len(args) else None), False
    return None, False


def _model_at(model: type, loc: tuple) -> type | None:
    """The model class at a raw pydantic location (through discriminated unions)."""
    tp: Any = model
    for part in loc:
        nxt, _ = _step(tp, part)
        if nxt is None:
            return None
        tp = nxt
    tp = _unwrap(tp)
    return tp if isinstance(tp, type) and issubclass(tp, BaseModel) else None


def _unknown_key(model: type, loc: tuple) -> str:
    key = loc[-1] if loc else ""
    parent = _model_at(model, tuple(loc[:-1]))
    if parent is None:
        return "unknown key (misspelt, or not allowed here)"
    allowed = list(parent.model_fields)
    text = f"unknown key {_short(key)}; allowed here: {', '.join(allowed)}"
    near = difflib.get_close_matches(str(key), allowed, n=1, cutoff=0.6)
    return text + (f" (did you mean {near[0]!r}?)" if near else "")


def _errors(data: Any, exc: ValidationError, model: type) -> list[tuple[str, str]]:
    """(field path, message) per problem: pydantic's union-member errors of one field are joined
    into 'must be A or B (got v)'; unknown keys list what is allowed and the nearest."""
    raw = exc.errors(include_url=False)
    items = []
    for e in raw:
        loc, tag = _clean(data, e["loc"])
        items.append((loc, tag, e))
    # a member that failed at its top, where another member of the same union got further, is
    # not the reason (a list given where 'all' or a list is allowed fails inside the list)
    keep = []
    for loc, tag, e in items:
        if tag is not None and tag == len(e["loc"]) - 1:
            site = e["loc"][:tag]
            if any(o is not e and t == tag and o["loc"][:tag] == site and len(o["loc"]) > tag + 1
                   for _, t, o in items):
                continue
        keep.append((loc, tag, e))
    out: list[tuple[str, str]] = []
    groups: dict[str, list[dict]] = {}
    for loc, tag, e in keep:
        if tag is not None and tag == len(e["loc"]) - 1:
            if loc not in groups:
                groups[loc] = []
                out.append((loc, ""))  # placeholder, filled below
            groups[loc].append(e)
            continue
        if e["type"] == "extra_forbidden":
            out.append((loc, _unknown_key(model, e["loc"])))
        else:
            out.append((loc, _message(e)))
    for i, (loc, msg) in enumerate(out):
        if loc in groups and msg == "":
            errs = groups[loc]
            if len(errs) == 1:
                out[i] = (loc, _message(errs[0]))
            else:
                allowed = []
                for e in errs:
                    d = _describe(e)
                    if d not in allowed:
                        allowed.append(d)
                out[i] = (loc, f"must be {' or '.join(allowed)} (got {_short(errs[0].get('input'))})")
    return out


def _non_finite(node: Any, path: str) -> list[tuple[str, str]]:
    """Non-finite floats among the values a scene was given (plugins' models included)."""
    found = []
    if isinstance(node, BaseModel):
        for name in node.model_fields_set:
            found += _non_finite(getattr(node, name, None), f"{path}.{name}" if path else name)
    elif isinstance(node, (list, tuple)):
        for i, v in enumerate(node):
            found += _non_finite(v, f"{path}.{i}")
    elif isinstance(node, float) and not math.isfinite(node):
        found.append((path, f"must be a finite number (got {node})"))
    return found


def _value_count(data: Any, limit: int) -> int:
    """Values in nested dicts and lists, each shared one counted where it appears (capped);
    a ConfigError for a structure that contains itself or is nested deeper than MAX_DEPTH."""
    size: dict[int, int] = {}
    open_: set[int] = set()
    stack = [(data, False, 0)]
    while stack:
        node, done, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ConfigError([("", f"the scene is nested deeper than {MAX_DEPTH} levels")])
        kids = list(node.keys()) + list(node.values()) if isinstance(node, dict) else \
            list(node) if isinstance(node, (list, tuple)) else []
        if done:
            open_.discard(id(node))
            size[id(node)] = min(1 + sum(size.get(id(k), 1) for k in kids), limit + 1)
            continue
        if id(node) in size:
            continue
        if id(node) in open_:
            raise ConfigError([("", "the scene contains itself (a recursive structure)")])
        if kids:
            open_.add(id(node))
            stack.append((node, True, depth))
            for k in kids:
                if isinstance(k, (dict, list, tuple)):
                    if id(k) in open_:
                        raise ConfigError([("", "the scene contains itself (a recursive "
                                                "structure)")])
                    stack.append((k, False, depth + 1))
        else:
            size[id(node)] = 1
    return size.get(id(data), 1)


def validate_scene(data: dict[str, Any], source: str = "scene") -> BaseScene:
    model = scene_model()
    try:
        scene = model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_errors(data, exc, model), source) from None
    errors = _non_finite(scene, "")
    if errors:
        raise ConfigError(errors, source)
    errors = cross_check(scene)
    if errors:
        raise ConfigError(errors, source)
    for text in scene_warnings(scene):
        warnings.warn(SceneWarning(text), stacklevel=3)
    return scene


def load_scene(path_or_data: str | Path | dict[str, Any], overrides: list[str] = ()) -> BaseScene:
    if isinstance(path_or_data, dict):
        if _value_count(path_or_data, MAX_VALUES) > MAX_VALUES:
            raise ConfigError([("", f"the scene holds more than {MAX_VALUES} values once shared "
                                    f"parts are counted where they appear; refused")])
        data, source = copy.deepcopy(path_or_data), "scene"
    else:
        data, source = read_yaml(path_or_data), str(path_or_data)
    try:
        for o in overrides:
            apply_override(data, o)
    except ConfigError as exc:
        raise ConfigError(exc.errors, source) from None
    return validate_scene(data, source)
