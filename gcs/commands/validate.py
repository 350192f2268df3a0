"""`gcs validate MISSION.plan [MISSION-2.plan ...] --dem DEM [--obstacles GEOJSON]
[--wind SPEED,FROM_DEG] [--speedup X] [--report REPORT.json] [--plots DIR]`.

With several mission files the drones fly together in one simulation (gcs/commands/_fleet.py).

Flies the mission in the SITL over loopback MAVLink; exit 0 only when it completed within the
safety limits (1 when it flew but broke a limit or did not complete).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from gcs.commands import _fleet, _montecarlo
from gcs.commands._args import non_negative_float, parse_wind, positive_float
from gcs.commands._first_run import notice_if_compiling
from gcs.errors import MissionFileError
from gcs.mission.files import read_mission
from gcs.outputs import check_distinct_outputs, check_output_file, check_output_folder
from gcs.validate.run import ValidationLimits, validate_mission, write_outputs


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "validate", help="fly a mission in the simulator over MAVLink and judge it"
    )
    parser.add_argument("mission", help="mission file (.plan or QGC WPL 110)")
    parser.add_argument("--dem", required=True, help="terrain GeoTIFF (AMSL heights)")
    parser.add_argument("--obstacles", help="obstacles GeoJSON (clearance and collisions)")
    parser.add_argument("--wind", help="constant wind as SPEED_M_S,FROM_DEG")
    parser.add_argument(
        "--speedup", type=positive_float, default=200.0, help="simulated s per s (200)"
    )
    parser.add_argument("--report", help="write the validation report (JSON) here")
    parser.add_argument("--plots", help="write flight figures into this folder")
    parser.add_argument(
        "--model", choices=("auto", "6dof", "kinematic"), default="auto",
        help="flight model (default: the 6-DoF model)",
    )  # fmt: skip
    parser.add_argument(
        "--max-cross-track", type=non_negative_float, default=3.0, help="limit in m (3)"
    )
    parser.add_argument(
        "--min-clearance", type=non_negative_float, default=1.0, help="terrain limit, m (1)"
    )
    _montecarlo.add_arguments(parser)  # --runs N ...: Monte-Carlo (gcs/commands/_montecarlo.py)
    _fleet.add_arguments(parser)  # more missions: several drones at once (gcs/commands/_fleet.py)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if _fleet.wanted(args):  # several missions (refuses --runs: one mission per Monte-Carlo)
        return _fleet.run(args)
    if _montecarlo.wanted(args):
        return _montecarlo.run(args)
    mission = read_mission(args.mission)
    if not mission.items:
        raise MissionFileError(args.mission, "the mission has no items: nothing to fly")
    # the outputs are checked before the flight, not after minutes of it
    inputs = [
        ("mission file", args.mission),
        ("DEM (--dem)", args.dem),
        ("obstacles file (--obstacles)", args.obstacles),
    ]
    outputs = [("report (--report)", args.report)]
    if args.plots:
        outputs.append(("figure (--plots)", Path(args.plots) / "flight.png"))
    check_distinct_outputs(inputs, outputs)
    if args.report:
        check_output_file(args.report)
    if args.plots:
        check_output_folder(args.plots)
    limits = ValidationLimits(
        max_cross_track_m=args.max_cross_track, min_terrain_clearance_m=args.min_clearance
    )
    result = validate_mission(
        mission, dem_path=args.dem, obstacles_path=args.obstacles,
        wind=parse_wind(args.wind) if args.wind else None, speedup=args.speedup,
        model=args.model, limits=limits, progress=_compile_notice,
    )  # fmt: skip
    write_outputs(result, report=args.report, plots_dir=args.plots)
    r = result.report
    print(
        f"{'PASSED' if result.passed else 'FAILED'}: {r['exit_status']}, "
        f"{r['waypoints_reached']}/{r['waypoints_total']} waypoints, "
        f"{r['flight_time_s']:.0f} s flight, {r['distance_m']:.0f} m, "
        f"max cross-track {r['max_cross_track_m']} m, min clearance "
        f"{r['min_terrain_clearance_m']} m, battery {r['battery_left_pct']}%, "
        f"x{r['real_time_factor']} real time"
    )
    for problem in result.problems:
        print(f"  - {problem}", file=sys.stderr)
    return 0 if result.passed else 1


def _compile_notice(stage: str, _value: float) -> None:
    if stage == "compile":
        notice_if_compiling("sim")()
