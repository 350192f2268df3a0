"""A rich progress bar on stderr for mission transfers (shared by upload and download).

The bar appears with the first progress report, so a link that fails before any transfer
leaves stderr to the one error line; when the transfer fails midway the bar is erased.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)

from gcs.link import Progress as ProgressCallback

__all__ = ["transfer_progress"]


@contextmanager
def transfer_progress(enabled: bool = True) -> Iterator[ProgressCallback]:
    """Yields a `progress(stage, done, total)` callback that drives one bar per stage."""
    console = Console(stderr=True)
    bar = Progress(
        TextColumn("{task.description:>8}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), console=console, transient=False, disable=not enabled,
    )  # fmt: skip
    tasks: dict[str, TaskID] = {}
    started = False

    def update(stage: str, done: int, total: int) -> None:
        nonlocal started
        if not started:
            started = True
            bar.start()
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=max(total, 1))
        bar.update(tasks[stage], completed=done, total=max(total, 1))

    try:
        yield update
    except BaseException:
        bar.live.transient = True  # a failed transfer: erase the bar, leave the error line
        raise
    finally:
        if started:
            bar.stop()
