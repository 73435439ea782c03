"""Discrete-element sub-stepping of the particles (contacts, adhesion, lubrication)."""

from ibmflow.dem.solver import DemSolver

__all__ = ["DemSolver"]
