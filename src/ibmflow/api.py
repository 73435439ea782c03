"""The Python entry points ``import ibmflow`` exposes (docs/python.md)."""

from __future__ import annotations

from typing import Any


def run_scene(scene: Any, overrides: list[str] = (), **kwargs):
    """Run ``scene`` (a loaded scene, a YAML path or a dict; ``overrides`` as ``--set`` takes
    them) with the outputs its ``output`` section asks for. Keywords go to
    ``ibmflow.run.run_scene``: threads, progress_every, stream, out_dir, rerun, restart.
    Returns ``(sim, summary)``."""
    from ibmflow.config.loader import load_scene
    from ibmflow.config.scene import BaseScene
    from ibmflow.run import run_scene as _run

    if not isinstance(scene, BaseScene):
        scene = load_scene(scene, list(overrides))
    elif overrides:
        raise ValueError("overrides apply to a scene file or dict; pass them to load_scene")
    return _run(scene, **kwargs)
