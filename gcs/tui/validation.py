"""The TUI's bridge to the simulator validation (gcs/validate.py), kept apart so the app runs
(with Validate reporting itself unavailable) in a build without the simulator."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gcs.errors import GcsError

if TYPE_CHECKING:
    from gcs.tui.jobs import Planned

#: progress(stage, done, total) from the worker thread
Progress = Callable[[str, float, float], None]
_ENTRY = "validate_mission"


def validation_available() -> bool:
    if importlib.util.find_spec("gcs.validate") is None:
        return False
    return hasattr(importlib.import_module("gcs.validate"), _ENTRY)


def report_text(report: dict[str, Any]) -> str:
    """One line from a validation report (DESIGN.md's keys)."""

    def metres(key: str) -> str:
        value = report.get(key)
        return "n/a" if value is None else f"{float(value):.2f} m"

    flight_s = float(report.get("flight_time_s") or 0.0)
    verdict = "completed" if report.get("completed") else "NOT completed"
    return (
        f"{verdict} ({report.get('exit_status', '?')}), waypoints "
        f"{report.get('waypoints_reached', '?')}/{report.get('waypoints_total', '?')}, "
        f"cross-track max {metres('max_cross_track_m')} rms {metres('rms_cross_track_m')}, "
        f"clearance terrain {metres('min_terrain_clearance_m')} obstacles "
        f"{metres('min_obstacle_clearance_m')}, flight {flight_s:.0f} s"
    )


def validate_text(planned: Planned, drone: int, progress: Progress) -> tuple[str, dict[str, Any]]:
    """Fly drone `drone`'s mission in the simulator; (one-line summary, report dict)."""
    if not validation_available():
        raise GcsError("validation is not available: this build has no simulator validation")
    entry = getattr(importlib.import_module("gcs.validate"), _ENTRY)
    result = planned.result
    kwargs: dict[str, Any] = {}
    params = inspect.signature(entry).parameters
    if "progress" in params:
        kwargs["progress"] = progress
    for name, value in (
        ("terrain", result.inputs.terrain),
        ("obstacles", result.inputs.obstacles),
        ("route", result.route),
    ):
        if name in params:
            kwargs[name] = value
    report = entry(result.missions[drone - 1], **kwargs)
    data = report if isinstance(report, dict) else dict(getattr(report, "report", lambda: {})())
    return report_text(data), data
