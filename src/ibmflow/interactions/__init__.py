"""Particle-particle and particle-wall interaction models; one file per model (see ``base``)."""

from ibmflow.interactions import dlvo, lubrication, spring_dashpot, van_der_waals  # noqa: F401
from ibmflow.interactions.base import Interaction

__all__ = ["Interaction"]
