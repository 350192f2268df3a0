"""Output paths checked before any work starts (a flight, a connection), so that a typo in a
path fails at once, with one line naming it, instead of after minutes of work.

`check_output_file(path)`: the folder must exist and be a folder; the target, when it exists,
must be a regular file (it is replaced atomically). `check_output_folder(path)`: a folder that
exists or can be created (every existing part of the path is a folder, the nearest one writable).
Both raise GcsError naming the path.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from gcs.errors import GcsError
from gcs.mission.files import WRITERS
from planner.atomic import check_distinct, check_output
from planner.errors import OutputFileError

__all__ = [
    "MISSION_SUFFIXES",
    "check_distinct_outputs",
    "check_output_file",
    "check_output_folder",
]

#: the mission file types gcs.mission.files.write_mission writes, by suffix
MISSION_SUFFIXES = tuple(WRITERS)


def _problem(path: Path, problem: str) -> GcsError:
    return GcsError(f"{path}: {problem}")


def check_output_file(path: str | os.PathLike[str], *, suffixes: Iterable[str] = ()) -> Path:
    """Refuse a file path that cannot be written; `suffixes` (".plan", ...) limits the type."""
    target = Path(path)
    allowed = tuple(s.lower() for s in suffixes)
    if allowed and target.suffix.lower() not in allowed:
        raise _problem(target, f"unknown file type: use {' or '.join(allowed)}")
    try:
        return check_output(target)
    except OutputFileError as exc:
        raise _problem(target, exc.problem) from None


def check_output_folder(path: str | os.PathLike[str]) -> Path:
    """Refuse a folder path that does not exist and cannot be created."""
    target = Path(path)
    existing = target
    while not existing.exists():
        if existing.is_symlink():  # a dangling link cannot be made into a folder
            raise _problem(target, f"{existing} is a broken link")
        parent = existing.parent
        if parent == existing:
            break
        existing = parent
    if not existing.is_dir():
        where = "" if existing == target else f"{existing} "
        raise _problem(target, f"{where}is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise _problem(target, f"the folder {existing} is not writable")
    return target


def check_distinct_outputs(
    inputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
    outputs: Iterable[tuple[str, str | os.PathLike[str] | None]],
) -> None:
    """Refuse an output that resolves to an input or to another output (GcsError naming it)."""
    try:
        check_distinct(inputs, outputs)
    except OutputFileError as exc:
        raise _problem(Path(exc.path), exc.problem) from None
