"""The TUI's fleet flight: every drone of the plan on one link, each the vehicle with system id k
(gcs.tui.vehicles), flown at once as `gcs fly` does with several files: pre-flight checks for
every drone first (all must pass), then each drone armed and started at its start delay (the
plan's staggered starts) and followed by gcs.mavlink.flight.fly in its own thread, over one
Link.for_system view each. Each telemetry snapshot goes up as a FlightView naming its drone;
an operator action (RTL, pause, continue, land) goes to every drone in the air, and an RTL or
a land keeps the drones still waiting for their start on the ground."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence

from gcs.errors import GcsError
from gcs.mavlink.flight import FlightMonitor, FlightOutcome, FlightStatus, fly, preflight, set_mode
from gcs.mavlink.link import Link
from gcs.mission.items import Mission
from gcs.tui.fly_job import (
    LAND_MODE,
    FlightControl,
    FlightView,
    final_status,
    said,
    view_of,
)
from gcs.tui.vehicles import vehicles_heard
from planner.geo import GeoOrigin

log = logging.getLogger(__name__)

STOPPING = frozenset({"rtl", "land"})  # actions that also cancel the starts still waiting


def fly_fleet(
    url: str,
    missions: Sequence[Mission],
    origin: GeoOrigin,
    *,
    delays_s: Sequence[float],
    on_view: Callable[[FlightView], None],
    control: FlightControl,
    cancel: threading.Event,
    signing_key: bytes | None = None,
    timeout_s: float = 10.0,
) -> tuple[FlightOutcome | None, ...]:
    """Fly drone k's mission (already uploaded) on system k, k = 1..len(missions), each from
    `delays_s[k-1]` wall seconds after the first start; one outcome per drone (None: never
    started). Setting `cancel` stops watching (the drones fly on as told)."""
    count = len(missions)
    with Link(url, signing_key=signing_key) as base:
        heard = vehicles_heard(base, expect=count, timeout_s=timeout_s, cancel=cancel)
        missing = [k for k in range(1, count + 1) if k not in heard]
        if missing:
            ids = ", ".join(map(str, heard)) or "none"
            raise GcsError(
                f"the plan has {count} drones but the link carries vehicles {ids}: no system id "
                + ", ".join(map(str, missing))
            )
        views = [base.for_system(k) for k in range(1, count + 1)]
        monitors = _preflight_all(views, missions, timeout_s, cancel)
        return _fly_all(views, monitors, origin, delays_s, on_view, control, cancel)


def _preflight_all(
    views: list[Link], missions: Sequence[Mission], timeout_s: float, cancel: threading.Event
) -> list[FlightMonitor]:
    monitors: list[FlightMonitor] = []
    failed: list[str] = []
    for k, (view, mission) in enumerate(zip(views, missions, strict=True), start=1):
        try:
            view.wait_vehicle(timeout_s, cancel=cancel)
            monitors.append(preflight(view, mission))
        except GcsError as exc:
            failed.append(f"drone {k}: {exc}")
    if failed:
        raise GcsError("; ".join(failed))
    return monitors


def _fly_all(
    views: list[Link],
    monitors: list[FlightMonitor],
    origin: GeoOrigin,
    delays_s: Sequence[float],
    on_view: Callable[[FlightView], None],
    control: FlightControl,
    cancel: threading.Event,
) -> tuple[FlightOutcome | None, ...]:
    count = len(views)
    outcomes: list[FlightOutcome | None] = [None] * count
    errors: list[str] = []
    pending: list[list[str]] = [[] for _ in range(count)]  # actions each drone still has to do
    lock = threading.Lock()
    grounded = threading.Event()  # an RTL or a land before a drone's start: it stays down
    t0 = time.monotonic()

    def dispatch() -> None:
        """The operator's actions go to every drone (taken from whichever thread looks)."""
        while (action := control.take()) is not None:
            with lock:
                for queue in pending:
                    queue.append(action)
            if action in STOPPING:
                grounded.set()

    def one(i: int) -> None:
        view, monitor = views[i], monitors[i]
        while time.monotonic() - t0 < delays_s[i]:
            dispatch()
            if grounded.is_set() or cancel.is_set():
                return
            view.heartbeat()
            view.recv(0.2)  # keep the view's queue short while it waits
        view.drain()  # what queued while waiting is old

        last: list[FlightStatus] = []

        def on_status(status: FlightStatus) -> None:
            if cancel.is_set():
                raise GcsError("stopped watching the flight; the drones fly on as told")
            last[:] = [status]
            on_view(view_of(monitor, status, origin, drone=i + 1))

        def hook(_status: FlightStatus) -> str | None:
            dispatch()
            with lock:
                action = pending[i].pop(0) if pending[i] else None
            if action != "land":
                return action
            said(f"drone {i + 1}: " + ("landing (LAND)" if set_mode(view, LAND_MODE)
                                       else "LAND refused"))  # fmt: skip
            return None

        try:
            outcomes[i] = fly(view, monitor, on_status=on_status, hook=hook,
                              on_action=lambda d: said(f"drone {i + 1}: {d}"),
                              status_every_s=0.25)  # fmt: skip
        except GcsError as exc:
            errors.append(f"drone {i + 1}: {exc}")
            return
        # the flight ended between two snapshots: show how it stands now (landed, disarmed)
        on_view(view_of(monitor, final_status(monitor, last), origin, drone=i + 1))

    threads = [threading.Thread(target=one, args=(i,), name=f"tui-fly-{i + 1}", daemon=True)
               for i in range(count)]  # fmt: skip
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    if errors and all(o is None for o in outcomes):
        raise GcsError("; ".join(errors))
    for text in errors:
        log.warning("%s", text)
    return tuple(outcomes)


def fleet_text(outcomes: Sequence[FlightOutcome | None]) -> str:
    """The operator's result line of a fleet flight."""
    parts = []
    for k, outcome in enumerate(outcomes, start=1):
        if outcome is None:
            parts.append(f"drone {k} not started")
            continue
        head = "completed" if outcome.completed else f"NOT completed ({outcome.end})"
        parts.append(f"drone {k} {head} {len(outcome.sprayed)}/{len(outcome.plants)}")
    done = sum(1 for o in outcomes if o is not None and o.completed)
    return f"{done}/{len(outcomes)} drones completed: " + "; ".join(parts)
