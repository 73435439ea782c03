"""Imports every built-in module that registers itself in a registry."""

from ibmflow.diagnostics import references  # noqa: F401
from ibmflow.fluid import initial  # noqa: F401
from ibmflow import interactions  # noqa: F401
from ibmflow import forcing  # noqa: F401
from ibmflow.diagnostics import particle_references  # noqa: F401
