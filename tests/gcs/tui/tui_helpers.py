"""Helpers for the Pilot tests of the TUI."""

from __future__ import annotations

import asyncio
import time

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
