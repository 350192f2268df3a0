"""The hostile-input contract, checked through the real CLI: exit status 2, one line on
stderr naming the command, no traceback, and no file in the folder changed or added."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import main


def snapshot(folder: Path) -> dict[str, bytes | None]:
    """Every file and folder below `folder` with its bytes (None for a folder)."""
    return {
        str(p.relative_to(folder)): (p.read_bytes() if p.is_file() else None)
        for p in sorted(folder.rglob("*"))
    }


def assert_refused(
    name: str, argv: list[str], says: str, folder: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Run `gcs argv` and check the contract; the one line must contain `says`."""
    before = snapshot(folder)
    capsys.readouterr()
    status = main(argv)
    _, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert status == 2, (name, err)
    assert len(lines) == 1, (name, err)
    assert "Traceback" not in err and lines[0].startswith(f"gcs {argv[0]}: ")
    assert says in lines[0], (name, lines[0])
    assert snapshot(folder) == before, "an input changed or an output was written"
