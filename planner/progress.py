"""Progress reports of long steps: ``progress(stage, done, total)``, e.g. ("paths", 40, 126).

A stage may report several times with growing ``done``; ``done == total`` ends it. The
planner calls it from the thread that plans; the callers (the CLI's bar, the TUI's panel)
decide how to show it. The same shape as gcs.mavlink.link.Progress, so one bar serves both.
"""

from __future__ import annotations

from collections.abc import Callable

Progress = Callable[[str, int, int], None]


def silent(stage: str, done: int, total: int) -> None:
    """The default: report nothing."""


def steps(
    progress: Progress | None, stage: str, total: int, every: int = 1
) -> Callable[[int], None]:
    """A ``tick(done)`` for one stage that reports at most every ``every`` items, and the end."""
    report = progress or silent
    report(stage, 0, total)
    step = max(1, every)

    def tick(done: int) -> None:
        if done == total or done % step == 0:
            report(stage, done, total)

    return tick
