"""Imports every built-in module that registers itself in a registry."""

from ibmflow.diagnostics import references  # noqa: F401
from ibmflow.fluid import initial  # noqa: F401
from ibmflow import interactions  # noqa: F401
