"""Rich progress bars on stderr: mission transfers (upload, download) and planning.

The bar appears with the first progress report, so a link that fails before any transfer
leaves stderr to the one error line; when the transfer fails midway the bar is erased.
Planning bars (one per stage: inputs, voxels, leg costs, sorties, paths) are drawn only on a
terminal and erased when planning ends, leaving the summary alone on the screen.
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

from gcs.mavlink.link import Progress as ProgressCallback

__all__ = ["planning_progress", "transfer_progress"]


@contextmanager
def planning_progress(enabled: bool = True) -> Iterator[ProgressCallback]:
    """Yields a `progress(stage, done, total)` callback for gcs.mission.planning.plan's stages."""
    console = Console(stderr=True)
    with _bars(console, enabled and console.is_terminal, transient=True, width=9) as update:
        yield update


@contextmanager
def transfer_progress(enabled: bool = True) -> Iterator[ProgressCallback]:
    """Yields a `progress(stage, done, total)` callback that drives one bar per stage."""
    with _bars(Console(stderr=True), enabled, transient=False, width=8) as update:
        yield update


@contextmanager
def _bars(
    console: Console, enabled: bool, *, transient: bool, width: int
) -> Iterator[ProgressCallback]:
    bar = Progress(
        TextColumn(f"{{task.description:>{width}}}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), console=console, transient=transient, disable=not enabled,
    )  # fmt: skip
    tasks: dict[str, TaskID] = {}
    started = False

    def update(stage: str, done: int, total: int) -> None:
        nonlocal started
        if not started:
            started = True
            bar.start()
        if total <= 0:  # nothing to do: the stage is complete
            done, total = 1, 1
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
