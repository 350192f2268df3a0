"""A rich progress bar on stderr for mission transfers (shared by upload and download)."""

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

    def update(stage: str, done: int, total: int) -> None:
        if stage not in tasks:
            tasks[stage] = bar.add_task(stage, total=max(total, 1))
        bar.update(tasks[stage], completed=done, total=max(total, 1))

    with bar:
        yield update
