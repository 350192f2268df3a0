"""`gcs sim --dem DEM --home LAT,LON --connect URL [--speedup X] [--wind SPEED,FROM_DEG]`.

A standalone SITL vehicle (ArduCopter 4.5-like, sysid 1) that QGroundControl, MAVProxy, DroneKit
or MAVSDK can fly, several at once; runs until interrupted. The flight model is compiled before
the link opens, so the vehicle never heartbeats before it can fly.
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

from gcs.commands._args import parse_lat_lon, parse_wind, positive_float
from gcs.errors import LinkError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import parse_signing_key

log = logging.getLogger(__name__)


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("sim", help="run the simulator as a MAVLink vehicle (SITL)")
    parser.add_argument("--dem", help="terrain GeoTIFF (AMSL heights)")
    parser.add_argument("--home", required=True, help="home as LAT,LON (degrees)")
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


def run(args: argparse.Namespace) -> int:
    from sim.sitl.sitl import Sitl, build_autopilot, warm_up

    home = parse_lat_lon(args.home)
    wind = parse_wind(args.wind) if args.wind else None
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    endpoint = parse_connection(args.connect)  # sim/ takes the string as it is: check it here
    if endpoint.scheme == "serial":
        raise LinkError(f"connection {args.connect!r}: the simulator talks over UDP or TCP only")
    autopilot = build_autopilot(home_lat_lon=home, dem_path=args.dem, wind=wind, model=args.model)
    model_name = type(autopilot.model).__name__
    if model_name != "KinematicModel":
        print("compiling flight model (first run only)...", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    warm_up(autopilot)  # before the socket opens: no heartbeat until the vehicle can fly
    log.info("flight model ready in %.1f s", time.monotonic() - t0)
    try:
        sitl = Sitl(
            autopilot, endpoint.pymavlink, speedup=args.speedup, signing_key=key,
            signing_state=_signing_state(args.signing_state) if key is not None else None,
        )  # fmt: skip
    except (OSError, ValueError) as exc:
        raise LinkError(f"cannot open {args.connect!r}: {exc}") from exc
    print(
        f"SITL vehicle 1/1 at {home[0]:.7f},{home[1]:.7f} (ground {autopilot.home.alt_m:.1f} m "
        f"AMSL) on {args.connect}, x{args.speedup:g}, model {model_name}: ready",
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
