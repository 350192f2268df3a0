"""`gcs validate mission-1.plan mission-2.plan ...`: several drones flown together.

The options `gcs validate` adds for it (`--separation`, `--start-delays`, `--plan-report`),
the run (gcs.validate.fleet: one SITL, system ids 1..K, one link) and its summary: one line
per drone as for one mission, then the closest approach of two airborne drones.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.commands._args import non_negative_float, parse_wind
from gcs.commands._start_delays import plan_separation, start_delays
from gcs.errors import GcsError, MissionFileError
from gcs.mission.files import read_mission
from gcs.outputs import check_distinct_outputs, check_output_file, check_output_folder
from gcs.validate.fleet import DEFAULT_SEPARATION_M, FleetValidation, validate_fleet
from gcs.validate.run import ValidationLimits, write_report

__all__ = ["add_arguments", "print_summary", "run", "wanted"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "more", nargs="*", metavar="MISSION",
        help="more mission files: drone k flies the k-th file, all at once in one simulation",
    )  # fmt: skip
    parser.add_argument(
        "--separation", type=non_negative_float, metavar="M",
        help=f"several drones: the least distance in the air, m (default: the plan report's, "
        f"else {DEFAULT_SEPARATION_M:g})",
    )  # fmt: skip
    parser.add_argument(
        "--start-delays", metavar="S1,S2,...",
        help="several drones: each drone's start after the first's, s (default: the plan "
        "report's start_delays_s, else those gcs plan wrote into the mission files)",
    )  # fmt: skip
    parser.add_argument(
        "--plan-report", metavar="PLAN.json",
        help="the report `gcs plan --drones K --report` wrote: its start delays and separation",
    )  # fmt: skip


def wanted(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "more", None))


def run(args: argparse.Namespace) -> int:
    if getattr(args, "runs", None) is not None or getattr(args, "seed", None) is not None:
        raise GcsError("--runs / --seed take one mission file: validate the drones together "
                       "without them, or each mission alone with them")  # fmt: skip
    files = [args.mission, *args.more]
    missions = [read_mission(f) for f in files]
    for f, m in zip(files, missions, strict=True):
        if not m.items:
            raise MissionFileError(f, "the mission has no items: nothing to fly")
    k = len(missions)
    names = ["flight.png" if d == 1 else f"flight-{d}.png" for d in range(1, k + 1)]
    inputs = [(f"mission file {d}", f) for d, f in enumerate(files, start=1)]
    inputs += [("DEM (--dem)", args.dem), ("obstacles file (--obstacles)", args.obstacles)]
    outputs: list[tuple[str, str | Path | None]] = [("report (--report)", args.report)]
    if args.plots:
        outputs += [(f"figure (--plots) of drone {d}", Path(args.plots) / n)
                    for d, n in enumerate(names, start=1)]  # fmt: skip
    check_distinct_outputs(inputs, outputs)
    if args.report:
        check_output_file(args.report)
    if args.plots:
        check_output_folder(args.plots)
    plan = plan_separation(args.plan_report)
    separation = args.separation
    if separation is None:
        separation = float(plan.get("required_m", DEFAULT_SEPARATION_M))
    limits = ValidationLimits(
        max_cross_track_m=args.max_cross_track, min_terrain_clearance_m=args.min_clearance
    )
    fleet = validate_fleet(
        missions, dem_path=args.dem, obstacles_path=args.obstacles,
        wind=parse_wind(args.wind) if args.wind else None, speedup=args.speedup,
        model=args.model, limits=limits,
        start_delays_s=start_delays(args.start_delays, plan, missions),
        separation_m=separation, plots_dir=args.plots, plot_names=names,
    )  # fmt: skip
    if args.report:
        report = {**fleet.report, "reports": [r.report for r in fleet.results]}
        write_report(report, args.report)
    print_summary(fleet)
    return 0 if fleet.passed else 1


def print_summary(fleet: FleetValidation, out: Any = None) -> None:
    """One line per drone, then the separation line; the problems on stderr."""
    out = out or sys.stdout
    for d, result in enumerate(fleet.results, start=1):
        r = result.report
        delay = fleet.report["start_delays_s"].get(str(d), 0.0)
        print(
            f"drone {d} (sysid {d}, start +{delay:.0f} s): "
            f"{'PASSED' if result.passed else 'FAILED'}: {r['exit_status']}, "
            f"{r['waypoints_reached']}/{r['waypoints_total']} waypoints, "
            f"{r['flight_time_s']:.0f} s flight, {r['distance_m']:.0f} m, "
            f"max cross-track {r['max_cross_track_m']} m, min clearance "
            f"{r['min_terrain_clearance_m']} m, battery {r['battery_left_pct']}%",
            file=out,
        )
    sep = fleet.report["separation"]
    verdict = "PASSED" if fleet.passed else "FAILED"
    if fleet.approach is None:
        print(f"{verdict}: {len(fleet.results)} drones; never two in the air at once "
              f"(min_separation_m none, required {sep['required_m']:g} m)", file=out)  # fmt: skip
    else:
        a, b = fleet.approach.drones
        print(
            f"{verdict}: {len(fleet.results)} drones flown together; min_separation_m "
            f"{fleet.approach.distance_m:.2f} (drones {a} and {b} at {fleet.approach.t_s:.0f} s; "
            f"required {sep['required_m']:g} m)",
            file=out,
        )
    for problem in fleet.problems:
        print(f"  - {problem}", file=sys.stderr)
