"""Immersed-boundary schemes, registered under ``forcing.kind`` (``ibmflow.registry.BUILTINS``);
one file each."""
