"""`gcs upload` against vehicles that behave as ArduPilot and PX4 do (the SITL's mission server,
sim/sitl/mission_server.py, in its "ardupilot" and "px4" flavours), over real UDP sockets.

ArduPilot asks with the legacy MISSION_REQUEST, stores items in AP_Mission's form, writes them
as they arrive (a cut-off upload leaves a partial mission), answers a duplicate with
INVALID_SEQUENCE and a second uploader with DENIED. PX4 keeps the old list until an upload
completes and echoes positioned items in the INT frames.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_helpers import HOME, free_udp_port, running_sitl, survey

from gcs.cli import main
from gcs.errors import LinkError, TransferError, VehicleBusyError
from gcs.mavlink.link import Link, Timing, parse_signing_key, upload, upload_mission
from gcs.mavlink.verify import verify_mission
from gcs.mission.files import write_plan
from gcs.mission.items import Mission, MissionItem
from sim.sitl.mission_server import MissionServer
from sim.sitl.sitl import Sitl

FAST = Timing(ack_timeout_s=0.3, retries=2, attempts=1)


def precise_mission(n: int, seed: int = 3) -> Mission:
    """Waypoints at full 1e-7 degree precision (a float32 MISSION_ITEM would move them)."""
    rng = np.random.default_rng(seed)
    items = [MissionItem.takeoff(12.0), MissionItem.sprayer(True)]
    for _ in range(n):
        lat = round(HOME[0] + rng.uniform(-1e-3, 1e-3), 7)
        lon = round(HOME[1] + rng.uniform(-1e-3, 1e-3), 7)
        items.append(MissionItem.waypoint(lat, lon, round(rng.uniform(8.0, 15.0), 3), hold_s=2.0))
    items += [MissionItem.sprayer(False), MissionItem.return_to_launch()]
    return Mission(items=tuple(items), home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=0.0)


def assert_positions_exact(mission: Mission, stored: tuple[Any, ...]) -> None:
    """Every positioned item is stored at exactly its 1e-7 degree integers."""
    positioned = [(i, it) for i, it in enumerate(mission.items) if it.has_position]
    assert positioned
    for i, item in positioned:
        assert (stored[i].x, stored[i].y) == (round(item.lat_deg * 1e7), round(item.lon_deg * 1e7))


def test_gcs_upload_on_ardupilot_stores_every_position_to_1e7_deg(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    mission = precise_mission(25)
    plan = tmp_path / "m.plan"
    write_plan(mission, plan)
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        code = main(["upload", str(plan), "--connect", f"udpout:127.0.0.1:{port}", "--no-progress"])
        assert code == 0, capsys.readouterr().err
        stored = sitl.ap.server.lists[0]
    out = capsys.readouterr().out
    assert "ardupilot 4.5.7 vehicle 1" in out and "verified by download" in out
    assert len(stored) == len(mission.items) + 1  # home at seq 0
    assert_positions_exact(mission, stored[1:])
    # and it is stored the AP_Mission way: altitude in cm, hold in whole seconds, DO items frame 0
    assert stored[3].z == pytest.approx(round(mission.items[2].alt_m * 100) / 100, abs=0.011)
    assert stored[2].frame == 0 and (stored[2].x, stored[2].y, stored[2].z) == (0, 0, 0.0)


@contextmanager
def px4_sitl(url: str) -> Iterator[Sitl]:
    """The SITL with PX4's mission protocol and a PX4 heartbeat (the autopilot id decides the
    ground station's wire layout: no home item at seq 0)."""
    with running_sitl(url) as sitl:
        ap = sitl.ap
        ap.server = MissionServer(mav=ap.mav, flavour="px4")
        heartbeat = ap.telemetry.heartbeat

        def px4_heartbeat() -> Any:
            msg = heartbeat()
            msg.autopilot = mavlink.MAV_AUTOPILOT_PX4
            return msg

        ap.telemetry.heartbeat = px4_heartbeat  # type: ignore[method-assign]
        ap.telemetry._builders[0] = px4_heartbeat
        yield sitl


