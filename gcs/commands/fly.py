"""`gcs fly MISSION.plan --connect URL [--signing-key HEX] [--yes] [--report flight.json]`.

Several mission files fly several drones on the one link (gcs/commands/_fly_fleet.py).

Pre-flight checks (mavlink.flight.preflight), "arm and fly?" (skipped with --yes), arm, AUTO, then
a live status line until the flight ends. Ctrl-C asks: RTL, pause (BRAKE, else LOITER) or
continue (a second Ctrl-C or end of input at that question means RTL). The telemetry log
(.tlog, every message received, pymavlink's format) goes next to the report, or next to the
mission. Exit 0 only when the mission completed with every plant sprayed, 1 when the flight
ended otherwise, 2 for bad input or a failed pre-flight check (one line).
"""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any

from gcs.commands import _fly_fleet, _fly_parts
from gcs.commands._args import add_link_arguments, non_negative_float
from gcs.errors import GcsError, MissionError, MissionFileError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.flight import FlightOutcome, FlightStatus, TlogLink, fly, preflight, tlog_path_for
from gcs.mavlink.flight_report import flight_report, write_flight_report
from gcs.mavlink.link import Link, parse_signing_key
from gcs.mission.files import read_mission
from gcs.mission.items import Mission
from gcs.outputs import check_output_file

_CHOICES = {"r": "rtl", "rtl": "rtl", "p": "pause", "pause": "pause", "c": "continue",
            "continue": "continue", "": None}  # fmt: skip


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "fly", help="check, arm and fly a mission already uploaded, with a live status line"
    )
    parser.add_argument("mission", nargs="?", help="the mission file uploaded to the vehicle")
    add_link_arguments(parser)
    parser.add_argument("--yes", action="store_true", help="do not ask before arming")
    parser.add_argument("--report", type=Path, metavar="FLIGHT.json", help="flight report")
    parser.add_argument("--tlog", type=Path, help="telemetry log (default: next to the report)")
    parser.add_argument(
        "--min-battery", type=non_negative_float, default=40.0, metavar="PCT",
        help="refuse to take off below this battery level (default 40%%)",
    )  # fmt: skip
    parser.add_argument("--resume", type=Path, metavar="FLIGHT.json",
                        help="fly the plants a stopped flight left unsprayed")  # fmt: skip
    parser.add_argument("--dem", type=Path,
                        help="with --resume: plan the way to the first unsprayed plant over this "
                        "DEM (default: the original path, without re-spraying)")  # fmt: skip
    parser.add_argument("--obstacles", type=Path, help="with --dem: obstacles (GeoJSON)")
    parser.add_argument("--clearance", type=non_negative_float, default=1.0, metavar="M",
                        help="with --dem: safety clearance of that path (default 1 m)")  # fmt: skip
    _fly_fleet.add_arguments(parser)  # more mission files: K drones on one link
    _fly_parts.add_arguments(parser)  # or the parts of one drone's mission, in turn
    parser.set_defaults(func=run)


def _read(path: str) -> Mission:
    mission = read_mission(path)
    if not mission.items:
        raise MissionFileError(path, "the mission has no items: nothing to fly")
    try:
        mission.check_flyable()
    except MissionError as exc:
        raise MissionFileError(path, str(exc)) from None
    return mission


class _Screen:
    """The status line: rich's live line on a terminal, a plain line every 5 s otherwise."""

    def __init__(self) -> None:
        self.tty = sys.stdout.isatty()
        self._live: Any = None
        self._last_plain = -1e9
        if self.tty:
            try:
                from rich.live import Live
            except ImportError:
                self.tty = False
            else:
                self._live = Live("", refresh_per_second=4, transient=False)
                self._live.start()

    def status(self, status: FlightStatus) -> None:
        if self._live is not None:
            self._live.update(status.line())
        elif status.flight_time_s - self._last_plain >= 5.0 or status.flight_time_s < 0.5:
            self._last_plain = status.flight_time_s
            print(status.line(), flush=True)

    def say(self, text: str) -> None:
        if self._live is not None:
            self._live.console.print(text)
        else:
            print(text, flush=True)

    def pause(self) -> None:
        if self._live is not None:
            self._live.stop()

    def resume(self) -> None:
        if self._live is not None:
            self._live.start()

    def close(self) -> None:
        if self._live is not None:
            self._live.stop()


def _ask(link: Link, screen: _Screen, status: FlightStatus) -> str | None:
    """Ctrl-C: the operator chooses; our heartbeat keeps going while the question waits (a
    silent ground station trips the vehicle's GCS failsafe)."""
    screen.pause()
    stop = threading.Event()

    def beat() -> None:
        while not stop.wait(0.5):
            try:
                link.heartbeat()
            except GcsError:
                return

    beating = threading.Thread(target=beat, daemon=True)
    beating.start()
    try:
        while True:
            try:
                answer = input(f"\n{status.line()}\n[r]tl, [p]ause or [c]ontinue? ")
            except (EOFError, KeyboardInterrupt):
                print("rtl")
                return "rtl"
            choice = answer.strip().lower()
            if choice in _CHOICES:
                return _CHOICES[choice]
            print("answer r, p or c")
    finally:
        stop.set()
        beating.join(1.0)
        screen.resume()


def _confirm(mission: Mission, path: str, monitor_status: FlightStatus) -> bool:
    if not sys.stdin.isatty():
        raise GcsError("no terminal to confirm arming on: give --yes to fly without asking")
    answer = input(
        f"{path}: {len(mission.items)} items, {monitor_status.plants_total} plants, battery "
        f"{monitor_status.battery_pct:.0f}%: arm and fly? [y/N] "
    )
    return answer.strip().lower() in ("y", "yes")


