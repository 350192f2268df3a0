"""The TUI's flight: pre-flight checks, arm and start, then telemetry up to the app and the
operator's actions down to the vehicle, on a worker thread (gcs.mavlink.flight does the flying)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass

from gcs.errors import GcsError
from gcs.mavlink.flight import FlightOutcome, FlightStatus, fly, preflight
from gcs.mavlink.link import Link
from gcs.mission.items import Mission
from planner.geo import GeoOrigin, geodetic_to_enu

ACTIONS = {"rtl": "return to launch", "pause": "pause (BRAKE)", "continue": "continue (AUTO)"}


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightView:
    """What the app shows of the flight: the status, where the vehicle is (ENU at home) and
    which plants it has sprayed so far."""

    status: FlightStatus
    vehicle_xy: tuple[float, float] | None
    sprayed_ids: tuple[str, ...]


class FlightControl:
    """The operator's actions, taken by the flying thread at its next status (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: list[str] = []

    def ask(self, action: str) -> None:
        if action not in ACTIONS:
            raise GcsError(f"unknown flight action {action!r}")
        with self._lock:
            self._pending.append(action)

    def take(self) -> str | None:
        with self._lock:
            return self._pending.pop(0) if self._pending else None


def fly_mission(
    url: str,
    mission: Mission,
    origin: GeoOrigin,
    *,
    on_view: Callable[[FlightView], None],
    control: FlightControl,
    cancel: threading.Event,
    signing_key: bytes | None = None,
    timeout_s: float = 10.0,
) -> FlightOutcome:
    """Connect, check, arm, start and watch `mission` (already on the vehicle) to its end.
    Setting `cancel` stops watching (GcsError); the vehicle flies on as it was told."""
    with Link(url, signing_key=signing_key) as link:
        link.wait_vehicle(timeout_s, cancel=cancel)
        monitor = preflight(link, mission)

        def on_status(status: FlightStatus) -> None:
            if cancel.is_set():
                raise GcsError("stopped watching the flight; the vehicle flies on as told")
            xy = None
            if monitor.lat_deg is not None and monitor.lon_deg is not None:
                enu = geodetic_to_enu(origin, monitor.lat_deg, monitor.lon_deg)
                xy = (float(enu[0]), float(enu[1]))
            sprayed = tuple(r.target_id for r in monitor.sprayed)
            on_view(FlightView(status=status, vehicle_xy=xy, sprayed_ids=sprayed))

        return fly(link, monitor, on_status=on_status, hook=lambda _s: control.take(),
                   status_every_s=0.5)  # fmt: skip


def outcome_text(outcome: FlightOutcome) -> str:
    """The operator's result line of a flight."""
    head = "completed" if outcome.completed else f"NOT completed ({outcome.end})"
    used = outcome.battery_used_pct
    battery = "" if used is None else f", {used:.0f} % battery"
    return (
        f"{head}: {len(outcome.sprayed)}/{len(outcome.plants)} plants sprayed in "
        f"{outcome.flight_time_s:.0f} s{battery}"
    )
