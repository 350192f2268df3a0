"""planner.atomic: several files put in place all or nothing, inputs never taken as outputs."""

from __future__ import annotations

import os
import signal
from pathlib import Path

import pytest

from planner import atomic
from planner.atomic import atomic_paths, check_distinct, same_file
from planner.errors import OutputFileError


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def test_all_files_replace_their_targets_and_remove_goes(tmp_path: Path) -> None:
    a, b, stale = tmp_path / "a.plan", tmp_path / "b.json", tmp_path / "a-3.plan"
    a.write_text("old a")
    stale.write_text("old 3")
    with atomic_paths([a, b], remove=[stale]) as (ta, tb):
        ta.write_text("new a")
        tb.write_text("new b")
        assert not b.exists()  # nothing is in place before the block ends
    assert _files(tmp_path) == {"a.plan": b"new a", "b.json": b"new b"}


def test_failure_in_the_block_changes_nothing(tmp_path: Path) -> None:
    a = tmp_path / "a.plan"
    a.write_text("old a")
    with pytest.raises(RuntimeError), atomic_paths([a, tmp_path / "b.json"]) as (ta, tb):
        ta.write_text("new a")
        raise RuntimeError("planning failed half-way")
    assert _files(tmp_path) == {"a.plan": b"old a"}


def test_failure_between_renames_restores_every_previous_file(tmp_path, monkeypatch) -> None:
    a, b, c, stale = (tmp_path / n for n in ("a.plan", "b.plan", "c.json", "a-9.plan"))
    a.write_text("old a")
    c.write_text("old c")
    stale.write_text("old 9")
    before = _files(tmp_path)
    real_replace = os.replace
    calls = {"n": 0}

    def flaky_replace(src: object, dst: object) -> None:
        calls["n"] += 1
        if calls["n"] == 3:  # a and b are in place, c fails: disk full
            raise OSError(28, "No space left on device", str(dst))
        real_replace(src, dst)  # type: ignore[arg-type]

    monkeypatch.setattr(atomic.os, "replace", flaky_replace)
    with (
        pytest.raises(OutputFileError, match="No space left"),
        atomic_paths([a, b, c], remove=[stale]) as tmps,
    ):
        for tmp, text in zip(tmps, ("new a", "new b", "new c"), strict=True):
            tmp.write_text(text)
    monkeypatch.setattr(atomic.os, "replace", real_replace)
    assert _files(tmp_path) == before  # byte for byte, and no temporary or backup left


def test_interrupt_signals_are_held_only_during_the_renames(tmp_path: Path) -> None:
    seen: list[set[int]] = []
    real_commit = atomic._commit

    def spying_commit(pairs, remove) -> None:  # type: ignore[no-untyped-def]
        seen.append(set(signal.pthread_sigmask(signal.SIG_BLOCK, [])))
        real_commit(pairs, remove)

    atomic._commit = spying_commit  # type: ignore[assignment]
    try:
        with atomic_paths([tmp_path / "x.plan"]) as (tmp,):
            tmp.write_text("x")
    finally:
        atomic._commit = real_commit  # type: ignore[assignment]
    assert {signal.SIGINT, signal.SIGTERM} <= seen[0]
    assert signal.SIGINT not in signal.pthread_sigmask(signal.SIG_BLOCK, [])


def test_an_output_that_is_an_input_is_refused_however_it_is_spelled(tmp_path: Path) -> None:
    dem = tmp_path / "dem.tif"
    dem.write_bytes(b"GeoTIFF")
    (tmp_path / "sub").mkdir()
    os.symlink(dem, tmp_path / "link.tif")
    os.link(dem, tmp_path / "hard.tif")
    for spelling in (dem, tmp_path / "sub" / ".." / "dem.tif", tmp_path / "link.tif",
                     tmp_path / "hard.tif"):  # fmt: skip
        with pytest.raises(OutputFileError, match="DEM"):
            check_distinct([("DEM (--dem)", dem)], [("report (--report)", spelling)])
    assert dem.read_bytes() == b"GeoTIFF"


def test_two_outputs_that_are_one_file_are_refused(tmp_path: Path) -> None:
    out = tmp_path / "m.plan"
    with pytest.raises(OutputFileError, match="both as mission 1 and as report"):
        check_distinct([], [("mission 1", out), ("report", tmp_path / "." / "m.plan")])
    check_distinct([("DEM", tmp_path / "dem.tif")], [("mission 1", out), ("report", None)])


def test_same_file_of_paths_that_do_not_exist_yet(tmp_path: Path) -> None:
    assert same_file(tmp_path / "a" / ".." / "b", tmp_path / "b")
    assert not same_file(tmp_path / "a", tmp_path / "b")


def test_a_signal_during_the_commit_is_handled_only_after_it() -> None:
    import os
    import signal
    import threading
    import time

    from planner.atomic import _signals_held

    seen: list[str] = []

    def handler(_sig: int, _frame: object) -> None:
        seen.append("handled")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        with _signals_held():
            # from another thread, as a kernel may deliver it to any thread with it unblocked
            sender = threading.Thread(target=os.kill, args=(os.getpid(), signal.SIGTERM))
            sender.start()
            sender.join()
            time.sleep(0.05)
            seen.append("still committing")
        time.sleep(0.05)
        assert seen == ["still committing", "handled"]
    finally:
        signal.signal(signal.SIGTERM, old)
