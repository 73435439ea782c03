"""Checks of a scene's interaction models at validation.

- A plugin's ``pack()``, ``reach()`` and pair function are tried once on the scene's pair scales
  (the pair at 1 % and 2 % overlap and apart, at rest), so a plugin that raises, does not compile
  with numba or returns a non-finite force is refused before a run starts, as
  ``plugin X from package Y failed in WHAT``. Built-ins are not tried.
- A set of models that attracts and has no contact repulsion gets a warning.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ibmflow.registry import REGISTRIES, PluginError, plugin_call

__all__ = ["plugin_errors", "contact_warnings", "pair_scale"]


def pair_scale(particles) -> tuple[float, float]:
    """(reff, meff) of two of the largest spheres of the section (m from its density)."""
    r, rho = 0.0, 0.0
    for g in particles.groups:
        for it in getattr(g, "items", None) or [g]:
            if it.radius >= r:
                r, rho = it.radius, it.density
    m = 4.0 / 3.0 * math.pi * r**3 * rho
    return 0.5 * r, 0.5 * m


def _compiled(pair):
    if hasattr(pair, "py_func"):  # a numba dispatcher: compiled (or loaded from cache) on call
        return pair
    from numba import njit

    return njit(pair)


def _trial(entry, cls, params, reff: float, meff: float, dt: float) -> dict[float, float]:
    """Normal force (+ pushes sphere 1 away) at gaps -0.02 R, -0.01 R and +R."""
    kind = entry.name
    packed = plugin_call("interactions", kind, "pack()", cls.pack, params)
    try:
        p = np.ascontiguousarray(packed, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise PluginError(entry, "pack()", f"returned {type(packed).__name__}, not an array of "
                                           f"floats ({exc})") from None
    plugin_call("interactions", kind, "reach()", cls.reach, params, 2.0 * reff)
    pair = plugin_call("interactions", kind, "pair function (numba compile)", _compiled, cls.pair)
    hist = np.zeros((1, int(getattr(cls, "history_size", 0))))
    out = {}
    for frac in (-0.02, -0.01, 1.0):
        h = frac * 2.0 * reff
        hist[:] = 0.0
        try:
            f = pair(p, h, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, reff, meff, dt, hist, 0, 0)
        except Exception as exc:
            from numba.core.errors import NumbaError

            what = "pair function (numba compile)" if isinstance(exc, NumbaError) else \
                f"pair function (at gap {h:.3g} m, R = {reff:.3g} m)"
            raise PluginError(entry, what, exc) from exc
        try:
            fx, fy, fz = (float(c) for c in f)
        except (TypeError, ValueError):
            raise PluginError(entry, "pair function", f"returned {f!r}, not (fx, fy, fz)") from None
        if not all(math.isfinite(c) for c in (fx, fy, fz)):
            raise PluginError(entry, "pair function", f"returned a non-finite force ({fx}, {fy}, "
                                                      f"{fz}) N at gap {h:.4g} m (R = {reff:.4g} m)")
        out[frac] = fz
    return out


def plugin_errors(scene, dt: float) -> tuple[list[tuple[str, str]], dict[int, dict[float, float]]]:
    """Errors of the scene's plugin models, and their trial forces (by interaction index)."""
    interactions = list(getattr(scene, "interactions", []))
    if not interactions or getattr(scene, "particles", None) is None:
        return [], {}
    entries = REGISTRIES["interactions"].entries()
    reff, meff = pair_scale(scene.particles)
    errors, forces = [], {}
    for i, params in enumerate(interactions):
        entry = entries[params.kind]
        if not entry.is_plugin:
            continue
        try:
            forces[i] = _trial(entry, entry.obj, params, reff, meff, dt)
        except PluginError as exc:
            errors.append((f"interactions.{i}", str(exc)))
    return errors, forces


def _judged(cls, name: str, forces: dict[float, float] | None) -> bool:
    declared = getattr(cls, name, None)
    if declared is not None or forces is None:
        return bool(declared)
    if name == "contact_repulsion":
        return forces[-0.01] > 0.0 and forces[-0.02] > forces[-0.01]
    return forces[-0.01] < 0.0 or forces[1.0] < 0.0


def contact_warnings(params: Sequence[Any], forces: dict[int, dict[float, float]] | None = None
                     ) -> list[str]:
    """A warning when the models attract and none of them repels at contact."""
    if not params:
        return []
    reg = REGISTRIES["interactions"]
    forces = forces or {}
    models = [reg.get(p.kind) for p in params]
    if any(_judged(m, "contact_repulsion", forces.get(i)) for i, m in enumerate(models)):
        return []
    attract = [p.kind for i, (p, m) in enumerate(zip(params, models))
               if _judged(m, "attractive", forces.get(i))]
    if not attract:
        return []
    repel = [n for n in reg.names() if getattr(reg.get(n), "contact_repulsion", None)]
    return [f"interactions: {', '.join(attract)} attract{'s' if len(attract) == 1 else ''} and no "
            f"model repels at contact: spheres that meet are pulled into each other without "
            f"bound (the overlap guard stops the run at half a radius); add a contact model "
            f"({', '.join(repel)})"]
