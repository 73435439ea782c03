"""The ``output`` section: what a run writes and shows while it runs."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from ibmflow.config.base import Model


class Progress(Model):
    every: Annotated[int, Field(ge=0)] = Field(0, description="progress line every N steps (0: off)")


class Output(Model):
    progress: Progress = Progress()
