"""ibmflow: particle-resolved DNS of micro-scale solid-fluid flows."""

__version__ = "0.1.0"
