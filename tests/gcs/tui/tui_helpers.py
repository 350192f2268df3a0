"""Helpers for the Pilot tests of the TUI."""

from __future__ import annotations

import asyncio
import contextlib
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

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


@contextlib.contextmanager
def gcs_sim(
    dem: Path, home: str = "", *, speedup: float, plans: tuple[Path, ...] = ()
) -> Iterator[str]:
    """`gcs sim` (kinematic model) in its own process, as an operator runs it; yields the URL
    the TUI connects to. One vehicle at `home`, or one per plan file at its home (system ids
    1..K). Its own process: a SITL thread in the test's process would keep the CPU busy and
    every Pilot pause waits for an idle CPU (up to 1 s each)."""
    from sitl_helpers import free_udp_port

    port = free_udp_port()
    where = ["--home", home] if home else []
    for plan in plans:
        where += ["--plan", str(plan)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sim", "--dem", str(dem), *where,
         "--connect", f"udpin:127.0.0.1:{port}", "--model", "kinematic",
         "--speedup", f"{speedup:g}", "--duration", "120"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stderr is not None
        for line in proc.stderr:  # the vehicle heartbeats only once it says it is ready
            if "ready" in line:
                break
        else:
            raise AssertionError(f"gcs sim ended before it was ready: {proc.wait()}")
        yield f"udpout:127.0.0.1:{port}"
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
