"""`gcs sim --dem DEM --home LAT,LON --connect URL [--speedup X] [--wind SPEED,FROM_DEG]`.

A standalone SITL vehicle (ArduCopter 4.5-like, sysid 1) that QGroundControl, MAVProxy, DroneKit
or MAVSDK can fly, several at once; runs until interrupted. The flight model is compiled before
the link opens, so the vehicle never heartbeats before it can fly.

Several vehicles in one simulation: `--home` repeated (one pad each), or `--plan` repeated (each
vehicle at its plan file's home, e.g. mission-1.plan .. mission-K.plan of `gcs plan --drones
K`), or `--vehicles K` with one home (pads `--spacing` metres apart eastwards). Vehicle k has
system id k; all share the port given by `--connect`, the terrain, the wind and the clock.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from gcs.commands._args import at_least_one, parse_lat_lon, parse_wind, positive_float
from gcs.errors import GcsError, LinkError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import parse_signing_key

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("sim", help="run the simulator as a MAVLink vehicle (SITL)")
    parser.add_argument("--dem", help="terrain GeoTIFF (AMSL heights)")
    parser.add_argument(
        "--home", action="append", default=[],
        help="home as LAT,LON (degrees); repeat it for several vehicles (system ids 1, 2, ...)",
    )  # fmt: skip
    parser.add_argument(
        "--plan", action="append", default=[], metavar="FILE",
        help="a vehicle at this plan file's home; repeat it (mission-1.plan, mission-2.plan ...)",
    )  # fmt: skip
    parser.add_argument(
        "--vehicles", type=at_least_one,
        help="how many vehicles (default: one per --home or --plan)",
    )  # fmt: skip
    parser.add_argument(
        "--spacing", type=positive_float, default=5.0,
        help="metres between pads when --vehicles exceeds the homes given (default 5)",
    )  # fmt: skip
    parser.add_argument(
        "--connect", required=True,
        help="where to talk MAVLink: udpout:127.0.0.1:14550 (to a GCS) or udpin:0.0.0.0:14550",
    )  # fmt: skip
    parser.add_argument(
        "--speedup", type=positive_float, default=1.0, help="simulated seconds per second"
    )
    parser.add_argument("--wind", help="constant wind as SPEED_M_S,FROM_DEG")
    parser.add_argument("--signing-key", help="MAVLink 2 signing key: refuse unsigned messages")
    parser.add_argument(
        "--signing-state",
        metavar="FILE",
        help="where the signing clock is kept across restarts, as ArduPilot keeps it "
        "(default ~/.local/state/spray-gcs/sitl-signing-1.txt)",
    )
    parser.add_argument(
        "--model", choices=("auto", "6dof", "kinematic"), default="auto",
        help="flight model (default: the 6-DoF model when available)",
    )  # fmt: skip
    parser.add_argument("--duration", type=positive_float, help="stop after this many wall seconds")
    parser.set_defaults(func=run)


def vehicle_homes(args: argparse.Namespace) -> list[tuple[float, float]]:
    """The pads of the vehicles `gcs sim` runs (see the module docstring)."""
    from gcs.mission.files import read_mission

    homes = [parse_lat_lon(h) for h in args.home]
    homes += [(m.home_lat_deg, m.home_lon_deg) for m in map(read_mission, args.plan)]
    if not homes:
        raise GcsError("give --home LAT,LON (or --plan FILE) for the vehicle")
    count = args.vehicles or len(homes)
    if count < len(homes):
        raise GcsError(f"--vehicles {count} but {len(homes)} homes given")
    if count > len(homes):
        if len(homes) != 1:
            raise GcsError(f"--vehicles {count} needs one home, or one per vehicle")
        from planner.geo import GeoOrigin, enu_to_geodetic

        origin = GeoOrigin(lat_deg=homes[0][0], lon_deg=homes[0][1], alt_m=0.0)
        for k in range(1, count):
            lat, lon, _ = enu_to_geodetic(origin, np.array([k * args.spacing, 0.0, 0.0]))
            homes.append((float(lat), float(lon)))
    return homes


def run(args: argparse.Namespace) -> int:
    from sim.sitl.sitl import Sitl, build_fleet, warm_up

    homes = vehicle_homes(args)
    wind = parse_wind(args.wind) if args.wind else None
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    endpoint = parse_connection(args.connect)  # sim/ takes the string as it is: check it here
    if endpoint.scheme == "serial":
        raise LinkError(f"connection {args.connect!r}: the simulator talks over UDP or TCP only")
    fleet = build_fleet(homes, dem_path=args.dem, wind=wind, model=args.model)
    model_name = type(fleet[0].model).__name__
    if model_name != "KinematicModel":
        print("compiling flight model (first run only)...", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    for autopilot in fleet:
        warm_up(autopilot)  # before the socket opens: no heartbeat until the vehicle can fly
    log.info("flight model ready in %.1f s", time.monotonic() - t0)
    try:
        sitl = Sitl(
            fleet, endpoint.pymavlink, speedup=args.speedup, signing_key=key,
            signing_state=_signing_state(args.signing_state) if key is not None else None,
        )  # fmt: skip
    except (OSError, ValueError) as exc:
        raise LinkError(f"cannot open {args.connect!r}: {exc}") from exc
    n = len(fleet)
    for k, autopilot in enumerate(fleet, start=1):
        home = autopilot.home
        print(
            f"SITL vehicle {k}/{n} at {home.lat_deg:.7f},{home.lon_deg:.7f} "
            f"(ground {home.alt_m:.1f} m AMSL) on {args.connect}, x{args.speedup:g}, "
            f"model {model_name}" + (f", sysid {k}" if n > 1 else "")
            + (": ready" if k == n else ""),
            file=sys.stderr,
            flush=True,
        )
    if args.duration is not None:
        signal.signal(signal.SIGALRM, lambda *_: sitl.stop_event.set())
        signal.setitimer(signal.ITIMER_REAL, args.duration)
    signal.signal(signal.SIGTERM, lambda *_: sitl.stop_event.set())
    try:
        sitl.run()
    finally:
        sitl.stop()
    return 0


def _signing_state(given: str | None) -> Path:
    if given:
        return Path(given)
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "spray-gcs" / "sitl-signing-1.txt"
