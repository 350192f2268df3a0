"""gcs fly refuses a vehicle that does not stand at its mission's launch point (the planned
home): the take-off and the first path were planned clear from there, and with several drones
one on its neighbour's pad would fly the neighbour's climb-out."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from sitl_helpers import HOME, free_udp_port, running_sitl
from test_fly import spray_mission

from gcs.cli import main
from gcs.mavlink.link import upload
from gcs.mission.files import write_plan


@pytest.mark.parametrize(("north_m", "flies"), [(10.0, False), (1.0, True)])
def test_fly_checks_the_vehicle_stands_at_the_launch_point(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], north_m: float, flies: bool
) -> None:
    mission = dataclasses.replace(spray_mission(2), home_lat_deg=HOME[0] + north_m / 111_195.0)
    plan = write_plan(mission, tmp_path / "m.plan")
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=20.0) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        rc = main(["fly", str(plan), "--connect", url, "--yes"])
        armed_ever = bool(sitl.ap.spray_log) or rc == 0
    captured = capsys.readouterr()
    if flies:
        assert rc == 0, captured.out + captured.err
        return
    assert rc == 2 and not armed_ever
    (line,) = captured.err.strip().splitlines()
    assert "the vehicle stands 10.0 m from the mission's launch point" in line
