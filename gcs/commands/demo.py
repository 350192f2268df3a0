"""`gcs demo`: the whole job on the paper's hillside vineyard, written to a folder.

Writes the vineyard (dem.tif, targets.csv, rows.geojson), plans it (mission.plan, plan.json,
route.png), then flies it in the simulator over MAVLink (validation.json, flight.png). With
`--drones K` the K drones fly together in one simulation (one SITL, system ids 1..K), started
at the plan's staggered starts; validation-K.json / flight-K.png per drone and the closest
approach (`min_separation_m`) printed.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

from gcs.commands._args import at_least_one, positive_float


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser(
        "demo", help="plan and fly the demo vineyard", description=__doc__
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("demo-out"),
        metavar="DIR",
        help="folder for every output (default demo-out)",
    )
    parser.add_argument(
        "--targets",
        type=at_least_one,
        default=30,
        metavar="N",
        help="plants to treat, picked at random (default 30)",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the vineyard and solvers")
    parser.add_argument(
        "--tank", type=positive_float, metavar="L", help="tank capacity: refill trips"
    )
    parser.add_argument(
        "--drones",
        type=at_least_one,
        default=1,
        metavar="K",
        help="number of drones sharing the vineyard",
    )
    parser.add_argument("--no-validate", action="store_true", help="skip the simulated flight")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gcs.commands._first_run import (
        compile_in_background,
        notice_if_compiling,
        wait_compiled,
    )
    from gcs.commands._progress import planning_progress
    from gcs.mission.planning import PlanRequest, plan_files, print_summary
    from gcs.mission.route_plot import plot_route
    from planner.errors import CapacityError
    from planner.vineyard import DEMO_DOSE_L, write_vineyard

    if args.tank is not None and args.tank < DEMO_DOSE_L:
        raise CapacityError(
            f"--tank {args.tank} L is below the dose of one plant "
            f"({DEMO_DOSE_L} L): no plant could be sprayed"
        )

    t0 = time.perf_counter()
    validating = not args.no_validate and importlib.util.find_spec("gcs.validate.run") is not None
    notice = notice_if_compiling("planner", *(("sim",) if validating else ()))
    compiling = compile_in_background("sim") if validating else None  # on the other core
    out: Path = args.out
    scenario = write_vineyard(out, n_targets=args.targets, seed=args.seed)
    print(
        f"vineyard written to {out}/ (dem.tif, targets.csv, rows.geojson), home {scenario.home_arg}"
    )
    request = PlanRequest(
        dem=scenario.dem,
        targets=scenario.targets,
        obstacles=scenario.obstacles,
        home=(scenario.home_lat_deg, scenario.home_lon_deg),
        seed=args.seed,
        tank_l=args.tank,
        drones=args.drones,
    )
    with planning_progress() as progress:
        result = plan_files(
            request, output=out / "mission.plan", report=out / "plan.json",
            on_compute=notice,
            progress=progress,
        )  # fmt: skip
    print_summary(result, sys.stdout)
    png = plot_route(
        result.route,
        result.inputs.terrain,
        result.inputs.obstacles,
        out / "route.png",
        title=f"demo vineyard: {args.targets} targets",
    )
    print(f"  wrote {png}")
    status = 0
    if not args.no_validate and importlib.util.find_spec("gcs.validate.run") is not None:
        from gcs.validate.run import validate_demo

        wait_compiled(compiling)
        flights = validate_demo(result, out)
        for flight in flights:
            check, r = flight.result, flight.result.report
            who = "" if len(flights) == 1 else f" drone {flight.drone}"
            print(
                f"  validation{who}: {'passed' if check.passed else 'FAILED'} "
                f"({r['exit_status']}, {r['waypoints_reached']}/{r['waypoints_total']} "
                f"waypoints, max cross-track {r['max_cross_track_m']} m, "
                f"x{r['real_time_factor']} real time); wrote {flight.report_path}"
            )
            for problem in check.problems:
                print(f"    - {problem}")
        if len(flights) > 1:  # flown together in one simulation: how close they came
            sep = flights[0].result.report.get("separation") or {}
            closest = sep.get("min_separation_m")
            apart = "never two in the air at once" if closest is None else (
                f"{closest:.2f} m (drones {sep['drones'][0]} and {sep['drones'][1]} at "
                f"{sep['at_s']:.0f} s)"
            )  # fmt: skip
            print(f"  drones flown together: min_separation_m {apart}, required "
                  f"{sep.get('required_m', 5.0):g} m")  # fmt: skip
        status = 0 if all(f.result.passed for f in flights) else 1
    print(f"demo done in {time.perf_counter() - t0:.1f} s; outputs in {out}/")
    return status
