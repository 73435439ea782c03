"""JSON Schema of the scene, generated from the models (and the registries as they are now).

``schemas/scene.schema.json`` is this output with plugin autoloading off; a test fails when it
drifts. Regenerate it with ``python -m ibmflow.config.schema > schemas/scene.schema.json``.
"""

from __future__ import annotations

import json
import os

from ibmflow.config.scene import scene_model
from ibmflow.registry import DISABLE_ENV, refresh_all


def scene_schema() -> dict:
    schema = scene_model().model_json_schema(mode="validation")
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "ibmflow scene"
    return schema


def dumps(schema: dict) -> str:
    return json.dumps(schema, indent=2, sort_keys=True, ensure_ascii=False) + "\n"


def builtin_schema_text() -> str:
    """The schema with built-ins only (what ``schemas/scene.schema.json`` holds)."""
    old = os.environ.get(DISABLE_ENV)
    os.environ[DISABLE_ENV] = "1"
    refresh_all()
    try:
        return dumps(scene_schema())
    finally:
        if old is None:
            del os.environ[DISABLE_ENV]
        else:
            os.environ[DISABLE_ENV] = old
        refresh_all()


if __name__ == "__main__":
    print(builtin_schema_text(), end="")
