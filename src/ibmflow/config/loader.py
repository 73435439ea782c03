"""Load a scene from YAML (or a dict), apply ``--set`` overrides, validate, cross-check.

Every problem is reported as ``field.path: message``; validation never ends in a traceback.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from ibmflow.config.scene import BaseScene, scene_model

__all__ = ["ConfigError", "load_scene", "validate_scene", "apply_override", "read_yaml"]


class ConfigError(Exception):
    """A scene failed validation; ``errors`` is a list of (field path, message)."""

    def __init__(self, errors: list[tuple[str, str]], source: str = "scene"):
        self.errors = errors
        self.source = source
        super().__init__(self.format())

    def format(self) -> str:
        lines = [f"{self.source}: {len(self.errors)} error(s)"]
        lines += [f"  {loc or '(top level)'}: {msg}" for loc, msg in self.errors]
        return "\n".join(lines)


def read_yaml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError([("", f"cannot read {p}: {exc.strerror}")], str(p)) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError([("", f"not valid YAML: {exc}")], str(p)) from None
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
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        value = raw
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


def _loc(data: Any, loc: tuple) -> str:
    """Dotted path of a pydantic error location, without the union tags pydantic inserts."""
    out: list[str] = []
    node = data
    for part in loc:
        if isinstance(node, dict) and isinstance(part, str) and part not in node \
                and node.get("kind") == part:
            continue  # discriminated-union tag
        if isinstance(node, str) and part == node:
            continue  # shorthand "periodic" for {kind: periodic}
        out.append(str(part))
        if isinstance(node, dict):
            node = node.get(part)
        elif isinstance(node, (list, tuple)) and isinstance(part, int) and part < len(node):
            node = node[part]
        else:
            node = None
    return ".".join(out)


def _message(err: dict) -> str:
    msg = err["msg"]
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, "):]
    if err["type"] not in ("missing", "extra_forbidden", "value_error", "union_tag_invalid"):
        inp = repr(err.get("input"))
        msg += f" (got {inp[:60]})"
    if err["type"] == "extra_forbidden":
        msg = "unknown key (misspelt, or not allowed here)"
    return msg


def validate_scene(data: dict[str, Any], source: str = "scene") -> BaseScene:
    model = scene_model()
    try:
        scene = model.model_validate(data)
    except ValidationError as exc:
        errors = [(_loc(data, e["loc"]), _message(e)) for e in exc.errors()]
        raise ConfigError(errors, source) from None
    errors = cross_check(scene)
    if errors:
        raise ConfigError(errors, source)
    return scene


def load_scene(path_or_data: str | Path | dict[str, Any], overrides: list[str] = ()) -> BaseScene:
    if isinstance(path_or_data, dict):
        data, source = copy.deepcopy(path_or_data), "scene"
    else:
        data, source = read_yaml(path_or_data), str(path_or_data)
    for o in overrides:
        apply_override(data, o)
    return validate_scene(data, source)


def _has_prescribed(particles) -> bool:
    for g in particles.groups:
        items = getattr(g, "items", None) or [g]
        if any(getattr(it, "constraint", "free") == "prescribed" for it in items):
            return True
    return False


def cross_check(scene: BaseScene) -> list[tuple[str, str]]:
    """Checks that span sections (each returns field path and message)."""
    from ibmflow.fluid.timestepper import viscous_dt_limit
    from ibmflow.grid import Grid
    from ibmflow.registry import REGISTRIES

    errors: list[tuple[str, str]] = []
    dom = scene.domain
    if scene.driving.kind != "none":
        a = "xyz".index(scene.driving.axis)
        if not dom.periodic[a]:
            errors.append(("driving.axis", f"driving must be along a periodic axis; "
                                           f"{scene.driving.axis} has walls"))
        if scene.fluid is None:
            errors.append(("driving", "driving needs a fluid section"))
    particles = getattr(scene, "particles", None)
    forcing = getattr(scene, "forcing", None)
    interactions = getattr(scene, "interactions", [])
    state, built = None, True  # the spheres, built once for the checks that need them
    if interactions and particles is None:
        errors.append(("interactions", "interactions need a particles section"))
    if interactions and particles is not None and _has_prescribed(particles):
        errors.append(("particles", "constraint prescribed is not supported with interactions "
                                    "(the DEM moves only free, fixed and lateral_fixed spheres)"))
    if scene.fluid is None:
        if particles is None:
            errors.append(("fluid", "a scene needs a fluid section, or particles for a dry DEM run"))
        if forcing is not None:
            errors.append(("forcing", "an immersed-boundary scheme needs a fluid section"))
        if scene.time.dt == "auto" and scene.time.dt_max is None:
            errors.append(("time.dt", "a dry DEM run needs a fixed dt (or dt_max); the DEM "
                                      "sub-steps it by the contact time"))
    else:
        if particles is not None and forcing is None:
            errors.append(("forcing", "particles in a fluid need an immersed-boundary scheme: "
                                      "forcing.kind one of " + ", ".join(REGISTRIES["forcing"].names())))
        if particles is not None:
            try:
                from ibmflow.config.particles import build_particles

                state = build_particles(particles, dom.lengths, dom.periodic)
            except ValueError as exc:
                built = False
                errors.append(("particles", str(exc)))
        if forcing is not None and particles is not None and not errors:
            errors += REGISTRIES["forcing"].get(forcing.kind).check(forcing, scene)
        grid = Grid(dom.n, dom.lengths, dom.periodic)
        limit = viscous_dt_limit(grid, scene.fluid.nu)
        t = scene.time
        if (t.viscous == "crank_nicolson" and particles is not None and t.dt != "auto"
                and t.dt > limit):
            errors.append(("time.dt", f"dt = {t.dt:.4g} s exceeds {limit:.4g} s, the explicit "
                                      f"viscous limit of this grid: with particles, Crank–Nicolson "
                                      f"is accurate only up to it (the forcing is not part of the "
                                      f"implicit viscous solve; beyond it a fixed sphere's drag "
                                      f"falls many times too low); lower dt or use dt: auto"))
        if t.viscous == "explicit" and t.dt != "auto" and t.dt > limit:
            errors.append(("time.dt", f"dt = {t.dt:.4g} s exceeds the explicit viscous stability "
                                      f"limit {limit:.4g} s of RK3 on this grid "
                                      f"(nu dt |lambda_max| <= 2.513, lambda_max of the discrete Laplacian); lower dt or set "
                                      f"time.viscous: crank_nicolson"))
    for section in ("initial", "reference"):
        params = getattr(scene, section, None)
        if params is not None:
            errors += REGISTRIES[section].get(params.kind).check(params, scene)
    if interactions and particles is not None and built:
        errors += _substep_check(scene, state)
    from ibmflow.output.particle_series import check_scene

    errors += check_scene(scene)
    return errors


def _outer_step(scene: BaseScene) -> tuple[float, str] | None:
    """The largest step ``Simulation.choose_dt`` can take, and where it comes from."""
    from ibmflow.fluid.timestepper import viscous_dt_limit
    from ibmflow.grid import Grid

    t = scene.time
    if t.dt != "auto":
        dt, step = float(t.dt), "time.dt"
    elif scene.fluid is None:
        if t.dt_max is None:
            return None  # reported above
        dt, step = float(t.dt_max), "time.dt_max"
    else:  # with particles dt: auto is held to cfl x the explicit viscous limit
        dom = scene.domain
        dt = t.cfl * viscous_dt_limit(Grid(dom.n, dom.lengths, dom.periodic), scene.fluid.nu)
        step = f"dt: auto, at most time.cfl = {t.cfl:g} x the explicit viscous limit"
        if t.dt_max is not None and t.dt_max < dt:
            dt, step = float(t.dt_max), "time.dt_max"
    if t.end is not None and t.end < dt:
        dt, step = float(t.end), "time.end"
    return dt, step


def _substep_check(scene: BaseScene, state) -> list[tuple[str, str]]:
    """DEM sub-steps per outer step within dem.max_substeps (``ibmflow.dem.limits``)."""
    from ibmflow.dem.limits import pair_scales, substep_errors

    dom = scene.domain
    outer = _outer_step(scene)
    if outer is None:
        return []
    if state is None:
        from ibmflow.config.particles import build_particles

        try:
            state = build_particles(scene.particles, dom.lengths, dom.periodic)
        except ValueError as exc:
            return [("particles", str(exc))]
    dt, step = outer
    scales = pair_scales(state.mass, state.radius, state.constraint, not all(dom.periodic))
    return substep_errors(list(scene.interactions), scales, scene.dem.steps_per_contact, dt,
                          scene.dem.max_substeps, step,
                          "fluid step" if scene.fluid is not None else "step (no fluid)")
