"""`gcs tui [--dem DEM] [--targets FILE] [--obstacles GEOJSON]`: the operator's terminal UI.

Without --dem and --targets it opens with the demo vineyard loaded (written to a temporary
folder). Keys: p plan, s save, v validate, u upload, d demo, q quit.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from gcs.commands._args import parse_lat_lon
from gcs.errors import GcsError
from gcs.mavlink.connection import parse_connection
from gcs.outputs import MISSION_SUFFIXES


def register(subparsers: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    parser = subparsers.add_parser(
        "tui", help="terminal UI: plan, save, validate, upload, fly and watch", description=__doc__
    )
    parser.add_argument("--dem", type=Path, help="DEM GeoTIFF (any CRS)")
    parser.add_argument("--targets", type=Path, help="plants to treat: CSV or GeoJSON points")
    parser.add_argument("--obstacles", type=Path, help="GeoJSON of rows, buildings, trees ...")
    parser.add_argument("--home", default="", metavar="LAT,LON", help="launch point")
    parser.add_argument(
        "-o",
        "--output",
        default="mission.plan",
        metavar="MISSION.plan",
        help="mission file the Save action writes (default mission.plan)",
    )
    parser.add_argument(
        "--connect",
        default="udpin:0.0.0.0:14550",
        metavar="URL",
        help="vehicle connection for Upload (default udpin:0.0.0.0:14550)",
    )
    parser.set_defaults(func=run)


def _check_input(path: Path | None, flag: str) -> None:
    if path is None:
        return
    if not path.exists():
        raise GcsError(f"{path}: no such file ({flag})")
    if not path.is_file():
        raise GcsError(f"{path}: is not a file ({flag})")


def check_args(args: argparse.Namespace) -> None:
    """Refuse bad arguments before the full-screen app takes the terminal (GcsError)."""
    _check_input(args.dem, "--dem")
    _check_input(args.targets, "--targets")
    _check_input(args.obstacles, "--obstacles")
    if args.home:
        try:
            parse_lat_lon(args.home)
        except GcsError as exc:
            raise GcsError(f"--home: {exc}") from None
    if Path(args.output).suffix.lower() not in MISSION_SUFFIXES:
        raise GcsError(f"{args.output}: unknown mission file type: use .plan or .waypoints (-o)")
    parse_connection(args.connect)


def run(args: argparse.Namespace) -> int:
    check_args(args)
    from gcs.tui.app import SprayGcsApp
    from gcs.tui.log_bridge import log_to_app

    app = SprayGcsApp(
        dem=args.dem, targets=args.targets, obstacles=args.obstacles, home=args.home,
        mission_path=args.output, connect=args.connect,
    )  # fmt: skip
    try:
        with log_to_app(app):  # log lines would scribble over the screen on stderr
            app.run()
    finally:
        app.remove_demo_folder()  # also when the app died: no temporary folder left behind
    return int(app.return_code or 0)
