"""`gcs plan`: load DEM, targets and obstacles, plan the route, write the mission(s) and report."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.commands._args import at_least_one, lat_lon_arg, non_negative_float, positive_float

if TYPE_CHECKING:
    from gcs.mission.planning import PlanRequest


def add_planning_arguments(parser: argparse.ArgumentParser) -> None:
    """Flags shared by `gcs plan` and `gcs demo`."""
    parser.add_argument(
        "--home",
        type=lat_lon_arg,
        action="append",
        metavar="LAT,LON",
        help="launch point (default: centre of the targets' south edge); with several drones "
        "give it once per drone for their own launch points (drone 1 first)",
    )
    parser.add_argument(
        "--clearance",
        type=non_negative_float,
        default=1.0,
        metavar="M",
        help="safety clearance from terrain and obstacles (default 1.0 m)",
    )
    parser.add_argument(
        "--voxel",
        type=positive_float,
        default=0.5,
        metavar="M",
        help="voxel size of the path-planning grid (default 0.5 m)",
    )
    parser.add_argument(
        "--speed",
        type=positive_float,
        default=5.0,
        metavar="M_S",
        help="cruise speed (default 5 m/s)",
    )
    parser.add_argument(
        "--spray-height",
        type=positive_float,
        default=4.0,
        metavar="M",
        help="height of the spraying waypoint above the plant (default 4 m)",
    )
    parser.add_argument(
        "--solver",
        choices=("auto", "ga", "nn"),
        default="auto",
        help="tour solver: auto (best), ga (the paper's NN+GA), nn",
    )
    parser.add_argument("--tank", type=positive_float, metavar="L", help="tank capacity in litres")
    parser.add_argument(
        "--dose",
        type=non_negative_float,
        default=0.25,
        metavar="L",
        help="litres per plant when the targets file gives none (default 0.25)",
    )
    parser.add_argument(
        "--drones", type=at_least_one, default=1, metavar="K", help="number of drones"
    )
    parser.add_argument(
        "--separation",
        type=positive_float,
        default=5.0,
        metavar="M",
        help="with several drones: metres between their launch pads, drone 1 at home (default 5)",
    )
    parser.add_argument(
        "--objective",
        choices=("distance", "makespan"),
        default="makespan",
        help="with several drones: all done soonest (makespan) or least distance",
    )
    parser.add_argument(
        "--max-flight",
        type=positive_float,
        metavar="S",
        help="battery limit: longest flight of one sortie in seconds",
    )
    parser.add_argument(
        "--refill",
        type=lat_lon_arg,
        action="append",
        default=[],
        metavar="LAT,LON",
        help="extra refill point (repeatable); home is one",
    )
    parser.add_argument(
        "--refill-mode",
        choices=("land", "loiter"),
        default="land",
        help="at a refill: land and take off again, or hover and wait",
    )
    parser.add_argument(
        "--alt-frame",
        choices=("relative", "amsl", "terrain"),
        default="relative",
        help="altitude frame of the mission items",
    )
    parser.add_argument(
        "--spray-action",
        choices=("sprayer", "servo", "relay"),
        default="sprayer",
        help="spray on/off command (DO_SPRAYER for ArduPilot)",
    )
    parser.add_argument("--firmware", choices=("ardupilot", "px4"), default="ardupilot")
    parser.add_argument(
        "--airframe",
        choices=("sprayer", "q4t"),
        default="sprayer",
        help="vehicle for the energy budget and pump rate: 25 kg sprayer (10 L tank) or Q4T 5 kg",
    )
    parser.add_argument(
        "--battery",
        type=positive_float,
        metavar="WH",
        help="battery capacity in Wh (default: the airframe's); each sortie must fit it less "
        "the reserve, by the simulator's energy model",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed of the solvers")
    parser.add_argument(
        "--no-fence",
        action="store_true",
        help="no geofence and rally points in the mission (default: an inclusion polygon 6 m "
        "around the flight, home and depots, building exclusions, the ceiling 10 m over the "
        "highest item; rally points at home and each refill depot)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser("plan", help="plan a spraying mission", description=__doc__)
    parser.add_argument("--dem", required=True, type=Path, help="DEM GeoTIFF (any CRS)")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument(
        "--targets",
        type=Path,
        help="plants to treat: CSV (lat,lon[,id,dose_l]), GeoJSON, Shapefile, GeoPackage or "
        "KML points (FILE.gpkg:LAYER picks a layer)",
    )
    what.add_argument(
        "--field", type=Path, help="or a field polygon (GeoJSON, Shapefile, GPKG, KML) to cover"
    )
    what.add_argument(
        "--prescription",
        type=Path,
        metavar="DOSES.tif",
        help="or a prescription map: a GeoTIFF of litres per cell (or L/ha by its unit); each "
        "cell above --threshold becomes a target with its dose",
    )
    parser.add_argument(
        "--threshold",
        type=non_negative_float,
        default=0.0,
        metavar="DOSE",
        help="with --prescription: treat cells whose value is above this (map's unit; default 0)",
    )
    parser.add_argument(
        "--plants",
        type=Path,
        help="with --prescription: the plants (any targets file); each takes its cell's dose, "
        "plants in cells at or below the threshold are left out",
    )
    parser.add_argument(
        "--spacing",
        type=positive_float,
        default=3.0,
        metavar="M",
        help="with --field: distance between lanes (default 3 m)",
    )
    parser.add_argument(
        "--angle",
        type=float,
        metavar="DEG",
        help="with --field: lane heading in degrees from east (default: along the longest edge)",
    )
    parser.add_argument(
        "--margin",
        type=non_negative_float,
        default=1.0,
        metavar="M",
        help="with --field: keep lanes this far inside the boundary (default 1 m)",
    )
    parser.add_argument(
        "--obstacles", type=Path, help="GeoJSON, Shapefile, GPKG or KML of rows, buildings, trees"
    )
    add_planning_arguments(parser)
    parser.add_argument(
        "-o",
        "--output",
        required=True,
        type=Path,
        metavar="MISSION.plan",
        help="mission file to write (.plan, or .waypoints/.txt for WPL 110)",
    )
    parser.add_argument("--report", type=Path, metavar="PLAN.json", help="JSON plan report")
    parser.add_argument(
        "--max-items",
        type=at_least_one,
        metavar="N",
        help="the autopilot's mission storage, home included (ArduCopter: 650 on a 16 KB "
        "board, 1306 on a 32 KB one): a longer mission is split at its refill landings into "
        "parts, MISSION-partJ.plan, flown one after another",
    )
    parser.add_argument(
        "--no-progress", action="store_true", help="no progress bars (they show on a terminal)"
    )
    parser.add_argument(
        "--plot",
        type=Path,
        metavar="ROUTE.png",
        help="route figure (3-D and top view over a hillshade)",
    )
    parser.set_defaults(func=run)


def request_from_args(args: argparse.Namespace) -> PlanRequest:
    from gcs.mission.planning import PlanRequest

    return PlanRequest(
        dem=args.dem,
        targets=args.targets,
        obstacles=args.obstacles,
        field=args.field,
        prescription=args.prescription,
        threshold=args.threshold,
        plants=args.plants,
        spacing_m=args.spacing,
        angle_deg=args.angle,
        margin_m=args.margin,
        home=args.home[0] if args.home else None,
        pads=tuple(args.home[1:]) if args.home else (),
        max_items=args.max_items,
        clearance_m=args.clearance,
        voxel_m=args.voxel,
        speed_m_s=args.speed,
        spray_height_m=args.spray_height,
        solver=args.solver,
        tank_l=args.tank,
        dose_l=args.dose,
        drones=args.drones,
        objective=args.objective,
        max_sortie_s=args.max_flight,
        refill=tuple(args.refill),
        refill_mode=args.refill_mode,
        alt_frame=args.alt_frame,
        spray_action=args.spray_action,
        firmware=args.firmware,
        airframe=args.airframe,
        battery_wh=args.battery,
        seed=args.seed,
        fence=not getattr(args, "no_fence", False),
        separation_m=args.separation,
    )


def run(args: argparse.Namespace) -> int:
    from gcs.commands._first_run import notice_if_compiling
    from gcs.commands._progress import planning_progress
    from gcs.mission.planning import plan_files, print_summary

    with planning_progress(not args.no_progress) as progress:
        result = plan_files(
            request_from_args(args), output=args.output, report=args.report, plot=args.plot,
            on_compute=notice_if_compiling("planner"), progress=progress,
        )  # fmt: skip
    print_summary(result, sys.stdout)
    return 0
