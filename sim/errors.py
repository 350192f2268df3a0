"""Typed simulator errors, with messages a field operator understands."""

from __future__ import annotations


class SimulationError(ValueError):
    """Bad simulator input: an airframe with impossible numbers, an empty route, a bad wind."""
