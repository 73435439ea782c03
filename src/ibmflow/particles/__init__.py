"""Particles: state (structure of arrays) and neighbour search."""

from ibmflow.particles.state import FIXED, FREE, LATERAL_FIXED, ParticleState

__all__ = ["ParticleState", "FREE", "FIXED", "LATERAL_FIXED"]
