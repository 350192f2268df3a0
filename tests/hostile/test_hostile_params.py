"""Hostile command-line values: each refused with one line that names the real cause (not the
battery, not the clearance), exit 2, no traceback and nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli import main

#: (flags added to a valid `gcs plan`, what the one line must say)
PLAN_CASES: dict[str, tuple[list[str], str]] = {
    "speed 1000 m/s": (["--speed", "1000"], "above 20 m/s"),
    "speed zero": (["--speed", "0"], "must be > 0"),
    "speed nan": (["--speed", "nan"], "finite"),
    "spray height 500 m": (["--spray-height", "500"], "120 m ceiling"),
    "spray height below the clearance": (["--spray-height", "0.5"], "below the spray height"),
    "clearance 1e9": (["--clearance", "1e9"], "below the spray height"),
    "clearance negative": (["--clearance", "-1"], "must be >= 0"),
    "tank smaller than one dose": (["--tank", "0.1"], "less than one dose"),
    "tank zero": (["--tank", "0"], "must be > 0"),
    "dose inf": (["--dose", "inf"], "finite"),
    "drones zero": (["--drones", "0"], "at least 1"),
    "drones a word": (["--drones", "two"], "whole number"),
    "voxel negative": (["--voxel", "-0.5"], "must be > 0"),
    "home latitude 91": (["--home", "91,7.9"], "LAT,LON"),
    "home one number": (["--home", "44.6"], "two numbers"),
    "home far outside the DEM": (["--home", "45.5,8.5"], "home"),
    "max flight negative": (["--max-flight", "-5"], "must be > 0"),
    "battery zero": (["--battery", "0"], "must be > 0"),
    "unknown solver": (["--solver", "lkh"], "invalid choice"),
    "report in a missing folder": (["--report", "/nonexistent/dir/r.json"], "does not exist"),
    "plot over the DEM": (["--plot", "{dem}"], "refusing to overwrite an input"),
    "mission file type": (["-o", "{tmp}/m.kml"], "mission file must end in"),
}

OTHER_CASES: dict[str, tuple[list[str], str]] = {
    "validate wind 1e6": (["validate", "{plan}", "--dem", "{dem}", "--wind", "1e6,270"],
                          "outside 0..40 m/s"),
    "validate wind direction 1000": (["validate", "{plan}", "--dem", "{dem}", "--wind",
                                      "5,1000"], "compass bearing"),
    "validate wind a word": (["validate", "{plan}", "--dem", "{dem}", "--wind", "strong"],
                             "two numbers"),
    "validate speedup inf": (["validate", "{plan}", "--dem", "{dem}", "--speedup", "inf"],
                             "finite"),
    "upload port 70000": (["upload", "{plan}", "--connect", "udpout:127.0.0.1:70000"],
                          "out of range"),
    "upload unknown scheme": (["upload", "{plan}", "--connect", "http://x"], "unknown connection"),
    "upload bad signing key": (["upload", "{plan}", "--connect", "udpout:127.0.0.1:14550",
                                "--signing-key", "abc"], "64 hex"),
    "upload timeout nan": (["upload", "{plan}", "--connect", "udpout:127.0.0.1:14550",
                            "--timeout", "nan"], "finite"),
    "download into a missing folder": (["download", "--connect", "udpout:127.0.0.1:14550", "-o",
                                        "/nonexistent/x.plan"], "does not exist"),
    "sim on a serial port": (["sim", "--home", "44.6,7.9", "--connect", "/dev/ttyUSB0,57600"],
                             "serial"),
    "sim home 100,0": (["sim", "--home", "100,0", "--connect", "udpin:127.0.0.1:14550"],
                       "LAT,LON"),
}  # fmt: skip


@pytest.fixture(scope="module")
def planned(vineyard, tmp_path_factory: pytest.TempPathFactory) -> dict[str, str]:
    out = tmp_path_factory.mktemp("params")
    plan = out / "m.plan"
    argv = ["plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
            "--home", vineyard.home_arg, "-o", str(plan)]  # fmt: skip
    assert main(argv) == 0
    return {"plan": str(plan), "dem": str(vineyard.dem), "targets": str(vineyard.targets),
            "home": vineyard.home_arg}  # fmt: skip


def _run(argv: list[str], capsys) -> tuple[int, list[str]]:
    capsys.readouterr()
    try:
        status = main(argv)
    except SystemExit as exc:  # argparse's own refusals exit through OneLineParser
        status = int(exc.code or 0)
    return status, capsys.readouterr().err.strip().splitlines()


def _check(status: int, lines: list[str], says: str) -> None:
    assert status == 2, lines
    assert len(lines) == 1, lines
    assert says in lines[0] and "Traceback" not in lines[0], lines[0]


@pytest.mark.parametrize("name", sorted(PLAN_CASES))
def test_hostile_plan_value(name: str, planned, tmp_path: Path, capsys) -> None:
    flags, says = PLAN_CASES[name]
    flags = [f.format(dem=planned["dem"], tmp=tmp_path) for f in flags]
    argv = ["plan", "--dem", planned["dem"], "--targets", planned["targets"]]
    argv += [] if "--home" in flags else ["--home", planned["home"]]
    argv += [] if "-o" in flags else ["-o", str(tmp_path / "m.plan")]
    status, lines = _run(argv + flags, capsys)
    _check(status, lines, says)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", sorted(OTHER_CASES))
def test_hostile_command_value(name: str, planned, tmp_path: Path, capsys) -> None:
    argv, says = OTHER_CASES[name]
    before = Path(planned["plan"]).read_bytes()
    status, lines = _run([a.format(**planned) for a in argv], capsys)
    _check(status, lines, says)
    assert Path(planned["plan"]).read_bytes() == before
