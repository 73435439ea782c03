"""Generate and compile the DEM loop for one combination of interaction models.

The loop templates (``loop.py``, then ``pairs.py``) are joined with a ``pair_force`` that calls
each model's ``pair`` in turn and sums the forces; the result is written to a cache folder as a
real module so that numba's ``cache=True`` works for it, and so that built-ins and plugins are
compiled into the same loop, inlined alike. The file name hashes the template, the models and their source files, so a
changed model gives a fresh module (numba does not track changes in called functions).
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

__all__ = ["dem_module", "cache_dir"]

_LOADED: dict[str, ModuleType] = {}


def cache_dir() -> Path:
    """``$IBMFLOW_CACHE_DIR/dem`` or ``~/.cache/ibmflow/dem`` (a temporary folder if unwritable)."""
    base = os.environ.get("IBMFLOW_CACHE_DIR") or os.path.join(
        os.path.expanduser("~"), ".cache", "ibmflow")
    path = Path(base) / "dem"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    path = Path(tempfile.gettempdir()) / "ibmflow-dem"
    path.mkdir(parents=True, exist_ok=True)
    return path


def _source(models: list[type]) -> str:
    lines = ["", "", "# ---- generated for this combination of models ----"]
    calls = []
    offset = 0
    for q, cls in enumerate(models):
        lines.append(f"from {cls.__module__} import {cls.__qualname__} as _Model{q}")
        # inlined into the loop (a call passing arrays costs reference counting per pair)
        lines.append(f"_pair{q} = njit(inline='always')("
                     f"getattr(_Model{q}.pair, 'py_func', _Model{q}.pair))")
        calls.append(
            f"    a, b, c = _pair{q}(P[{q}], h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k, {offset})\n"
            "    fx += a\n    fy += b\n    fz += c")
        offset += int(cls.history_size)
    lines.append(f"HAS_MODELS = {bool(models)}")
    lines.append(f"HISTORY_SIZE = {offset}")
    lines.append("")
    lines.append("")
    lines.append("@njit(cache=True, inline='always')")
    lines.append("def pair_force(P, h, nx, ny, nz, vx, vy, vz, reff, meff, dt, hist, k):")
    lines.append("    fx = 0.0\n    fy = 0.0\n    fz = 0.0")
    lines.extend(calls)
    lines.append("    return fx, fy, fz")
    return "\n".join(lines) + "\n"


# the template files, joined in this order
TEMPLATES = ("loop.py", "pairs.py")
# the modules whose kernels the template calls (numba's cache does not see their changes)
HELPERS = ("particles/motion.py", "particles/neighbours.py", "box.py")


def _fingerprint(models: list[type], text: str) -> str:
    h = hashlib.sha256(text.encode())
    src = Path(__file__).parents[1]
    for name in HELPERS:
        h.update((src / name).read_bytes())
    h.update((Path(__file__).parent / "history.py").read_bytes())
    for cls in models:
        try:
            h.update(Path(inspect.getsourcefile(cls)).read_bytes())
        except (TypeError, OSError):
            h.update(repr(cls).encode())
    return h.hexdigest()[:20]


def dem_module(models: list[type]) -> ModuleType:
    """The compiled-loop module for these model classes, in this order."""
    template = "\n\n".join((Path(__file__).parent / t).read_text() for t in TEMPLATES)
    text = template + _source(models)
    key = _fingerprint(models, text)
    if key in _LOADED:
        return _LOADED[key]
    name = f"ibmflow_dem_{key}"
    path = cache_dir() / f"{name}.py"
    if not path.exists() or path.read_text() != text:
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)  # atomic: concurrent processes see a whole file
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    _LOADED[key] = mod
    return mod
