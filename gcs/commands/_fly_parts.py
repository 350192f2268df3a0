"""`gcs fly --parts m-part1.plan m-part2.plan ... --connect URL`: ONE drone flies the parts of
a mission split for its storage (`gcs plan --max-items N`), one after another.

For each part, in the order of its number (`-partK`, whatever order the shell's glob gave:
part10 after part9): upload it and verify it by download (gcs.mavlink.link.upload), the
pre-flight checks (the drone stands at the part's launch point: home for part 1, the refill
point where the last part landed for the others), the question (unless --yes: the operator
has refilled the tank and changed the battery), the flight, its report (`--report flight.json`
-> flight-part1.json, flight-part1.tlog, ...). A part that does not complete stops the day there,
with what to run next (`gcs fly --resume` that part's report, then `--parts` from the next).
Every part but the last must end on its landing (NAV_LAND), as gcs plan writes them: other files
are not the parts of one mission. Exit 0 only when every part completed.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gcs.errors import GcsError
from gcs.mavlink.connection import parse_connection
from gcs.mavlink.link import parse_signing_key, upload
from gcs.mission.items import MavCmd, Mission

__all__ = ["add_arguments", "order_parts", "run", "wanted"]

_PART = re.compile(r"-part(\d+)$")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--parts", action="store_true",
        help="the files are the parts of ONE drone's mission (gcs plan --max-items): upload, "
        "verify and fly each in turn, the next after the last has landed",
    )  # fmt: skip


def wanted(args: argparse.Namespace) -> bool:
    return bool(getattr(args, "parts", False))


def order_parts(paths: list[str]) -> list[str]:
    """The files in part order (-part1, -part2, ..., -part10); GcsError when a name is not a
    part's, or a number repeats."""
    numbers = []
    for path in paths:
        found = _PART.search(Path(path).stem)
        if found is None:
            raise GcsError(f"{path} is not a mission part (gcs plan --max-items writes NAME-partK)")
        numbers.append(int(found[1]))
    if len(set(numbers)) != len(numbers):
        raise GcsError("a part is given twice: " + ", ".join(paths))
    return [p for _, p in sorted(zip(numbers, paths, strict=True))]


def _part_args(args: argparse.Namespace, k: int) -> argparse.Namespace:
    one = argparse.Namespace(**vars(args))
    if args.report is not None:
        one.report = args.report.with_name(f"{args.report.stem}-part{k}{args.report.suffix}")
    if args.tlog is not None:
        one.tlog = args.tlog.with_name(f"{args.tlog.stem}-part{k}{args.tlog.suffix}")
    return one


def run(
    args: argparse.Namespace,
    read: Callable[[str], Mission],
    fly_file: Callable[..., int],
) -> int:
    if args.resume is not None:
        raise GcsError("--parts flies whole parts: resume a stopped part alone (--resume)")
    paths = order_parts([args.mission, *getattr(args, "more", [])])
    missions = [read(p) for p in paths]
    for path, mission in zip(paths[:-1], missions[:-1], strict=True):
        if mission.items[-1].command != MavCmd.NAV_LAND:
            raise GcsError(f"{path} does not end on a landing: not a part of a split mission")
    parse_connection(args.connect)
    key = parse_signing_key(args.signing_key) if args.signing_key else None
    total = len(paths)
    for k, (path, mission) in enumerate(zip(paths, missions, strict=True), start=1):
        print(f"part {k}/{total}: {path}", flush=True)
        result = upload(args.connect, mission, signing_key=key, timeout_s=args.timeout)
        print(f"uploaded {len(mission.items)} items; verified by download in "
              f"{result.verify_s:.2f} s", flush=True)  # fmt: skip
        one = _part_args(args, k)
        rc = fly_file(one, Path(path), mission)
        if rc != 0:
            _stopped(k, total, paths, one)
            return rc
    print(f"all {total} parts flown", flush=True)
    return 0


def _stopped(k: int, total: int, paths: list[str], one: Any) -> None:
    left = " ".join(paths[k:])
    then = f"; then gcs fly --parts {left}" if left else ""
    resume = f"gcs fly --resume {one.report}" if one.report is not None else (
        "gcs fly --resume needs a --report"
    )  # fmt: skip
    print(f"part {k}/{total} did not complete: {resume}{then}", flush=True)
