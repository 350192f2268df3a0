"""Atomic file output: write to a temporary file in the same folder, flush it to disk, then
rename it over the target, so a failed or interrupted write never leaves a half-written file.

The folder must exist (a typo in a path is an error, not a new folder), and only regular files
are replaced: a folder, a device such as /dev/full or a FIFO at the target is refused.

`atomic_paths(finals, remove=...)` does the same for several files at once, all or nothing:
every file is written to its temporary first; only then are the previous files kept aside (hard
links), the new ones renamed into place and `remove` deleted. A failure at any point restores
every previous file, byte for byte, and leaves no temporary behind. SIGINT, SIGTERM and SIGHUP
are held back during the renames (microseconds), so Ctrl-C or a kill cannot leave new and old
files mixed; only SIGKILL or a power cut in that window could.

`check_distinct(inputs, outputs)` refuses an output that is an input or another output (after
resolving links, `..` and hard links), before anything is read or written.
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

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


PathLike = str | os.PathLike[str]
_HELD_SIGNALS = frozenset(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)
)


def same_file(a: PathLike, b: PathLike) -> bool:
    """True when `a` and `b` name one file: the same resolved path, or hard links to one inode."""
    pa, pb = Path(a), Path(b)
    if os.path.realpath(pa) == os.path.realpath(pb):
        return True
    try:
        return os.path.samefile(pa, pb)
    except OSError:  # one of them does not exist (yet): only the path can tell
        return False


def check_distinct(
    inputs: Iterable[tuple[str, PathLike | None]],
    outputs: Iterable[tuple[str, PathLike | None]],
) -> None:
    """Refuse an output that is one of the inputs or another output (OutputFileError naming
    the output and what it collides with). Pairs are (what it is, path); None paths are skipped."""
    ins = [(name, Path(path)) for name, path in inputs if path is not None]
    outs = [(name, Path(path)) for name, path in outputs if path is not None]
    for k, (name, out) in enumerate(outs):
        for in_name, source in ins:
            if same_file(out, source):
                raise OutputFileError(
                    out, f"is the {in_name} this command reads: refusing to overwrite an input"
                )
        for other_name, other in outs[:k]:
            if same_file(out, other):
                raise OutputFileError(out, f"is given both as {other_name} and as {name}")


def _temporary_beside(target: Path, tag: str) -> Path:
    try:
        fd, name = tempfile.mkstemp(
            prefix=f".{target.name}.{tag}", suffix=target.suffix, dir=target.parent
        )
    except OSError as exc:
        raise OutputFileError(target, f"cannot be written: {exc.strerror}") from exc
    os.close(fd)
    return Path(name)


@contextmanager
def _signals_held() -> Iterator[None]:
    """Hold back SIGINT/SIGTERM/SIGHUP until the block ends: blocked in this thread, and, in
    the main thread, their Python handlers deferred too (the kernel may hand a signal to any
    thread that has it unblocked, a BLAS or numba worker say, and Python then runs the handler
    in the main thread at once, mask or not). A signal that came is handled on leaving."""
    try:
        old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, _HELD_SIGNALS)
    except (AttributeError, OSError, ValueError):
        old_mask = None
    pending: list[int] = []
    handlers: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        for sig in _HELD_SIGNALS:
            with contextlib.suppress(OSError, ValueError):
                handlers[sig] = signal.signal(sig, lambda number, _frame: pending.append(number))
    try:
        yield
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)
        if old_mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
        for sig in dict.fromkeys(pending):
            handler = handlers.get(sig)
            if callable(handler):
                handler(sig, None)
            elif handler != signal.SIG_IGN:
                signal.raise_signal(sig)


def _keep_aside(target: Path) -> Path | None:
    """A hard link (or copy) of the existing `target`, to restore it; None when there is none."""
    if not target.exists():
        return None
    backup = _temporary_beside(target, "previous.")
    backup.unlink()
    try:
        os.link(target, backup)
    except OSError:  # no hard links on this file system: a copy does the same job
        import shutil

        shutil.copy2(target, backup)
    return backup


def _commit(pairs: Sequence[tuple[Path, Path]], remove: Sequence[Path]) -> None:
    """Rename every temporary over its target and delete `remove`; on any error undo it all."""
    kept: list[tuple[Path, Path | None]] = []
    try:
        for target in [*(t for _, t in pairs), *remove]:
            kept.append((target, _keep_aside(target)))
        for tmp, target in pairs:
            os.replace(tmp, target)
        for target in remove:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(target)
    except OSError:
        for target, backup in kept:
            with contextlib.suppress(OSError):
                if backup is not None:
                    os.replace(backup, target)
                elif target not in remove:
                    os.unlink(target)
        raise
    finally:
        for _, backup in kept:
            if backup is not None:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(backup)


@contextmanager
def atomic_paths(
    finals: Sequence[PathLike], *, remove: Sequence[PathLike] = ()
) -> Iterator[list[Path]]:
    """Yield one temporary path per target in `finals`; when the block succeeds they replace
    their targets and the files in `remove` are deleted, all together or not at all."""
    targets = [check_output(final) for final in finals]
    gone = [check_output(path) for path in remove]
    check_distinct((), [(str(t), t) for t in [*targets, *gone]])
    tmps: list[Path] = []
    try:
        for target in targets:
            tmps.append(_temporary_beside(target, ""))
        yield tmps
        umask = os.umask(0)
        os.umask(umask)
        for tmp in tmps:
            with tmp.open("rb+") as handle:
                os.fsync(handle.fileno())
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the usual permissions
        with _signals_held():
            _commit(list(zip(tmps, targets, strict=True)), gone)
    except OSError as exc:
        names = {str(t): t for t in targets}
        names.update((str(tmp), t) for tmp, t in zip(tmps, targets, strict=False))
        where = names.get(str(exc.filename), targets[0] if targets else Path("."))
        raise OutputFileError(where, f"cannot be written: {exc.strerror}") from exc
    finally:
        for tmp in tmps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


@contextmanager
def atomic_path(final: PathLike) -> Iterator[Path]:
    """Yield a temporary path beside `final`; it replaces `final` only if the block succeeds."""
    with atomic_paths([final]) as (tmp,):
        yield tmp


def write_text_atomic(final: str | os.PathLike[str], text: str, *, newline: str = "\n") -> Path:
    """Write text (UTF-8) to `final` atomically; newline="" keeps the text's own line ends."""
    with atomic_path(final) as tmp, tmp.open("w", encoding="utf-8", newline=newline) as fh:
        fh.write(text)
    return Path(final)
