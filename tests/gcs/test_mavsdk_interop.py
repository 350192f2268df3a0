"""Interoperability with MAVSDK 4 (an independent MAVLink implementation), both ways.

1. MAVSDK as the ground station against our SITL: it imports our .plan with its own QGC
   importer, uploads, downloads, arms, starts the mission, follows mission progress to the last
   item and reads telemetry positions.
2. MAVSDK's MissionRawServer as the vehicle receiving `gcs upload` (and serving the download
   that verifies it).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from sitl_helpers import HOME, free_udp_port, running_sitl, survey

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer  # noqa: E402
from mavsdk.plugins.telemetry.telemetry import Telemetry  # noqa: E402

from gcs.cli import main  # noqa: E402
from gcs.mavlink.link import upload  # noqa: E402
from gcs.mission.files import read_plan, write_plan  # noqa: E402
from gcs.mission.items import Mission, MissionItem  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"


def small_mission() -> Mission:
    items = [MissionItem.takeoff(8.0), MissionItem.sprayer(True)]
    for i in range(1, 4):
        items.append(
            MissionItem.waypoint(HOME[0] + i * 5e-5, HOME[1] + (i % 2) * 5e-5, 8.0, hold_s=1.0)
        )
    items += [MissionItem.sprayer(False), MissionItem.return_to_launch()]
    return Mission(items=tuple(items), home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=0.0)


def test_mavsdk_ground_station_flies_our_plan_on_our_sitl(tmp_path) -> None:  # type: ignore[no-untyped-def]
    mission = small_mission()
    plan = tmp_path / "ours.plan"
    write_plan(mission, plan)
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}", speedup=10.0) as sitl:
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert int(gcs.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
            system = gcs.first_autopilot(10.0)
            assert system is not None
            raw = MissionRaw(system)
            imported = raw.import_qgroundcontrol_mission(str(plan))
            wire = imported.mission_items
            # MAVSDK puts the planned home first for ArduPilot, like we do
            assert len(wire) == len(mission.items) + 1
            raw.upload_mission(wire)
            stored = sitl.ap.server.lists[0]
            assert [s.command for s in stored[1:]] == [i.command for i in mission.items]
            assert stored[3].x == round(mission.items[2].lat_deg * 1e7)
            back = raw.download_mission()
            assert [(b.seq, b.command, b.x, b.y) for b in back[1:]] == [
                (w.seq, w.command, w.x, w.y) for w in wire[1:]
            ]
            progress: list[tuple[int, int]] = []
            done = threading.Event()

            def on_progress(p, _ud=None) -> None:  # type: ignore[no-untyped-def]
                progress.append((p.current, p.total))
                if p.total and p.current >= p.total:
                    done.set()

            raw.subscribe_mission_progress(on_progress)
            telemetry = Telemetry(system)
            positions: list[tuple[float, float, float]] = []
            telemetry.subscribe_position(
                lambda p, _ud=None: positions.append(
                    (p.latitude_deg, p.longitude_deg, p.relative_altitude_m)
                )
            )
            Action(system).arm()
            raw.start_mission()
            assert done.wait(60.0), progress
            # up to completion: after the landing ArduCopter (and the SITL) resets the mission
            # to its start on disarming, so later reports go back to item 1
            end = next(k for k, (c, t) in enumerate(progress) if t and c >= t)
            flown = progress[: end + 1]
            assert flown[-1][0] == flown[-1][1] == len(wire)  # MAVSDK counts the home item
            currents = [c for c, _ in flown]
            assert currents == sorted(currents)
            assert len(positions) > 20
            lat, lon, _ = positions[-1]
            assert lat == pytest.approx(HOME[0], abs=1e-4)  # back home after RTL
            assert lon == pytest.approx(HOME[1], abs=1e-4)
            assert max(p[2] for p in positions) == pytest.approx(15.0, abs=1.0)  # RTL altitude
            assert sum(abs(p[2] - 8.0) < 0.5 for p in positions) > 5  # cruising at 8 m
            far = max(positions, key=lambda p: p[0])
            assert far[0] == pytest.approx(mission.items[4].lat_deg, abs=2e-5)
            assert sitl.ap.reached[-1] == len(wire) - 1
        finally:
            gcs.destroy()


def test_mavsdk_uploads_qgc_sample_plans_to_our_sitl() -> None:
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}") as sitl:
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = gcs.first_autopilot(10.0)
            raw = MissionRaw(system)
            plan = DATA / "qgc_simple_square.plan"
            if not plan.exists():
                pytest.skip("qgc_simple_square.plan not in tests/data")
            items = raw.import_qgroundcontrol_mission(str(plan)).mission_items
            raw.upload_mission(items)
            assert len(sitl.ap.server.lists[0]) == len(items)
            # and our own reader agrees with MAVSDK's about the same file
            ours = read_plan(plan)
            assert [i.command for i in ours.items] == [m.command for m in items[1:]]
        finally:
            gcs.destroy()


def test_gcs_upload_to_mavsdk_mission_raw_server(tmp_path) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    vehicle = Mavsdk(Configuration.create_with_component_type(ComponentType.AUTOPILOT))
    try:
        assert int(vehicle.add_any_connection(f"udpout://127.0.0.1:{port}")) == 0
        server = MissionRawServer(vehicle.server_component())
        incoming: list[object] = []
        got = threading.Event()

        def on_mission(result, plan, _ud=None) -> None:  # type: ignore[no-untyped-def]
            incoming.append((result, plan))
            got.set()

        server.subscribe_incoming_mission(on_mission)
        mission = survey(25)
        result = upload(f"udpin:127.0.0.1:{port}", mission, timeout_s=10.0)
        assert got.wait(5.0)
        status, plan = incoming[-1]
        assert int(status) == 1  # MissionRawServerResult.SUCCESS
        items = plan.mission_items
        assert result.vehicle.firmware == "generic"  # MAVSDK is no ArduPilot: no home item
        assert len(items) == len(mission.items) == result.wire_items
        for sent, received in zip(mission.items, items, strict=True):
            assert received.command == sent.command
            if sent.has_position:
                assert received.x == round(sent.lat_deg * 1e7)
                assert received.y == round(sent.lon_deg * 1e7)
                assert received.z == pytest.approx(sent.alt_m)
        assert result.downloaded.matches(mission)
        # the command line too: exit 0 only when accepted and verified
        plan_path = tmp_path / "m.plan"
        write_plan(survey(12), plan_path)
        code = main(
            ["upload", str(plan_path), "--connect", f"udpin:127.0.0.1:{port}", "--no-progress"]
        )
        assert code == 0
        time.sleep(0.2)
        assert len(incoming[-1][1].mission_items) == 12
    finally:
        vehicle.destroy()


def test_mavsdk_action_takeoff_rtl_on_our_sitl() -> None:
    """MAVSDK's Action plugin drives our modes and commands (GUIDED takeoff, RTL, disarm)."""
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}", speedup=10.0) as sitl:
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = gcs.first_autopilot(10.0)
            action = Action(system)
            action.set_takeoff_altitude(7.0)
            action.arm()
            action.takeoff()
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and sitl.ap.model.pos_enu[2] < 6.5:
                time.sleep(0.05)
            assert sitl.ap.model.pos_enu[2] == pytest.approx(7.0, abs=0.6)
            assert sitl.ap.mode == 4  # GUIDED
            action.return_to_launch()
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline and sitl.ap.model.armed:
                time.sleep(0.05)
            assert sitl.ap.mode == 6 and not sitl.ap.model.armed and sitl.ap.model.landed
        finally:
            gcs.destroy()


def test_mavsdk_goto_location_flies_there_in_guided() -> None:
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}", speedup=10.0) as sitl:
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            gcs.add_any_connection(f"udpin://127.0.0.1:{port}")
            system = gcs.first_autopilot(10.0)
            action = Action(system)
            action.set_takeoff_altitude(5.0)
            action.arm()
            action.takeoff()
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and sitl.ap.model.pos_enu[2] < 4.6:
                time.sleep(0.05)
            lat, lon = HOME[0] + 2e-4, HOME[1] + 1e-4  # ~22 m north, ~8 m east
            action.goto_location(lat, lon, 8.0, 0.0)  # absolute altitude: home ground is 0 m
            deadline = time.monotonic() + 30.0
            while time.monotonic() < deadline:
                there = sitl.ap.position_geodetic()
                if abs(there[0] - lat) < 5e-6 and abs(there[1] - lon) < 5e-6:
                    break
                time.sleep(0.05)
            there = sitl.ap.position_geodetic()
            assert there[0] == pytest.approx(lat, abs=1e-5)
            assert there[1] == pytest.approx(lon, abs=1e-5)
            assert there[2] == pytest.approx(8.0, abs=0.7)
        finally:
            gcs.destroy()
