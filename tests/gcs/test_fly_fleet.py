"""`gcs fly m-1.plan m-2.plan --connect URL`: two vehicles of one SITL on one UDP link, each
checked, started at its delay and followed; one report and one telemetry log per drone.
What was sprayed is checked from each SITL vehicle's own sprayer log."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from pymavlink import mavutil
from sitl_helpers import HOME, free_udp_port
from test_fly import spray_mission, sprays_per_plant

from gcs.cli import main
from gcs.mavlink.link import Link, upload_mission
from gcs.mission.files import write_plan
from sim.sitl.sitl import Sitl, build_fleet

SPEEDUP = 40.0


def test_fly_two_drones_on_one_link(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # both vehicles boot at HOME (their own EKF origins); drone 2's plants lie 4 m further east
    missions = [spray_mission(3), spray_mission(3, shift_m=4.0)]
    plans = [write_plan(m, tmp_path / f"m-{k}.plan") for k, m in enumerate(missions, start=1)]
    port = free_udp_port()
    fleet = build_fleet([HOME, HOME], model="kinematic")
    report = tmp_path / "flight.json"
    with Sitl(fleet, f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        with Link(url) as link:
            for k, mission in enumerate(missions, start=1):
                view = link.for_system(k)
                view.wait_vehicle(5.0)
                upload_mission(view, mission)
        rc = main(["fly", str(plans[0]), str(plans[1]), "--connect", url, "--yes",
                   "--report", str(report), "--start-delays", "0,2"])  # fmt: skip
        logs = [list(ap.spray_log) for ap in sitl.fleet]
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "drone 1: pre-flight checks passed" in out and "drone 2: pre-flight checks" in out
    assert "2/2 drones completed their missions" in out
    assert "drone 2: starting (+2 s)" in out
    for k, mission in enumerate(missions, start=1):
        doc = json.loads((tmp_path / f"flight-{k}.json").read_text())
        assert doc["completed"] is True and doc["end"] == "complete"
        assert [s["id"] for s in doc["sprayed"]] == ["vine-1", "vine-2", "vine-3"]
        assert sprays_per_plant(logs[k - 1], mission) == {f"vine-{j}": 1 for j in (1, 2, 3)}
        tlog = mavutil.mavlink_connection(doc["tlog"])
        sources: set[int] = set()
        while (msg := tlog.recv_match()) is not None:
            if msg.get_type() == "GLOBAL_POSITION_INT":
                sources.add(msg.get_srcSystem())
        assert sources == {k}  # each drone's log holds its own vehicle's telemetry
