"""`gcs tui`: the subcommand's flags, and (slow) the real console script in a pseudo-terminal."""

from __future__ import annotations

import os
import select
import sys
import time
from pathlib import Path

import pytest

from gcs.cli import build_parser
from gcs.commands import tui


def test_flags_reach_the_command() -> None:
    args = build_parser().parse_args(
        ["tui", "--dem", "d.tif", "--targets", "t.csv", "--obstacles", "o.geojson",
         "--home", "44.6,7.9", "-o", "m.plan", "--connect", "tcp:127.0.0.1:5760"]
    )  # fmt: skip
    assert args.func is tui.run
    assert (args.dem, args.targets, args.obstacles) == (
        Path("d.tif"), Path("t.csv"), Path("o.geojson"))  # fmt: skip
    assert (args.home, args.output, args.connect) == ("44.6,7.9", "m.plan", "tcp:127.0.0.1:5760")
    defaults = build_parser().parse_args(["tui"])
    assert defaults.dem is None and defaults.connect == "udpin:0.0.0.0:14550"


def test_help_is_one_exit_zero(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        build_parser().parse_args(["tui", "--help"])
    assert info.value.code == 0
    assert "demo vineyard" in capsys.readouterr().out


def _read(fd: int, seconds: float, until: bytes = b"") -> bytes:
    """What the program drew in `seconds` (or until `until` appears)."""
    out = b""
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until in out):
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                out += os.read(fd, 65536)
            except OSError:
                break
    return out


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="needs a pseudo-terminal")
def test_console_script_in_a_pty_plans_saves_and_quits(tmp_path: Path) -> None:
    import fcntl
    import pty
    import struct
    import termios

    gcs = Path(sys.executable).with_name("gcs")
    if not gcs.exists():
        pytest.skip("the gcs console script is not installed in this environment")
    out = tmp_path / "mission.plan"
    pid, fd = pty.fork()
    if pid == 0:  # child: the real program on a 150 x 48 terminal
        fcntl.ioctl(0, termios.TIOCSWINSZ, struct.pack("HHHH", 48, 150, 0, 0))
        os.environ.update(TERM="xterm-256color", COLUMNS="150", LINES="48")
        os.execv(str(gcs), [str(gcs), "-v", "tui", "-o", str(out)])
    screen = _read(fd, 60.0, until=b"obstacles loaded")
    os.write(fd, b"p")
    screen += _read(fd, 90.0, until=b"plan ready")
    os.write(fd, b"s")
    screen += _read(fd, 10.0, until=b"wrote")
    os.write(fd, b"q")
    screen += _read(fd, 5.0)
    _, status = os.waitpid(pid, 0)
    text = screen.decode("utf-8", "replace")
    assert os.waitstatus_to_exitcode(status) == 0
    for words in ("spray-gcs", "obstacles loaded", "plan ready", "sortie(s)", "wrote"):
        assert words in text, words
    assert "Traceback" not in text and "INFO " not in text  # no log lines over the screen
    from gcs.mission.files import read_mission

    assert len(read_mission(out).items) > 30
