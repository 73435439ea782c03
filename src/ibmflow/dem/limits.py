"""The DEM step each interaction model allows, and the bound on sub-steps per outer step.

A model's ``max_dt`` is evaluated for the lightest sphere-sphere pair (m* = m_min/2) and the
lightest sphere-wall pair (m* = m_min), both with the largest radius. An outer (fluid) step dt
takes ceil(dt / min max_dt) sub-steps; a scene needing more than ``dem.max_substeps`` is refused,
never clamped, with a message that names the model's field that sets the step
(``Interaction.step_advice``).
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ibmflow.particles.state import FIXED
from ibmflow.registry import REGISTRIES, PluginError, plugin_call

__all__ = ["SubstepLimitError", "pair_scales", "model_steps", "substeps_needed", "substep_errors"]


class SubstepLimitError(ValueError):
    """An outer step needs more DEM sub-steps than allowed; ``errors`` as in ConfigError."""

    def __init__(self, errors: list[tuple[str, str]]):
        self.errors = errors
        super().__init__("\n".join(f"{loc}: {msg}" for loc, msg in errors))


def pair_scales(mass, radius, constraint, walls: bool) -> list[tuple[float, float]]:
    """(m*, R) of the pairs that bound the step: sphere-sphere, and sphere-wall with walls."""
    mass, constraint = np.asarray(mass, float), np.asarray(constraint)
    free = constraint != FIXED
    if not np.any(free):
        return []
    n = len(mass)
    m = float(mass[free].min())
    meff, reff = (m / 2.0 if n > 1 else m), float(np.max(radius))
    out = [(meff, reff)]
    if walls:  # m* = m and R = r, softer in time; also checked
        out.append((2.0 * meff if n > 1 else meff, reff))
    return out


def model_steps(params: Sequence[Any], scales, steps_per_contact: int) -> list[tuple[float, float, float]]:
    """Per model: (max_dt, m*, R) of the pair whose step is shortest (inf without pairs)."""
    reg = REGISTRIES["interactions"]
    out = []
    for p in params:
        m = reg.get(p.kind)
        best = (math.inf, 0.0, 0.0)
        for meff, reff in scales:
            dt = plugin_call("interactions", p.kind, "max_dt()", m.max_dt, p, meff, reff,
                             steps_per_contact)
            if reg.entries()[p.kind].is_plugin and not _positive(dt):
                raise PluginError(reg.entries()[p.kind], "max_dt()",
                                  f"returned {dt!r}; a step > 0 (inf for no limit) is expected")
            if dt < best[0]:
                best = (dt, meff, reff)
        out.append(best)
    return out


def _positive(x) -> bool:
    try:
        return float(x) > 0.0  # NaN fails too
    except (TypeError, ValueError):
        return False


def substeps_needed(dt_outer: float, dt_max: float) -> int:
    """ceil(dt_outer / dt_max), 1 when dt_max is infinite (``DemSolver.substeps_for``)."""
    return max(1, math.ceil(dt_outer / dt_max - 1e-9)) if math.isfinite(dt_max) else 1


def _unit(params, field: str) -> str:
    """The SI unit the field's schema declares ('' if none)."""
    def find(node):
        if isinstance(node, dict):
            if isinstance(node.get("units"), str):
                return node["units"]
            for v in node.values():
                u = find(v)
                if u:
                    return u
        elif isinstance(node, list):
            for v in node:
                u = find(v)
                if u:
                    return u
        return ""

    try:
        unit = find(type(params).model_json_schema()["properties"].get(field, {}))
    except Exception:  # a plugin's Params need not be pydantic
        return ""
    return "" if unit in ("", "1") else f" {unit}"


def substep_errors(params: Sequence[Any], scales, steps_per_contact: int, dt_outer: float,
                   max_substeps: int, step: str = "", outer: str = "fluid step") -> list[tuple[str, str]]:
    """(field path, message) for each model whose step needs more than max_substeps sub-steps
    of dt_outer; ``step`` says where dt_outer comes from (e.g. 'time.dt'), ``outer`` what it is."""
    reg = REGISTRIES["interactions"]
    errors = []
    where = f" ({step})" if step else ""
    for i, (p, (dt, meff, reff)) in enumerate(zip(params, model_steps(params, scales,
                                                                        steps_per_contact))):
        n = substeps_needed(dt_outer, dt)
        if n <= max_substeps:
            continue
        hint = getattr(reg.get(p.kind), "step_advice", None)
        field, advice = hint(p, meff, reff, steps_per_contact, dt_outer / max_substeps) \
            if hint is not None else ("", "")
        if field:
            value = getattr(p, field, None)
            value = f"{value:.4g}" if isinstance(value, float) else f"{value}"
            head = f"{p.kind}: {field} = {value}{_unit(p, field)}"
        else:
            head, advice = p.kind, advice or "soften the model"
        errors.append((f"interactions.{i}" + (f".{field}" if field else ""),
                       f"{head} needs {n} DEM sub-steps per {outer} of {dt_outer:.4g} s{where}, "
                       f"more than dem.max_substeps = {max_substeps} (dem.steps_per_contact = "
                       f"{steps_per_contact} per contact time; the step is {dt:.4g} s): {advice}; "
                       f"or raise dem.max_substeps"))
    return errors
