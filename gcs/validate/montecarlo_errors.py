"""The Monte-Carlo validation's typed error (a light module: the CLI imports it at start)."""

from __future__ import annotations

from gcs.errors import GcsError

__all__ = ["MonteCarloError"]


class MonteCarloError(GcsError):
    """A Monte-Carlo validation that cannot run (bad runs, scenario, scheduler)."""
