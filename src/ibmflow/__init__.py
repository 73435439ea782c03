"""ibmflow: particle-resolved DNS of micro-scale solid-fluid flows.

``load_scene``, ``Simulation`` and ``run_scene`` are imported on first use, so ``import ibmflow``
loads neither numba nor the solver (docs/python.md).
"""

import os as _os

__version__ = "0.1.0"

# numba's OpenMP workers spin after each parallel kernel, by libgomp's default for about 3e5
# turns, on the core that scipy.fft's second worker wants next: the FFTs gained almost nothing
# from a second thread. A short spin frees it (docs/solver.md, "Two threads"). libgomp reads
# this when it loads, at the first parallel kernel; a value already set is kept.
_os.environ.setdefault("GOMP_SPINCOUNT", "10000")

_LAZY = {
    "load_scene": ("ibmflow.config.loader", "load_scene"),
    "ConfigError": ("ibmflow.config.loader", "ConfigError"),
    "Simulation": ("ibmflow.simulation", "Simulation"),
    "InstabilityError": ("ibmflow.simulation", "InstabilityError"),
    "run_scene": ("ibmflow.api", "run_scene"),
    "to_xarray": ("ibmflow.fields", "to_xarray"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ibmflow' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
