"""Immersed-boundary schemes, registered under ``forcing.kind``; one file each."""

from ibmflow.forcing import direct_forcing, ghost_cell, volume_fraction  # noqa: F401
