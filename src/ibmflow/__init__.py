"""ibmflow: particle-resolved DNS of micro-scale solid-fluid flows.

``load_scene``, ``Simulation`` and ``run_scene`` are imported on first use, so ``import ibmflow``
loads neither numba nor the solver (docs/python.md).
"""

__version__ = "0.1.0"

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
