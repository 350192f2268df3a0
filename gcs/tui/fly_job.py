"""The TUI's flight: pre-flight checks, arm and start, then telemetry up to the app and the
operator's actions down to the vehicle, on a worker thread (gcs.mavlink.flight does the flying)."""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from gcs.errors import GcsError
from gcs.mavlink.flight import FlightMonitor, FlightOutcome, FlightStatus, fly, preflight, set_mode
from gcs.mavlink.link import Link
from gcs.mission.items import Mission
from gcs.tui.vehicles import system_for, vehicles_heard
from planner.geo import GeoOrigin, geodetic_to_enu

log = logging.getLogger(__name__)

ACTIONS = {
    "fly": "arm and start the mission",
    "fly_all": "arm and start every drone of the plan",
    "rtl": "return to launch",
    "pause": "pause (BRAKE)",
    "continue": "continue (AUTO)",
    "land": "land here (LAND)",
}
#: ArduCopter's LAND custom mode (ArduCopter/mode.h Mode::Number::LAND; sim.sitl.modes.Mode)
LAND_MODE = 9


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightView:
    """What the app shows of the flight: the status, where the vehicle is (ENU at home) and
    which plants it has sprayed so far."""

    status: FlightStatus
    vehicle_xy: tuple[float, float] | None
    sprayed_ids: tuple[str, ...]
    reached_items: tuple[int, ...] = ()  # mission item numbers 1..N reached, in order
    simulated: bool = False  # the validation flight in the simulator, not the vehicle
    drone: int | None = None  # the drone (= system id) watched when the link has several
    others: tuple[tuple[int, tuple[float, float]], ...] = ()  # other drones on the link: xy


def view_of(monitor: FlightMonitor, status: FlightStatus, origin: GeoOrigin, *,
            simulated: bool = False, drone: int | None = None,
            others: tuple[tuple[int, tuple[float, float]], ...] = ()) -> FlightView:  # fmt: skip
    """The app's view of a monitor's state: the vehicle in the map's ENU frame at `origin`,
    the plants sprayed and the items reached (wire seqs turned into item numbers)."""
    xy = None
    if monitor.lat_deg is not None and monitor.lon_deg is not None:
        xy = _xy(origin, monitor.lat_deg, monitor.lon_deg)
    return FlightView(
        status=status, vehicle_xy=xy,
        sprayed_ids=tuple(r.target_id for r in monitor.sprayed),
        reached_items=tuple(seq - monitor.offset + 1 for seq in monitor.reached),
        simulated=simulated, drone=drone, others=others,
    )  # fmt: skip


def _xy(origin: GeoOrigin, lat_deg: float, lon_deg: float) -> tuple[float, float]:
    enu = geodetic_to_enu(origin, lat_deg, lon_deg)
    return (float(enu[0]), float(enu[1]))


class Neighbours:
    """The other vehicles on a shared link (one Link.for_system view each): their last
    positions, read without waiting whenever the flying thread looks."""

    def __init__(self, base: Link, system_ids: tuple[int, ...], origin: GeoOrigin) -> None:
        self._views = [(s, base.for_system(s)) for s in system_ids]
        self._origin = origin
        self.xy: dict[int, tuple[float, float]] = {}

    def look(self) -> tuple[tuple[int, tuple[float, float]], ...]:
        for system_id, view in self._views:
            for _ in range(200):  # what queued since the last look (bounded)
                msg = view.recv(0.0)
                if msg is None:
                    break
                if msg.get_type() == "GLOBAL_POSITION_INT":
                    self.xy[system_id] = _xy(self._origin, msg.lat * 1e-7, msg.lon * 1e-7)
        return tuple(sorted(self.xy.items()))


class FlightControl:
    """The operator's actions, taken by the flying thread at its next status (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._pending: list[str] = []

    def ask(self, action: str) -> None:
        if action not in ACTIONS or action.startswith("fly"):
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
    drone: int = 1,
    drones: int = 1,
) -> FlightOutcome:
    """Connect, check, arm, start and watch `mission` (already on the vehicle) to its end.
    Setting `cancel` stops watching (GcsError); the vehicle flies on as it was told.

    With several `drones` in the plan and several vehicles on the link, `drone` k is system k
    (gcs.tui.vehicles) and the views also carry the other vehicles' positions."""
    with Link(url, signing_key=signing_key) as base:
        link, system_id, around = base, None, None
        if drones > 1:
            heard = vehicles_heard(base, expect=drones, timeout_s=timeout_s, cancel=cancel)
            system_id = system_for(drone, heard)
            if system_id is not None:
                link = base.for_system(system_id)
                around = Neighbours(base, tuple(s for s in heard if s != system_id), origin)
        link.wait_vehicle(timeout_s, cancel=cancel)
        monitor = preflight(link, mission)

        last: list[FlightStatus] = []

        def on_status(status: FlightStatus) -> None:
            if cancel.is_set():
                raise GcsError("stopped watching the flight; the vehicle flies on as told")
            last[:] = [status]
            seen = around.look() if around is not None else ()
            on_view(view_of(monitor, status, origin, drone=system_id, others=seen))

        def hook(_status: FlightStatus) -> str | None:
            action = control.take()
            if action != "land":
                return action
            # gcs.mavlink.flight.act knows RTL, pause and continue; LAND is one mode change
            said("landing (LAND)" if set_mode(link, LAND_MODE) else "LAND refused")
            return None

        outcome = fly(link, monitor, on_status=on_status, hook=hook, on_action=said,
                      status_every_s=0.25)  # fmt: skip
        # the flight ended between two snapshots: show how it stands now (landed, disarmed),
        # at the last item it flew (a disarmed vehicle reports item 0)
        seen = around.look() if around is not None else ()
        on_view(view_of(monitor, final_status(monitor, last), origin, drone=system_id,
                        others=seen))  # fmt: skip
        return outcome


def final_status(monitor: FlightMonitor, last: list[FlightStatus]) -> FlightStatus:
    """The monitor's status now, at the item of the last snapshot in flight."""
    now = monitor.status(time.monotonic())
    return dataclasses.replace(now, item=last[-1].item) if last else now


def said(done: str) -> None:
    """What the vehicle did with an operator action: a refusal reaches the screen (warnings
    go to the TUI's notifications, gcs.tui.log_bridge), the rest the log."""
    if "refused" in done:
        log.warning("the vehicle refused: %s", done)
    else:
        log.info("operator action: %s", done)


def outcome_text(outcome: FlightOutcome) -> str:
    """The operator's result line of a flight."""
    head = "completed" if outcome.completed else f"NOT completed ({outcome.end})"
    used = outcome.battery_used_pct
    battery = "" if used is None else f", {used:.0f} % battery"
    return (
        f"{head}: {len(outcome.sprayed)}/{len(outcome.plants)} plants sprayed in "
        f"{outcome.flight_time_s:.0f} s{battery}"
    )
