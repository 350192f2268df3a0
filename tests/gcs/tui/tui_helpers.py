"""Helpers for the Pilot tests of the TUI."""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable

from textual.pilot import Pilot

from gcs.tui.app import SprayGcsApp


async def settle(app: SprayGcsApp, pilot: Pilot, timeout_s: float = 60.0) -> None:
    """Wait until the app's workers are done and their messages handled."""
    deadline = time.monotonic() + timeout_s
    while True:
        await app.workers.wait_for_complete()
        await pilot.pause()
        if not app.busy:
            return
        if time.monotonic() > deadline:
            raise AssertionError(f"still busy after {timeout_s} s: {app.busy}")
        await asyncio.sleep(0.05)


def errors(app: SprayGcsApp) -> list[str]:
    """Every error line the app showed (its notifications expire, this list does not)."""
    shown = [n.message for n in app._notifications if n.severity == "error"]
    assert set(shown) <= set(app.errors)
    return list(app.errors)


async def until(pilot: Pilot, check: Callable[[], bool], timeout_s: float = 5.0) -> None:
    """Let the app run until check() holds (a layout or a redraw still queued), or fail."""
    deadline = time.monotonic() + timeout_s
    while not check():
        if time.monotonic() > deadline:
            raise AssertionError(f"not reached in {timeout_s} s: {check}")
        await pilot.pause()
        await asyncio.sleep(0.02)