def test_upload_on_px4_stores_every_position_and_verifies() -> None:
    mission = Mission(
        items=tuple(i for i in precise_mission(20).items if i.command not in (216,)),
        home_lat_deg=HOME[0],
        home_lon_deg=HOME[1],
        home_alt_m=0.0,
        firmware="px4",
    )  # fmt: skip  (PX4 has no DO_SPRAYER)
    port = free_udp_port()
    with px4_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        result = upload(f"udpout:127.0.0.1:{port}", mission)
        stored = sitl.ap.server.lists[0]
    assert result.vehicle.firmware == "px4" and result.wire_items == len(mission.items)
    assert len(stored) == len(mission.items)
    assert_positions_exact(mission, stored)
    positioned = [i for i, item in enumerate(mission.items) if item.has_position]
    assert {result.downloaded.items[i].frame for i in positioned} == {6}  # echoed as INT frames
    verify_mission(mission, result.downloaded, firmware="px4")


def test_duplicated_items_get_invalid_sequence_and_the_upload_goes_on() -> None:
    port = free_udp_port()
    mission = survey(15)
    acks: list[int] = []
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        send, recv = link.send, link.recv

        def send_twice(msg: Any) -> None:
            send(msg)
            if msg.get_type() == "MISSION_ITEM_INT":
                send(msg)  # the radio repeats it: ArduPilot answers INVALID_SEQUENCE

        def spy(timeout_s: float) -> Any:
            msg = recv(timeout_s)
            if msg is not None and msg.get_type() == "MISSION_ACK":
                acks.append(int(msg.type))
            return msg

        link.send, link.recv = send_twice, spy  # type: ignore[method-assign]
        result = upload_mission(link, mission)
        stored = sitl.ap.server.lists[0]
    assert acks.count(int(mavlink.MAV_MISSION_INVALID_SEQUENCE)) >= 10
    assert len(stored) == 16
    verify_mission(mission, result.downloaded, firmware="ardupilot")


def test_cut_upload_reports_the_partial_mission_the_vehicle_now_holds() -> None:
    port = free_udp_port()
    old, new = survey(8, spacing_deg=3e-5), survey(12)
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        upload_mission(link, old)
        sitl.ap.server._protocol.upload_timeout_s = 1.5  # ArduPilot's is 8 s
        send = link.send

        def radio_dies_after_item_4(msg: Any) -> None:
            if msg.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.seq > 4:
                return
            send(msg)

        link.send = radio_dies_after_item_4  # type: ignore[method-assign]
        started = time.monotonic()
        # our retries run out, or the vehicle gives up first (OPERATION_CANCELLED): either way
        with pytest.raises(TransferError) as info:
            upload_mission(link, new, timing=FAST)
        link.send = send  # type: ignore[method-assign]
        took = time.monotonic() - started
    text = str(info.value)
    assert "cable" not in text  # a heartbeat did arrive
    assert text.endswith("the vehicle holds a partial mission (4 of 12 items match): do not fly it")
    assert took < 10.0


