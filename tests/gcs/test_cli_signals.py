"""A signal that lands inside a C callback (numba's LLVM cache calls back through ctypes while
it compiles) still stops `gcs` with its one line: Python cannot raise through the callback, so
the CLI sends the signal again once the callback has returned."""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import ctypes, signal, sys, time
    from gcs import cli

    def work(args):
        callback = ctypes.CFUNCTYPE(None)(lambda: signal.raise_signal(signal.{name}))
        callback()  # the handler's exception is raised inside the callback: unraisable
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:  # the signal must still end the command
            time.sleep(0.01)
        print("the signal was lost", file=sys.stderr)
        return 0

    args = cli.build_parser().parse_args(["plan", "--dem", "x", "--targets", "y", "-o", "z"])
    args.func = work
    cli.build_parser = lambda: type("P", (), {{"parse_args": lambda self, a: args}})()
    sys.exit(cli.main([]))
    """
)


@pytest.mark.parametrize(("name", "status", "line"), [
    ("SIGTERM", 128 + signal.SIGTERM, "gcs plan: stopped by SIGTERM"),
    ("SIGINT", 130, "gcs plan: interrupted"),
])  # fmt: skip
def test_a_signal_raised_inside_a_ctypes_callback_still_stops_with_one_line(
    name: str, status: int, line: str
) -> None:
    done = subprocess.run([sys.executable, "-c", SCRIPT.format(name=name)], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == status, done.stderr
    assert done.stderr.strip() == line  # without the resend: "Exception ignored", exit 0
