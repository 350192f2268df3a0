"""`gcs download --connect URL -o MISSION.plan [--signing-key HEX] [--timeout S]`."""

from __future__ import annotations

import argparse
from typing import Any

from gcs.commands._args import add_link_arguments
from gcs.commands._progress import transfer_progress
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import download, parse_signing_key
from gcs.mission.files import write_mission
from gcs.outputs import MISSION_SUFFIXES, check_output_file


def register(subparsers: Any) -> None:
    parser = subparsers.add_parser("download", help="download the vehicle's mission to a file")
    add_link_arguments(parser)
    parser.add_argument("-o", "--output", required=True, help="mission file to write (.plan)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # everything that can be checked is checked before connecting
    check_output_file(args.output, suffixes=MISSION_SUFFIXES)
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    with transfer_progress(not args.no_progress) as progress:
        mission = download(args.connect, signing_key=key, timeout_s=args.timeout, progress=progress)
    path = write_mission(mission, args.output)
    print(f"downloaded {len(mission.items)} items ({mission.firmware} vehicle) to {path}")
    return 0
