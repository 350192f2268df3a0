"""`gcs plan` killed at random moments (SIGTERM, SIGINT) while it replaces an earlier plan: the
folder afterwards holds either the whole earlier plan or the whole new one, never a mix, and no
temporary file."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

OUTPUTS = ("m-1.plan", "m-2.plan", "m-3.plan", "r.json", "route.png")


def _plan_cmd(vineyard, folder: Path, speed: str) -> list[str]:
    return [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(vineyard.dem),
            "--targets", str(vineyard.targets), "--obstacles", str(vineyard.obstacles),
            "--home", vineyard.home_arg, "--drones", "3", "--speed", speed,
            "-o", str(folder / "m.plan"), "--report", str(folder / "r.json"),
            "--plot", str(folder / "route.png")]  # fmt: skip


def _snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    """name -> (inode, bytes): a file put in place by a rename has a new inode."""
    return {p.name: (p.stat().st_ino, p.read_bytes()) for p in sorted(folder.iterdir())}


# slow (eight plans); a SIGTERM that lands inside numba's LLVM cache callback is sent again by
# the CLI (tests/gcs/test_cli_signals.py), it used to print "Exception ignored" and be lost
@pytest.mark.slow
def test_a_plan_killed_at_any_moment_is_all_old_or_all_new(vineyard, tmp_path: Path) -> None:
    old = subprocess.run(_plan_cmd(vineyard, tmp_path, "4"), capture_output=True, timeout=120)
    assert old.returncode == 0, old.stderr
    before = _snapshot(tmp_path)
    assert set(before) == set(OUTPUTS)
    started = time.monotonic()
    again = subprocess.run(_plan_cmd(vineyard, tmp_path, "4"), capture_output=True, timeout=120)
    duration_s = time.monotonic() - started
    assert again.returncode == 0, again.stderr
    before = _snapshot(tmp_path)
    rng = random.Random(7)
    interrupted = 0
    for trial in range(8):
        # mostly late in the run, where the files are written and renamed
        delay = duration_s * (0.5 + 0.6 * rng.random())
        proc = subprocess.Popen(_plan_cmd(vineyard, tmp_path, "3"), stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE)  # fmt: skip
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM if trial % 2 else signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        after = _snapshot(tmp_path)
        assert not [n for n in after if n.startswith(".")], (trial, sorted(after))
        assert set(after) == set(OUTPUTS), (trial, sorted(after))
        changed = {name for name in OUTPUTS if after[name][0] != before[name][0]}
        assert changed in (set(), set(OUTPUTS)), (trial, delay, changed, err[-300:])
        if proc.returncode != 0:
            assert err.decode().strip().count("\n") == 0, err  # one line: interrupted/stopped
        interrupted += proc.returncode != 0
        if changed:  # the new plan is now the earlier one of the next trial
            before = after
    assert interrupted >= 3  # most signals landed mid-run: the invariant was really exercised


@pytest.mark.skipif(not hasattr(os, "fork"), reason="POSIX signals")
def test_sigterm_is_one_line_and_a_distinct_exit_status(vineyard, tmp_path: Path) -> None:
    proc = subprocess.Popen(_plan_cmd(vineyard, tmp_path, "3"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)  # fmt: skip
    time.sleep(0.8)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the plan finished before the signal on this machine")
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.decode().strip() == "gcs plan: stopped by SIGTERM"
    assert list(tmp_path.iterdir()) == []