def run(args: argparse.Namespace) -> int:
    if args.resume is not None:
        return _resume(args)
    if not args.mission:
        raise GcsError("give the mission file (or --resume FLIGHT.json)")
    if _fly_parts.wanted(args):
        return _fly_parts.run(args, _read, fly_file)
    if _fly_fleet.wanted(args):
        return _fly_fleet.run(args, _read)
    return fly_file(args, Path(args.mission), _read(args.mission))


def fly_file(
    args: argparse.Namespace,
    mission_path: Path,
    mission: Mission,
    *,
    earlier_sprayed: tuple[str, ...] = (),
    resumed_from: Path | None = None,
) -> int:
    """Pre-flight, confirm, fly `mission` (already on the vehicle) and write the report."""
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    report_path: Path | None = args.report
    if report_path is not None:
        check_output_file(report_path)
    tlog = args.tlog or tlog_path_for(report_path, mission_path)
    check_output_file(tlog)
    screen: _Screen | None = None
    with TlogLink(args.connect, signing_key=key, tlog=tlog) as link:
        try:
            vehicle = link.wait_vehicle(args.timeout)
            monitor = preflight(link, mission, min_battery_pct=args.min_battery)
            print(
                f"pre-flight checks passed: vehicle {vehicle.system_id}, mission verified, "
                f"{len(monitor.plants)} plants, battery {monitor.battery_pct:.0f}%",
                flush=True,
            )
            first = monitor.status(0.0)
            if not args.yes and not _confirm(mission, str(mission_path), first):
                print("not flown", file=sys.stderr)
                return 1
            screen = _Screen()
            shown = screen
            outcome = fly(
                link, monitor, on_status=shown.status,
                on_interrupt=lambda status: _ask(link, shown, status),
                on_action=shown.say,
            )  # fmt: skip
        finally:
            if screen is not None:
                screen.close()
    offset = 1 if vehicle.firmware == "ardupilot" else 0
    report = flight_report(
        outcome, mission_path=mission_path, tlog_path=tlog, seq_offset=offset,
        earlier_sprayed=earlier_sprayed, resumed_from=resumed_from,
    )  # fmt: skip
    if report_path is not None:
        write_flight_report(report, report_path)
    _summary(outcome, report, report_path, tlog)
    return 0 if outcome.completed else 1


def _summary(
    outcome: FlightOutcome, report: dict[str, Any], report_path: Path | None, tlog: Path
) -> None:
    used = report["battery_used_pct"]
    battery = "" if used is None else f", battery used {used:.0f}%"
    verdict = "mission completed" if outcome.completed else f"flight ended ({outcome.end})"
    print(
        f"{verdict}: {len(outcome.sprayed)}/{len(outcome.plants)} plants sprayed, "
        f"{outcome.flight_time_s:.0f} s flown{battery}",
        flush=True,
    )
    if not outcome.completed and report["stopped_at_item"] is not None:
        print(f"  stopped at item {report['stopped_at_item']}; unsprayed: "
              f"{', '.join(report['unsprayed']) or 'none'}")  # fmt: skip
    if outcome.partly_sprayed:
        print(f"  partly sprayed (the hover was cut short): {', '.join(outcome.partly_sprayed)}")
    print(f"  telemetry log {tlog}")
    if report_path is not None:
        print(f"  wrote {report_path}")
    elif not outcome.completed:
        print("  no report written (--report): gcs fly --resume needs one")


def _resume(args: argparse.Namespace) -> int:
    """--resume FLIGHT.json: the mission from the first unsprayed plant (gcs.mavlink.flight_resume),
    written next to the report, uploaded and verified, then flown like any other."""
    from gcs.mavlink.flight_report import read_flight_report
    from gcs.mavlink.flight_resume import resume_mission
    from gcs.mavlink.link import upload
    from gcs.mission.files import write_plan

    old_report: Path = args.resume
    doc = read_flight_report(old_report)
    if args.mission:
        raise GcsError("give either the mission file or --resume FLIGHT.json, not both")
    mission_path = Path(doc["mission"])
    if not mission_path.is_absolute() and not mission_path.exists():
        mission_path = old_report.parent / mission_path
    original = _read(str(mission_path))
    sprayed = tuple(str(x) for x in doc["field_sprayed"])
    leg = None
    if args.dem is not None:
        from gcs.mavlink.flight_resume import planner_leg

        leg = planner_leg(original, dem_path=args.dem, obstacles_path=args.obstacles,
                          clearance_m=args.clearance)  # fmt: skip
    elif args.obstacles is not None:
        raise GcsError("--obstacles needs --dem (the planner plans over the terrain)")
    plan = resume_mission(original, sprayed, leg=leg)
    if args.report is None:
        args.report = old_report.with_name(f"{old_report.stem}-resumed{old_report.suffix}")
    check_output_file(args.report)
    resumed_path = args.report.with_suffix(".plan")
    check_output_file(resumed_path)
    write_plan(plan.mission, resumed_path)
    print(
        f"resuming at {plan.first_id}: {plan.remaining} plants left "
        f"({len(sprayed)} sprayed before), way there: {plan.via}; wrote {resumed_path}",
        flush=True,
    )
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    result = upload(args.connect, plan.mission, signing_key=key, timeout_s=args.timeout)
    print(f"uploaded {len(plan.mission.items)} items; verified by download in "
          f"{result.verify_s:.2f} s", flush=True)  # fmt: skip
    return fly_file(
        args, resumed_path, plan.mission, earlier_sprayed=sprayed, resumed_from=old_report
    )
