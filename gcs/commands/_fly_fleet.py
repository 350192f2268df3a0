"""`gcs fly mission-1.plan mission-2.plan ... --connect URL`: K vehicles on one link.

Drone k flies the k-th file and is the vehicle with system id k (`--sysids` to choose others).
Over the one connection (a MAVLink router, `gcs sim --vehicles K`, a telemetry radio network)
each drone gets its own Link view (gcs.mavlink.link.Link.for_system): pre-flight checks for
every drone first (all must pass), one question (unless --yes), then each drone is armed and
started at its delay (gcs.commands._start_delays: `--start-delays`, the plan report's, or
the mission files') and followed by gcs.mavlink.flight.fly in its own thread. One status line
per drone;
Ctrl-C asks once and the answer (RTL, pause, continue) goes to every drone in the air, and an
RTL cancels the starts still waiting. One flight report and telemetry log per drone
(`--report flight.json` -> flight-1.json, flight-1.tlog, flight-2.json, ...). Exit 0 only when
every drone completed its mission.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path
from typing import Any

from gcs.commands._start_delays import plan_separation, start_delays
from gcs.errors import GcsError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.flight import FlightMonitor, FlightOutcome, FlightStatus, TlogLink, fly, preflight
from gcs.mavlink.flight_report import flight_report, write_flight_report
from gcs.mavlink.link import parse_signing_key
from gcs.mission.items import Mission
from gcs.outputs import check_output_file

__all__ = ["add_arguments", "run", "wanted"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "more", nargs="*", metavar="MISSION",
        help="more mission files: drone k flies the k-th, all on the one --connect link",
    )  # fmt: skip
    parser.add_argument("--sysids", metavar="ID1,ID2,...",
                        help="several drones: their system ids (default 1, 2, ...)")  # fmt: skip
    parser.add_argument(
        "--start-delays", metavar="S1,S2,...",
        help="several drones: each one's start after the first's, s (default: the plan "
        "report's start_delays_s, else those gcs plan wrote into the mission files)",
    )  # fmt: skip
    parser.add_argument("--plan-report", metavar="PLAN.json",
                        help="several drones: the plan report with their start delays")  # fmt: skip


def wanted(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "more", None))


def _numbers(text: str, what: str, k: int, kind: type) -> list[Any]:
    try:
        values = [kind(x) for x in text.split(",")]
    except ValueError:
        raise GcsError(f"{what}: expected {k} comma-separated numbers, got {text!r}") from None
    if len(values) != k:
        raise GcsError(f"{what} gives {len(values)} values for {k} drones")
    return values


def _paths(
    report: Path | None, missions: list[Path], k: int
) -> tuple[list[Path | None], list[Path]]:
    from gcs.mavlink.flight import tlog_path_for

    reports: list[Path | None] = [
        None if report is None else report.with_name(f"{report.stem}-{d}{report.suffix}")
        for d in range(1, k + 1)
    ]
    tlogs = [tlog_path_for(r, m) for r, m in zip(reports, missions, strict=True)]
    return reports, tlogs


class _Lines:
    """One status line per drone: a live block on a terminal, plain lines every 5 s otherwise."""

    def __init__(self, k: int) -> None:
        self.k = k
        self.lines = ["waiting"] * k
        self.lock = threading.Lock()
        self._live: Any = None
        self._last_plain = [-1e9] * k
        if sys.stdout.isatty():
            try:
                from rich.live import Live
            except ImportError:
                pass
            else:
                self._live = Live("", refresh_per_second=4, transient=False)
                self._live.start()

    def status(self, drone: int, status: FlightStatus) -> None:
        text = f"drone {drone}: {status.line()}"
        with self.lock:
            self.lines[drone - 1] = text
            if self._live is not None:
                self._live.update("\n".join(self.lines))
            elif status.flight_time_s - self._last_plain[drone - 1] >= 5.0:
                self._last_plain[drone - 1] = status.flight_time_s
                print(text, flush=True)

    def say(self, text: str) -> None:
        with self.lock:
            if self._live is not None:
                self._live.console.print(text)
            else:
                print(text, flush=True)

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()


def run(args: argparse.Namespace, read: Any) -> int:
    """Fly every mission file on its vehicle (see the module docstring); `read` reads and
    checks one mission file (gcs.commands.fly._read)."""
    files = [Path(args.mission), *map(Path, args.more)]
    missions: list[Mission] = [read(str(f)) for f in files]
    k = len(missions)
    sysids = list(range(1, k + 1))
    if args.sysids:
        sysids = [int(x) for x in _numbers(args.sysids, "--sysids", k, int)]
    if len(set(sysids)) != k or any(not 1 <= s <= 255 for s in sysids):
        raise GcsError("--sysids: one distinct system id 1..255 per drone")
    delays = start_delays(args.start_delays, plan_separation(args.plan_report), missions)
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    reports, tlogs = _paths(args.report, files, k)
    for path in [*(r for r in reports if r is not None), *tlogs]:
        check_output_file(path)
    base = TlogLink(args.connect, signing_key=key, tlog=None)
    with base:
        views = [base.for_system(s, tlog=t) for s, t in zip(sysids, tlogs, strict=True)]
        try:
            monitors = _preflight_all(args, views, missions, sysids)
            if not args.yes and not _confirm(k, monitors):
                print("not flown", file=sys.stderr)
                return 1
            outcomes = _fly_all(views, monitors, delays)
        finally:
            for view in views:
                view.close()
    done = 0
    for d, (outcome, view, report_path, tlog) in enumerate(
        zip(outcomes, views, reports, tlogs, strict=True), start=1
    ):
        if outcome is None:
            print(f"drone {d}: not started", flush=True)
            continue
        assert view.vehicle is not None
        offset = 1 if view.vehicle.firmware == "ardupilot" else 0
        report = flight_report(outcome, mission_path=files[d - 1], tlog_path=tlog,
                               seq_offset=offset)  # fmt: skip
        if report_path is not None:
            write_flight_report(report, report_path)
        done += bool(outcome.completed)
        verdict = "mission completed" if outcome.completed else f"flight ended ({outcome.end})"
        where = f"; wrote {report_path}" if report_path is not None else ""
        print(
            f"drone {d} (sysid {sysids[d - 1]}): {verdict}: {len(outcome.sprayed)}/"
            f"{len(outcome.plants)} plants sprayed, {outcome.flight_time_s:.0f} s flown; "
            f"telemetry log {tlog}{where}",
            flush=True,
        )
    print(f"{done}/{k} drones completed their missions", flush=True)
    return 0 if done == k else 1


def _preflight_all(
    args: argparse.Namespace, views: list[TlogLink], missions: list[Mission], sysids: list[int]
) -> list[FlightMonitor]:
    monitors: list[FlightMonitor] = []
    failed: list[str] = []
    for d, (view, mission) in enumerate(zip(views, missions, strict=True), start=1):
        try:
            view.wait_vehicle(args.timeout)
            monitor = preflight(view, mission, min_battery_pct=args.min_battery)
        except GcsError as exc:
            failed.append(f"drone {d} (sysid {sysids[d - 1]}): {exc}")
            continue
        monitors.append(monitor)
        print(
            f"drone {d}: pre-flight checks passed: vehicle {sysids[d - 1]}, mission verified, "
            f"{len(monitor.plants)} plants, battery {monitor.battery_pct:.0f}%",
            flush=True,
        )
    if failed:
        raise GcsError("; ".join(failed))
    return monitors


def _confirm(k: int, monitors: list[FlightMonitor]) -> bool:
    if not sys.stdin.isatty():
        raise GcsError("no terminal to confirm arming on: give --yes to fly without asking")
    plants = sum(len(m.plants) for m in monitors)
    answer = input(f"{k} drones, {plants} plants: arm and fly them all? [y/N] ")
    return answer.strip().lower() in ("y", "yes")


def _fly_all(
    views: list[TlogLink], monitors: list[FlightMonitor], delays: list[float]
) -> list[FlightOutcome | None]:
    """Each drone in its own thread, started at its delay; Ctrl-C asks once for all."""
    k = len(views)
    lines = _Lines(k)
    outcomes: list[FlightOutcome | None] = [None] * k
    errors: list[str] = []
    pending: list[str | None] = [None] * k  # an operator action each drone still has to do
    cancel = threading.Event()  # RTL before a drone's turn: it stays on the ground
    t0 = time.monotonic()

    def hook_for(i: int) -> Any:
        def hook(_status: FlightStatus) -> str | None:
            action, pending[i] = pending[i], None
            return action

        return hook

    def one(i: int) -> None:
        view = views[i]
        while time.monotonic() - t0 < delays[i]:
            if cancel.wait(0.2):
                return
            view.heartbeat()
        view.drain()  # what queued while waiting is old
        lines.say(f"drone {i + 1}: starting (+{time.monotonic() - t0:.0f} s)")
        try:
            outcomes[i] = fly(
                view, monitors[i], on_status=lambda s: lines.status(i + 1, s),
                hook=hook_for(i), on_action=lambda text: lines.say(f"drone {i + 1}: {text}"),
            )  # fmt: skip
        except GcsError as exc:
            errors.append(f"drone {i + 1}: {exc}")

    threads = [threading.Thread(target=one, args=(i,), name=f"fly-{i + 1}", daemon=True)
               for i in range(k)]  # fmt: skip
    for t in threads:
        t.start()
    try:
        while any(t.is_alive() for t in threads):
            try:
                for t in threads:
                    t.join(0.2)
            except KeyboardInterrupt:
                action = _ask_all(lines)
                if action == "rtl":
                    cancel.set()
                if action:
                    for i in range(k):
                        pending[i] = action
    finally:
        lines.close()
    for text in errors:
        print(text, file=sys.stderr)
    return outcomes


def _ask_all(lines: _Lines) -> str | None:
    choices = {"r": "rtl", "rtl": "rtl", "p": "pause", "pause": "pause", "c": "continue",
               "continue": "continue", "": None}  # fmt: skip
    lines.say("\n".join(lines.lines))
    while True:
        try:
            answer = input("every drone: [r]tl, [p]ause or [c]ontinue? ")
        except (EOFError, KeyboardInterrupt):
            print("rtl")
            return "rtl"
        choice = answer.strip().lower()
        if choice in choices:
            return choices[choice]
        print("answer r, p or c")
