"""Atomic file output: write to a temporary file in the same folder, flush it to disk, then
rename it over the target, so a failed or interrupted write never leaves a half-written file.

The folder must exist (a typo in a path is an error, not a new folder), and only regular files
are replaced: a folder, a device such as /dev/full or a FIFO at the target is refused.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from planner.errors import OutputFileError


def check_output(final: str | os.PathLike[str]) -> Path:
    """Refuse, before any work, an output path that cannot be written atomically."""
    target = Path(final)
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.exists():
        raise OutputFileError(target, f"the folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputFileError(target, f"{folder} is a file, not a folder")
    try:
        mode = target.lstat().st_mode
    except FileNotFoundError:
        return target
    except OSError as exc:
        raise OutputFileError(target, f"cannot be written: {exc.strerror}") from exc
    if stat.S_ISDIR(mode):
        raise OutputFileError(target, "is a folder: give a file name")
    if not stat.S_ISREG(mode):
        raise OutputFileError(target, "exists and is not a regular file: refusing to replace it")
    return target


@contextmanager
def atomic_path(final: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `final`; it replaces `final` only if the block succeeds."""
    target = check_output(final)
    try:
        fd, tmp_name = tempfile.mkstemp(
            prefix=f".{target.name}.",
            suffix=target.suffix,
            dir=target.parent if str(target.parent) else ".",
        )
    except OSError as exc:
        raise OutputFileError(target, f"cannot be written: {exc.strerror}") from exc
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with tmp.open("rb+") as handle:
            os.fsync(handle.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, target)
    except OSError as exc:
        raise OutputFileError(target, f"cannot be written: {exc.strerror}") from exc
    finally:
        if tmp.exists():
            tmp.unlink()


def write_text_atomic(final: str | os.PathLike[str], text: str, *, newline: str = "\n") -> Path:
    """Write text (UTF-8) to `final` atomically; newline="" keeps the text's own line ends."""
    with atomic_path(final) as tmp, tmp.open("w", encoding="utf-8", newline=newline) as fh:
        fh.write(text)
    return Path(final)
