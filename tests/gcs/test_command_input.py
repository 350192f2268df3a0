"""Bad input to upload, download, sim, validate and tui through the real console entry point:
one line on stderr naming the string, file or flag and the problem, exit 2, nothing written,
and refused before any connection is made or any flight is flown."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from gcs.errors import GcsError, LinkError
from gcs.mavlink.connection import parse_connection
from gcs.mission.files import write_plan
from gcs.mission.items import Mission, MissionItem
from gcs.outputs import check_output_file, check_output_folder

GCS = [sys.executable, "-m", "gcs.cli"]
HOME = (44.6, 7.9)


def gcs(*args: object, timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*GCS, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        stdin=subprocess.DEVNULL,
    )


def refused(proc: subprocess.CompletedProcess[str], *words: str) -> str:
    """Exit 2, exactly one line on stderr holding every word, no traceback."""
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for word in words:
        assert word in lines[0], (word, lines[0])
    return lines[0]


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def small_mission() -> Mission:
    items = (
        MissionItem.takeoff(10.0),
        MissionItem.waypoint(HOME[0] + 1e-4, HOME[1], 10.0),
        MissionItem.return_to_launch(),
    )
    return Mission(items=items, home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=0.0)


@pytest.fixture(scope="module")
def plans(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    folder = tmp_path_factory.mktemp("plans")
    mission = write_plan(small_mission(), folder / "mission.plan")
    empty = folder / "empty.plan"
    data = json.loads(mission.read_text())
    data["mission"]["items"] = []
    empty.write_text(json.dumps(data))
    a_file = folder / "dem.tif"  # a plain file where a folder is expected
    a_file.write_text("not a folder")
    return SimpleNamespace(mission=mission, empty=empty, file=a_file, folder=folder)


# -- 1. connection strings ----------------------------------------------------------------


@pytest.mark.parametrize(
    ("url", "words"),
    [
        ("udpout:127.0.0.1:99999", ("99999", "1..65535")),
        ("udpin:0.0.0.0:0", ("port 0", "1..65535")),
        ("foo:bar", ("'foo:bar'", "unknown connection type")),
        ("udpout:127.0.0.1:bar", ("'bar'", "not a number")),
        ("udpout:127.0.0.1", ("udpout:HOST:PORT",)),
        ("tcp::5760", ("host is missing",)),
        ("udpout:no-such-host.invalid:14550", ("cannot resolve host", "no-such-host.invalid")),
        ("/dev/ttyUSB0,fast", ("baud rate", "'fast'")),
        ("/dev/ttyUSB0,0", ("baud rate",)),
        ("/dev/no-such-serial-port,57600", ("no such serial device",)),
        ("", ("no connection string",)),
    ],
)
def test_parse_connection_refuses(url: str, words: tuple[str, ...]) -> None:
    with pytest.raises(LinkError) as info:
        parse_connection(url)
    for word in words:
        assert word in str(info.value)


def test_parse_connection_accepts_the_documented_forms() -> None:
    c = parse_connection("udpin:0.0.0.0:14550")
    assert (c.scheme, c.host, c.port, c.listens) == ("udpin", "0.0.0.0", 14550, True)
    assert parse_connection("udpout:localhost:14550").pymavlink == "udpout:localhost:14550"
    assert parse_connection("udp:127.0.0.1:14550").pymavlink == "udpin:127.0.0.1:14550"
    assert not parse_connection("tcp:127.0.0.1:5760").listens
    assert parse_connection("tcpin:0.0.0.0:5760").listens
    serial = parse_connection("/dev/null,57600")
    assert (serial.scheme, serial.device, serial.baud) == ("serial", "/dev/null", 57600)
    assert parse_connection("COM3,115200", resolve=False).baud == 115200
    # resolve=False: syntax only, no look-up
    assert parse_connection("udpout:no-such-host.invalid:1", resolve=False).port == 1


@pytest.mark.parametrize(
    ("url", "word"),
    [
        ("udpout:127.0.0.1:99999", "out of range"),
        ("foo:bar", "unknown connection type"),
        ("udpout:no-such-host.invalid:14550", "cannot resolve host"),
    ],
)
def test_upload_and_download_refuse_a_bad_connection(plans, url: str, word: str) -> None:
    out = plans.folder / "down.plan"
    refused(gcs("upload", plans.mission, "--connect", url, "--timeout", 1, "--no-progress"),
            "gcs upload:", url, word)  # fmt: skip
    refused(gcs("download", "--connect", url, "-o", out, "--timeout", 1, "--no-progress"),
            "gcs download:", url, word)  # fmt: skip
    assert not out.exists()


def test_sim_refuses_a_bad_connection_before_starting() -> None:
    refused(gcs("sim", "--home", "44.6,7.9", "--connect", "udpin:0.0.0.0:99999"),
            "gcs sim:", "udpin:0.0.0.0:99999", "out of range")  # fmt: skip
    refused(gcs("sim", "--home", "44.6,7.9", "--connect", "/dev/null,57600"),
            "gcs sim:", "UDP or TCP")  # fmt: skip


def test_link_checks_the_string_too() -> None:
    from gcs.mavlink.link import Link

    with pytest.raises(LinkError, match="out of range"):
        Link("udpout:127.0.0.1:70000")


# -- 2. the progress bar leaves one error line ------------------------------------------


def test_failed_upload_with_progress_bar_prints_one_line(plans) -> None:
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    line = refused(gcs("upload", plans.mission, "--connect", url, "--timeout", 0.5),
                   "no vehicle heartbeat")  # fmt: skip
    assert line.startswith("gcs upload:")
    out = plans.folder / "never.plan"
    refused(gcs("download", "--connect", url, "-o", out, "--timeout", 0.5), "no vehicle heartbeat")
    assert not out.exists()


def test_progress_bar_is_erased_when_a_transfer_fails(capsys: pytest.CaptureFixture[str]) -> None:
    from gcs.commands._progress import transfer_progress

    with pytest.raises(LinkError), transfer_progress(True) as progress:
        progress("upload", 3, 10)
        raise LinkError("link lost")
    assert capsys.readouterr().err.strip() == ""


# -- 3. numeric flags ---------------------------------------------------------------------


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf", "abc"])
def test_numeric_flags_are_positive_finite(plans, value: str) -> None:
    m, dem = plans.mission, plans.file
    refused(gcs("validate", m, "--dem", dem, "--speedup", value), "--speedup", value)
    refused(gcs("sim", "--home", "44.6,7.9", "--connect", "udpin:127.0.0.1:14551",
                "--speedup", value), "--speedup", value)  # fmt: skip
    refused(gcs("sim", "--home", "44.6,7.9", "--connect", "udpin:127.0.0.1:14551",
                "--duration", value), "--duration", value)  # fmt: skip
    refused(gcs("upload", m, "--connect", "udpout:127.0.0.1:14551", "--timeout", value),
            "--timeout", value)  # fmt: skip
    refused(gcs("download", "--connect", "udpout:127.0.0.1:14551", "-o", plans.folder / "d.plan",
                "--timeout", value), "--timeout", value)  # fmt: skip


def test_validate_mission_refuses_a_bad_speedup() -> None:
    from gcs.validate.run import validate_mission

    for speedup in (0.0, -1.0, float("nan")):
        with pytest.raises(GcsError, match="speed-up"):
            validate_mission(small_mission(), dem_path="unused.tif", speedup=speedup)


# -- 4. an empty mission --------------------------------------------------------------------


def test_empty_mission_is_refused_up_front(plans) -> None:
    t0 = time.monotonic()
    refused(gcs("validate", plans.empty, "--dem", plans.file), str(plans.empty), "no items")
    refused(gcs("upload", plans.empty, "--connect", f"udpout:127.0.0.1:{free_udp_port()}",
                "--timeout", 5, "--no-progress"), str(plans.empty), "no items")  # fmt: skip
    assert time.monotonic() - t0 < 20.0  # neither flew nor waited for a vehicle


# -- 5. download checks its output before connecting ------------------------------------------


@pytest.mark.parametrize(
    ("name", "word"),
    [
        ("mission.json", "unknown file type"),
        ("missing-folder/mission.plan", "does not exist"),
        ("dem.tif/mission.plan", "is a file, not a folder"),
        (".", "unknown file type"),
    ],
)
def test_download_checks_the_output_before_connecting(plans, name: str, word: str) -> None:
    out = plans.folder / name
    t0 = time.monotonic()
    proc = gcs("download", "--connect", f"udpout:127.0.0.1:{free_udp_port()}", "-o", out,
               "--timeout", 20, "--no-progress")  # fmt: skip
    line = refused(proc, word)
    assert "heartbeat" not in line
    assert time.monotonic() - t0 < 15.0  # did not wait 20 s for a vehicle


def test_output_checks() -> None:
    with pytest.raises(GcsError, match="is a folder"):
        check_output_file(Path(__file__).parent)
    with pytest.raises(GcsError, match="not a regular file"):
        check_output_file("/dev/null")
    with pytest.raises(GcsError, match="is a file, not a folder"):
        check_output_folder(Path(__file__) / "sub" / "dir")
    assert check_output_folder(Path(__file__).parent / "not-yet" / "made")


# -- 6. the TUI refuses bad arguments before taking the screen -------------------------------


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (("--dem", "nope.tif", "--targets", "nope.csv"), ("nope.tif", "no such file", "--dem")),
        (("--home", "abc"), ("--home", "abc")),
        (("--connect", "udpin:0.0.0.0:99999"), ("udpin:0.0.0.0:99999", "out of range")),
        (("-o", "mission.json"), ("mission.json", "unknown mission file type")),
    ],
)
def test_tui_refuses_bad_arguments_before_the_app(args: tuple[str, ...], words) -> None:
    refused(gcs("tui", *args, timeout=30.0), "gcs tui:", *words)


def test_tui_removes_the_demo_folder_when_the_app_dies(monkeypatch, tmp_path: Path) -> None:
    import tempfile

    from gcs.cli import main
    from gcs.tui.app import SprayGcsApp

    made: list[Path] = []

    def crash(self: SprayGcsApp, *_a: Any, **_k: Any) -> None:
        self._demo_dir = tempfile.TemporaryDirectory(prefix="spray-gcs-demo-", dir=tmp_path)
        made.append(Path(self._demo_dir.name))
        raise GcsError("the app died")

    monkeypatch.setattr(SprayGcsApp, "run", crash)
    assert main(["tui"]) == 2
    assert made and not made[0].exists()


# -- 7. validate_demo returns, does not print, and flies every drone -----------------------


def _fake_validation(calls: list[Any]) -> Any:
    from gcs.validate.judge import FlightLog
    from gcs.validate.run import ValidationResult

    def fake(mission: Mission, **kw: Any) -> ValidationResult:
        calls.append((mission, kw))
        png = Path(kw["plots_dir"]) / kw["plot_name"]
        png.write_bytes(b"png")
        n = len(mission.items)
        report = {
            "exit_status": "complete", "waypoints_reached": n, "waypoints_total": n,
            "max_cross_track_m": 0.5, "real_time_factor": 50.0,
        }  # fmt: skip
        empty = np.zeros((0, 3))
        flight = FlightLog(
            t_s=np.zeros(0), pos_enu=empty, agl_m=np.zeros(0), att_t_s=np.zeros(0),
            euler_rad=empty, reached=(), planned_enu=empty,
        )  # fmt: skip
        return ValidationResult(
            report=report, passed=True, problems=(), flight=flight, plots={"flight": png}
        )

    return fake


def _fake_fleet(calls: list[Any]) -> Any:
    """validate_fleet as the fake validate_mission per drone, plus the fleet's separation."""
    from gcs.validate.fleet import FleetValidation

    one = _fake_validation(calls)

    def fake(missions: Any, **kw: Any) -> FleetValidation:
        results = []
        for mission, name in zip(missions, kw["plot_names"], strict=True):
            r = one(mission, plots_dir=kw["plots_dir"], plot_name=name)
            r.report["separation"] = {"min_separation_m": 6.0, "at_s": 3.0, "drones": [1, 2],
                                      "required_m": kw["separation_m"]}  # fmt: skip
            r.report["min_separation_m"] = 6.0
            results.append(r)
        return FleetValidation(results=tuple(results), report={}, passed=True, problems=(),
                               approach=None)  # fmt: skip

    return fake


