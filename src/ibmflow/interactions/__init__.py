"""Particle-particle and particle-wall interaction models, registered under
``interactions[].kind`` (``ibmflow.registry.BUILTINS``); one file per model (see ``base``)."""

from ibmflow.interactions.base import Interaction

__all__ = ["Interaction"]