def test_second_ground_station_is_denied_with_a_clear_line(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    plan = tmp_path / "m.plan"
    write_plan(survey(6), plan)
    url = f"udpout:127.0.0.1:{port}"
    with running_sitl(f"udpin:127.0.0.1:{port}"), Link(url, source_system=250) as other:
        other.wait_vehicle(5.0)
        other.send(other.mav.mission_count_encode(1, 1, 30, 0))  # and never sends an item
        time.sleep(0.2)
        with pytest.raises(VehicleBusyError):
            upload(f"udpout:127.0.0.1:{port}", survey(6))
        code = main(["upload", str(plan), "--connect", f"udpout:127.0.0.1:{port}", "--no-progress"])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("gcs upload: another ground station is uploading to the vehicle")


def test_silent_mission_protocol_times_out_without_a_cable_hint() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        sitl.ap.server.handle = lambda msg, now_s: []  # type: ignore[method-assign]
        with pytest.raises(TransferError) as info:
            upload(f"udpout:127.0.0.1:{port}", survey(5), timing=FAST)
    text = str(info.value)
    assert "stopped answering" in text and "cable" not in text
    assert "what the vehicle holds is unknown" in text


def test_a_booting_vehicle_is_named_and_waited_for() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        sitl.ap.telemetry.booting = True
        with Link(f"udpout:127.0.0.1:{port}") as link, pytest.raises(LinkError) as info:
            link.wait_vehicle(1.5)
        assert "vehicle found but still booting" in str(info.value)
        threading.Timer(0.8, lambda: setattr(sitl.ap.telemetry, "booting", False)).start()
        with Link(f"udpout:127.0.0.1:{port}") as link:
            assert link.wait_vehicle(5.0).version_known  # waits for the boot to end


def test_a_vehicle_that_signs_is_named_when_we_have_no_key() -> None:
    key = parse_signing_key("42" * 32)
    port = free_udp_port()
    # the vehicle sends (signed) to a fixed address, as a radio or ArduPilot's udpclient does
    with running_sitl(f"udpout:127.0.0.1:{port}", signing_key=key):
        with Link(f"udpin:127.0.0.1:{port}") as link, pytest.raises(LinkError) as info:
            link.wait_vehicle(5.0)
        assert "the vehicle requires MAVLink 2 signing: give --signing-key" in str(info.value)
        with Link(f"udpin:127.0.0.1:{port}", signing_key=key) as link:
            vehicle = link.wait_vehicle(5.0)
            assert vehicle.version_known and vehicle.mission_int


def test_lost_final_ack_is_settled_by_the_verification_download() -> None:
    port = free_udp_port()
    mission = survey(10)
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        recv = link.recv
        dropped: list[int] = []

        def lose_the_accept(timeout_s: float) -> Any:
            msg = recv(timeout_s)
            accepted = int(mavlink.MAV_MISSION_ACCEPTED)
            ack = msg is not None and msg.get_type() == "MISSION_ACK"
            if ack and not dropped and int(msg.type) == accepted:
                dropped.append(1)
                return None
            return msg

        link.recv = lose_the_accept  # type: ignore[method-assign]
        result = upload_mission(link, mission, timing=FAST)
        stored = sitl.ap.server.lists[0]
    assert dropped and len(stored) == 11
    verify_mission(mission, result.downloaded, firmware="ardupilot")


def test_what_the_vehicle_holds_in_words() -> None:
    from gcs.mavlink.link import _holding

    new = survey(6).items
    old = (MissionItem.waypoint(45.01, 7.61, 10.0), MissionItem.waypoint(45.02, 7.62, 10.0))
    assert _holding(new, (), "ardupilot") == "the vehicle holds no mission"
    assert _holding(new, new, "ardupilot").startswith("the vehicle holds the whole new mission")
    assert _holding(new, (*new[:2], *old), "ardupilot") == (
        "the vehicle holds a partial mission (2 of 6 items match): do not fly it"
    )
    assert _holding(new, old, "px4") == "the vehicle kept its old mission (2 items)"
    cut = tuple(old) * 3
    assert _holding(new, cut, "ardupilot") == (
        "the vehicle kept its old mission (6 items, perhaps cut to the new item count)"
    )


def test_fence_and_rally_verify_as_ardupilot_stores_them() -> None:
    lat, lon = HOME
    corners = ((1, 1), (1, -1), (-1, -1), (-1, 1))
    fence = tuple(
        MissionItem(command=5001, frame=3, param1=4.0, lat_deg=round(lat + a * 1.23456e-3, 7),
                    lon_deg=round(lon + b * 1.23456e-3, 7), alt_m=0.0)
        for a, b in corners
    )  # fmt: skip
    rally = (MissionItem(command=5100, frame=3, lat_deg=lat + 2e-4, lon_deg=lon, alt_m=25.0),)
    base = survey(6)
    mission = Mission(
        items=base.items, home_lat_deg=lat, home_lon_deg=lon, home_alt_m=0.0,
        fence=fence, rally=rally,
    )  # fmt: skip
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        result = upload(f"udpout:127.0.0.1:{port}", mission)
        stored_fence = sitl.ap.server.lists[1]
    assert len(result.downloaded.fence) == 4 and len(result.downloaded.rally) == 1
    assert [(s.x, s.y) for s in stored_fence] == [
        (round(f.lat_deg * 1e7), round(f.lon_deg * 1e7)) for f in fence
    ]


def test_vehicle_without_mission_int_gets_legacy_items_and_verifies_at_float32() -> None:
    port = free_udp_port()
    mission = precise_mission(12)
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        builders = sitl.ap.telemetry._builders
        version = builders[148]

        def without_mission_int() -> Any:
            msg = version()
            msg.capabilities &= ~int(mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
            return msg

        builders[148] = without_mission_int
        result = upload(f"udpout:127.0.0.1:{port}", mission)
        stored = sitl.ap.server.lists[0][1:]
    assert result.vehicle.version_known and not result.vehicle.mission_int
    positioned = [(i, it) for i, it in enumerate(mission.items) if it.has_position]
    errors = [abs(stored[i].x - round(it.lat_deg * 1e7)) for i, it in positioned]
    assert max(errors) > 0  # the float32 MISSION_ITEM did move positions (this is why INT)
    assert max(errors) < 100  # by less than 1e-5 deg


def test_vehicle_that_never_answers_autopilot_version_is_assumed_mission_int() -> None:
    port = free_udp_port()
    mission = precise_mission(6)
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        del sitl.ap.telemetry._builders[148]  # REQUEST_MESSAGE(148) and 520: UNSUPPORTED
        started = time.monotonic()
        with Link(f"udpout:127.0.0.1:{port}") as link:
            vehicle = link.wait_vehicle(5.0)
            took = time.monotonic() - started
            assert not vehicle.version_known and vehicle.mission_int  # MAVLink 2 ArduPilot
            upload_mission(link, mission)
        stored = sitl.ap.server.lists[0][1:]
    assert took < 3.0
    assert_positions_exact(mission, stored)


def test_refill_mission_needs_continue_after_land_and_set_params_sets_it(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    lat, lon = HOME
    items = (
        MissionItem.takeoff(10.0), MissionItem.waypoint(lat + 1e-4, lon, 10.0),
        MissionItem.land(lat, lon, 0.0), MissionItem.takeoff(10.0),
        MissionItem.waypoint(lat, lon + 1e-4, 10.0), MissionItem.return_to_launch(),
    )  # fmt: skip
    plan = tmp_path / "refill.plan"
    write_plan(Mission(items=items, home_lat_deg=lat, home_lon_deg=lon, home_alt_m=0.0), plan)
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        assert main(["upload", str(plan), "--connect", url, "--no-progress"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert err == [
            "gcs upload: the mission lands to refill and continues: ArduCopter needs "
            "MIS_OPTIONS bit 2 (ContinueAfterLand); rerun with --set-params to set it"
        ]
        assert sitl.ap.server.lists[0] == ()  # refused before anything was sent
        assert main(["upload", str(plan), "--connect", url, "--no-progress", "--set-params"]) == 0
        out = capsys.readouterr().out.splitlines()
        assert out[0].startswith("set MIS_OPTIONS 0 -> 4 (bit 2 ContinueAfterLand")
        assert int(sitl.ap.params.get("MIS_OPTIONS")) & 4
        assert len(sitl.ap.server.lists[0]) == 7