def test_validate_demo_flies_every_drone_and_prints_nothing(
    monkeypatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import gcs.validate.fleet as fleet
    import gcs.validate.run as validate

    calls: list[Any] = []
    monkeypatch.setattr(fleet, "validate_fleet", _fake_fleet(calls))  # flown together
    one, two = small_mission(), small_mission()
    plan = SimpleNamespace(
        missions=(one, two), inputs=SimpleNamespace(terrain=object(), obstacles=None)
    )
    done = validate.validate_demo(plan, tmp_path)
    assert capsys.readouterr() == ("", "")
    assert [c[0] for c in calls] == [one, two]
    assert [d.drone for d in done] == [1, 2]
    assert [d.report_path.name for d in done] == ["validation.json", "validation-2.json"]
    assert (tmp_path / "flight.png").exists() and (tmp_path / "flight-2.png").exists()
    assert json.loads((tmp_path / "validation-2.json").read_text())["exit_status"] == "complete"


def test_demo_prints_one_validation_line_per_drone(
    monkeypatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import gcs.validate.fleet as fleet
    from gcs.cli import main

    calls: list[Any] = []
    monkeypatch.setattr(fleet, "validate_fleet", _fake_fleet(calls))  # flown together
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--targets", "8", "--drones", "2"]) == 0
    capsys_out = capsys.readouterr().out
    lines = [x for x in capsys_out.splitlines() if "validation" in x]
    assert len(calls) == 2 and len(lines) == 2, lines
    assert lines[0].startswith("  validation drone 1: passed (complete, ")
    assert lines[1].startswith("  validation drone 2: passed (complete, ")
    assert lines[1].endswith(f"wrote {out / 'validation-2.json'}")
    assert "drones flown together: min_separation_m 6.00 m (drones 1 and 2" in capsys_out
    assert (out / "validation.json").exists() and (out / "flight-2.png").exists()


# -- 8. validate checks its outputs before flying -----------------------------------------------


@pytest.mark.parametrize(
    ("flag", "name", "word"),
    [
        ("--report", "dem.tif/r.json", "is a file, not a folder"),
        ("--report", "missing/r.json", "does not exist"),
        ("--report", ".", "is a folder"),
        ("--plots", "dem.tif", "is a file, not a folder"),
        ("--plots", "dem.tif/sub", "is a file, not a folder"),
    ],
)
def test_validate_checks_outputs_before_flying(plans, flag: str, name: str, word: str) -> None:
    target = plans.folder / name
    t0 = time.monotonic()
    refused(gcs("validate", plans.mission, "--dem", plans.file, flag, target), str(target), word)
    assert time.monotonic() - t0 < 15.0
    assert not (plans.folder / "missing").exists()


def test_validate_refuses_a_device_as_report(plans) -> None:
    refused(gcs("validate", plans.mission, "--dem", plans.file, "--report", "/dev/null"),
            "/dev/null", "not a regular file")  # fmt: skip
