"""`gcs upload MISSION.plan --connect URL [--signing-key HEX] [--timeout S] [--set-params]`.

Exit 0 only when the vehicle accepted the mission and the mission downloaded back holds what the
firmware stores for it (gcs.mavlink.verify). A mission that lands to refill and continues needs
ArduCopter's MIS_OPTIONS bit 2 (ContinueAfterLand): without it the upload is refused with one
line saying so; `--set-params` sets it (read back) and says so. A mission with a geofence is
uploaded with it (MISSION_TYPE_FENCE) and its rally points (MISSION_TYPE_RALLY); ArduCopter
enforces the fence only with FENCE_ENABLE and its FENCE_TYPE bits: `--set-params` sets them
(gcs.mavlink.fence_params), otherwise a `note:` line says what the vehicle has.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from gcs.commands._args import add_link_arguments
from gcs.commands._progress import transfer_progress
from gcs.errors import MissionError, MissionFileError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import parse_signing_key, upload
from gcs.mission.files import read_mission


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser(
        "upload", help="upload a mission to a vehicle and verify it by downloading it back"
    )
    parser.add_argument("mission", help="mission file (.plan or QGC WPL 110)")
    add_link_arguments(parser)
    parser.add_argument(
        "--set-params",
        action="store_true",
        help="set the vehicle parameters the mission needs (ArduCopter MIS_OPTIONS bit 2 for "
        "refill landings, instead of refusing the upload; FENCE_ENABLE, FENCE_TYPE, "
        "FENCE_ALT_MAX, FENCE_ACTION for its geofence, instead of a note)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    mission = read_mission(args.mission)
    if not mission.items:
        raise MissionFileError(args.mission, "the mission has no items: nothing to upload")
    try:
        mission.check_flyable()
    except MissionError as exc:
        raise MissionFileError(args.mission, str(exc)) from None
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    with transfer_progress(not args.no_progress) as progress:
        result = upload(
            args.connect, mission, signing_key=key, timeout_s=args.timeout, progress=progress,
            set_params=args.set_params,
        )  # fmt: skip
    for note in result.params_set:
        print(note, file=sys.stdout)
    for note in result.stored_differently:
        print(f"note: {note}", file=sys.stdout)
    version = f" {result.vehicle.version_text}" if result.vehicle.version_text else ""
    fenced = f" + {len(mission.fence)} fence items" if mission.fence else ""
    rally = len(mission.rally)
    fenced += f" + {rally} rally point{'s' if rally != 1 else ''}" if rally else ""
    print(
        f"uploaded {len(mission.items)} items{fenced} ({result.wire_items} on the wire, "
        f"{result.vehicle.firmware}{version} vehicle {result.vehicle.system_id}) in "
        f"{result.upload_s:.2f} s; verified by download in {result.verify_s:.2f} s",
        file=sys.stdout,
    )
    return 0
