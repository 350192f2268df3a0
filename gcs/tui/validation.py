"""The TUI's bridge to the simulator validation (gcs.validate.run.validate_mission): runs it for
one drone's mission over the planned terrain and obstacles, with progress, and sums it up in
one line. Kept apart so the app still runs (Validate says it is unavailable) without sim/."""

from __future__ import annotations

import importlib.util
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from gcs.errors import GcsError
from gcs.mission.items import Mission
from planner.geo import GeoOrigin

if TYPE_CHECKING:
    from gcs.tui.fly_job import FlightView
    from gcs.tui.jobs import Planned

#: progress(stage, done, total) from the worker thread
Progress = Callable[[str, float, float], None]
SPEEDUP = 200.0
VIEW_EVERY_S = 0.1  # wall-clock seconds between two live views of the validation flight


def validation_available() -> bool:
    return importlib.util.find_spec("gcs.validate.run") is not None


def report_text(report: dict[str, Any], problems: tuple[str, ...] = ()) -> str:
    """One line from a validation report (DESIGN.md's keys) and its problems."""

    def metres(key: str) -> str:
        value = report.get(key)
        return "n/a" if value is None else f"{float(value):.2f} m"

    flight_s = float(report.get("flight_time_s") or 0.0)
    verdict = "PASSED" if report.get("passed", not problems) else "FAILED"
    done = "completed" if report.get("completed") else "not completed"
    text = (
        f"{verdict}: {done} ({report.get('exit_status', '?')}), waypoints "
        f"{report.get('waypoints_reached', '?')}/{report.get('waypoints_total', '?')}, "
        f"cross-track max {metres('max_cross_track_m')} rms {metres('rms_cross_track_m')}, "
        f"clearance terrain {metres('min_terrain_clearance_m')} obstacles "
        f"{metres('min_obstacle_clearance_m')}, flight {flight_s:.0f} s"
    )
    return text + ("; " + "; ".join(problems) if problems else "")


def validate_text(
    planned: Planned,
    drone: int,
    progress: Progress,
    *,
    speedup: float = SPEEDUP,
    model: str = "auto",
    cancel: threading.Event | None = None,
    on_view: Callable[[FlightView], None] | None = None,
) -> tuple[str, dict[str, Any]]:
    """Fly drone `drone`'s mission in the simulator (flight `model` "auto"/"6dof"/"kinematic"
    of sim.sitl.sitl) at `speedup` times real time; (one-line summary, report dict).

    Setting `cancel` stops it at the next progress report (every few simulated seconds): the
    error raised from the progress callback unwinds validate_mission, which stops its SITL.
    `on_view` gets the simulated flight as the Fly screen shows a real one (the same
    gcs.mavlink.flight.FlightMonitor over the SITL's telemetry), every VIEW_EVERY_S at most."""
    if not validation_available():
        raise GcsError("validation is not available: this build has no simulator validation")
    from gcs.validate.run import validate_mission

    result = planned.result
    sorties = result.route.sorties
    times = result.flight_time_s or tuple(s.flight_time_s for s in sorties)
    expected_s = sum(t for s, t in zip(sorties, times, strict=True) if s.drone == drone) or 1.0

    def report(stage: str, value: float) -> None:
        if cancel is not None and cancel.is_set():
            raise GcsError("validation cancelled by the operator")
        if stage == "upload":
            progress("upload", value * 100.0, 100.0)
        else:  # "flight": simulated seconds; the plan's estimate sets the bar's length
            progress(stage, min(value, expected_s), expected_s)

    mission = result.missions[drone - 1]
    live = None if on_view is None else LiveView(mission, result.inputs.terrain.origin, on_view)
    check = validate_mission(
        mission, terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
        speedup=speedup, model=model, progress=report, on_telemetry=live,
    )  # fmt: skip
    if live is not None:
        live.flush()  # the end of the flight, which the throttle may have held back
    progress("flight", expected_s, expected_s)
    return report_text(check.report, check.problems), check.report


class LiveView:
    """A telemetry callback for validate_mission: feeds a FlightMonitor (the SITL is
    ArduCopter-like: home at seq 0) and hands on a FlightView every VIEW_EVERY_S at most."""

    def __init__(
        self, mission: Mission, origin: GeoOrigin, on_view: Callable[[FlightView], None]
    ) -> None:
        from gcs.mavlink.flight import FlightMonitor

        self.monitor = FlightMonitor(mission, firmware="ardupilot")
        self._origin = origin
        self._on_view = on_view
        self._last_s = -float("inf")

    def __call__(self, msg: Any) -> None:
        now = time.monotonic()
        self.monitor.feed(msg, now)
        if now - self._last_s >= VIEW_EVERY_S:
            self.flush(now)

    def flush(self, now_s: float | None = None) -> None:
        from gcs.tui.fly_job import view_of

        if self.monitor.lat_deg is None:
            return
        now = time.monotonic() if now_s is None else now_s
        self._last_s = now
        status = self.monitor.status(now)
        self._on_view(view_of(self.monitor, status, self._origin, simulated=True))
