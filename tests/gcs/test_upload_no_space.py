"""`gcs upload` of a mission longer than the vehicle's storage (the SITL with a small
mission_capacity, refusing MISSION_COUNT with NO_SPACE as ArduPilot does): one line saying how
many items the vehicle takes against the file's, that it kept its old mission, and what to do
(gcs plan --max-items, BRD_SD_MISSION)."""

from __future__ import annotations

from pathlib import Path

import pytest
from sitl_helpers import free_udp_port, running_sitl, survey

from gcs.cli import main
from gcs.mavlink.no_space import SD_MISSION_MAX_ITEMS, capacity_from_text, no_space_message
from gcs.mission.files import write_plan
from sim.sitl.autopilot import AutopilotConfig

CAPACITY = 60


def _upload(path: Path, url: str, capsys: pytest.CaptureFixture[str]) -> tuple[int, list[str]]:
    rc = main(["upload", str(path), "--connect", url, "--no-progress"])
    return rc, capsys.readouterr().err.strip().splitlines()


def test_no_space_says_what_fits_and_what_to_do(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    small, big = tmp_path / "small.plan", tmp_path / "big.plan"
    write_plan(survey(40), small)
    write_plan(survey(150), big)
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    config = AutopilotConfig(mission_capacity=CAPACITY)
    with running_sitl(f"udpin:127.0.0.1:{port}", config=config) as sitl:
        assert main(["upload", str(small), "--connect", url, "--no-progress"]) == 0
        capsys.readouterr()
        rc, err = _upload(big, url, capsys)
        assert len(sitl.ap.server.lists[0]) == 41  # untouched: home + the small mission
    assert rc == 2 and len(err) == 1, err
    line = err[0]
    assert "NO_SPACE" in line
    assert "this mission needs 151 (150 items + home)" in line
    assert "kept its old mission (40 items)" in line  # not "a partial mission"
    assert "--max-items 60" in line and "BRD_SD_MISSION 3 (KB" in line  # 151 x 15 B


def test_the_capacity_the_vehicle_states_is_the_one_to_plan_for(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """ArduPilot follows its NO_SPACE with "Only N items are supported"
    (MissionItemProtocol::handle_mission_count), as the SITL does: that N is the --max-items
    to plan with."""
    big = tmp_path / "big.plan"
    write_plan(survey(150), big)
    port = free_udp_port()
    config = AutopilotConfig(mission_capacity=CAPACITY)
    with running_sitl(f"udpin:127.0.0.1:{port}", config=config):
        rc, err = _upload(big, f"udpout:127.0.0.1:{port}", capsys)
    assert rc == 2 and len(err) == 1, err
    assert f"stores at most {CAPACITY} items and this mission needs 151" in err[0]
    assert f"gcs plan ... --max-items {CAPACITY}" in err[0]
    assert "holds no mission" in err[0]


def test_the_message_of_a_mission_too_big_even_for_the_sd_card() -> None:
    assert capacity_from_text("Only 650 items are supported") == 650
    assert capacity_from_text("Mission: 3 WP") is None
    line = no_space_message(wire_items=4823, file_items=4822, capacity=650, held_items=581,
                            firmware="ardupilot")  # fmt: skip
    assert "at most 650 items and this mission needs 4823 (4822 items + home)" in line
    assert "--max-items 650" in line and "kept its old mission (581 items)" in line
    assert f"BRD_SD_MISSION's 64 KB on a microSD card hold: {SD_MISSION_MAX_ITEMS}" in line
    px4 = no_space_message(wire_items=900, file_items=900, capacity=None, held_items=None,
                           firmware="px4")  # fmt: skip
    assert "BRD_SD_MISSION" not in px4 and "(900 items)" in px4 and "unknown" in px4
