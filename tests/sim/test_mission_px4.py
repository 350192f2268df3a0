"""The PX4-flavoured vehicle side of the mission protocol (mavlink_mission.cpp), fake time."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mission_wire import (
    OTHER_GCS,
    VEHICLE,
    R,
    ack,
    count,
    float_item,
    item,
    of_type,
    one,
    request,
    request_int,
    request_list,
)

from sim.sitl.mission_server import FENCE, MISSION, MissionServer


def px4(**kw: object) -> MissionServer:
    return MissionServer(mav=VEHICLE, flavour="px4", **kw)  # type: ignore[arg-type]


def upload(server: MissionServer, n: int, *, t: float = 0.0, x0: int = 450_000_000) -> list[object]:
    out = server.handle(count(n), t)
    for seq in range(n):
        req = out[0]
        assert req.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT") and req.seq == seq
        out = server.handle(item(seq, x=x0 + seq, p=(0.0, 0.0, 0.0, 0.0)), t)
    return out


def download(server: MissionServer, *, use_int: bool = True, t: float = 0.0) -> list[object]:
    n = one(server.handle(request_list(), t), "MISSION_COUNT").count
    kind = "MISSION_ITEM_INT" if use_int else "MISSION_ITEM"
    ask = request_int if use_int else request
    got = [one(server.handle(ask(seq), t), kind) for seq in range(n)]
    assert server.handle(ack(R.MAV_MISSION_ACCEPTED), t) == []
    return got


def test_requests_switch_to_int_once_the_ground_station_speaks_int_and_no_home_at_seq_0() -> None:
    server = px4(home=lambda: (45.0, 7.0, 100.0))
    out = server.handle(count(3), 0.0)
    assert one(out, "MISSION_REQUEST").seq == 0  # _int_mode starts false
    out = server.handle(item(0, p=(0, 0, 0, 0)), 0.0)
    assert one(out, "MISSION_REQUEST_INT").seq == 1
    server.handle(item(1, p=(0, 0, 0, 0)), 0.0)
    assert one(server.handle(item(2, p=(0, 0, 0, 0)), 0.0), "MISSION_ACK").type == 0
    back = download(server)
    assert [m.x for m in back] == [450_000_000, 450_000_100, 450_000_200]  # seq 0 is not home


def test_a_cut_off_upload_keeps_the_old_mission_and_times_out_silently() -> None:
    changes: list[int] = []
    server = px4(on_change=changes.append)
    upload(server, 4, x0=400_000_000)
    old = server.lists[MISSION]
    changes.clear()
    server.handle(count(3), 10.0)
    server.handle(item(0, x=410_000_000), 10.0)
    server.handle(item(1, x=410_000_001), 10.0)
    assert one(server.tick(10.26), "MISSION_REQUEST_INT").seq == 2  # 250 ms retry
    assert server.tick(10.3) == []
    retries = [m for t in np.arange(10.4, 15.0, 0.1) for m in server.tick(float(t))]
    assert len(of_type(retries, "MISSION_REQUEST_INT")) >= 10
    out = server.tick(15.01)
    assert of_type(out, "MISSION_ACK") == []  # PX4 sends no ack on a timeout
    assert one(out, "STATUSTEXT").text == "Operation timeout"
    assert not server.uploading and server.lists[MISSION] == old and changes == []


def test_wrong_sequence_is_ignored_and_a_refused_item_keeps_the_old_mission() -> None:
    server = px4()
    upload(server, 2)
    old = server.lists[MISSION]
    server.handle(count(3), 0.0)
    server.handle(item(0), 0.0)
    assert server.handle(item(2), 0.0) == []  # not the one asked for: ignored
    assert server.uploading
    refused = one(server.handle(item(1, command=216, frame=2), 0.0), "MISSION_ACK")
    assert refused.type == R.MAV_MISSION_UNSUPPORTED  # no DO_SPRAYER in PX4's missions
    assert server.lists[MISSION] == old and not server.uploading


def test_a_lost_final_ack_is_repeated_and_a_cancel_ends_the_upload() -> None:
    server = px4()
    upload(server, 2)
    assert one(server.handle(item(1), 1.0), "MISSION_ACK").type == R.MAV_MISSION_ACCEPTED
    assert one(server.handle(item(0), 1.0), "MISSION_ACK").type == R.MAV_MISSION_ERROR
    server.handle(count(3), 2.0)
    server.handle(ack(R.MAV_MISSION_OPERATION_CANCELLED), 2.1)
    assert not server.uploading and server.tick(3.0) == []


def test_a_second_count_repeats_the_request_then_is_refused_to_the_partner() -> None:
    server = px4()
    server.handle(count(3), 0.0)
    assert one(server.handle(count(3, sender=OTHER_GCS), 0.1), "MISSION_REQUEST").seq == 0
    server.handle(item(0), 0.2)
    refused = one(server.handle(count(2, sender=OTHER_GCS), 0.3), "MISSION_ACK")
    assert refused.type == R.MAV_MISSION_ERROR and refused.target_system == 255  # the partner
    assert one(server.handle(item(1), 0.4), "MISSION_REQUEST_INT").seq == 2  # it goes on


def test_items_come_back_as_px4_stores_them() -> None:
    server = px4()
    sent = [
        item(0, frame=6, p=(2.5, 3.0, 1.5, -90.0), z=10.057),
        item(1, command=22, frame=3, p=(15.0, 0.0, 0.0, math.nan), z=20.0),
        item(2, command=178, frame=2, p=(1.0, 8.5, -1.0, 0.0), x=0, y=0, z=0.0),
        item(3, command=21, frame=5, p=(0.0, 1.0, 0.0, 0.0), z=300.25),
    ]
    server.handle(count(4), 0.0)
    for msg in sent:
        server.handle(msg, 0.0)
    back = download(server)
    assert [m.frame for m in back] == [6, 6, 2, 5]  # frames re-derived for an INT client
    assert (back[0].param1, back[0].param2, back[0].param3) == (2.5, 3.0, 0.0)
    assert back[0].param4 == pytest.approx(270.0, abs=1e-3)  # yaw wrapped to 0..360
    assert back[0].z == float(np.float32(10.057))  # altitude kept as a float, not in cm
    assert back[1].param1 == 0.0 and math.isnan(back[1].param4)  # takeoff pitch not echoed
    assert (back[2].param1, back[2].param2, back[2].param3) == (1.0, 8.5, -1.0)  # all kept
    assert back[3].param2 == 1.0 and back[3].z == pytest.approx(300.25)
    legacy = download(server, use_int=False)
    assert [m.frame for m in legacy] == [3, 3, 2, 0]
    assert legacy[0].x == pytest.approx(45.0, abs=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "result"),
    [
        ({"frame": 10}, R.MAV_MISSION_UNSUPPORTED_FRAME),  # no terrain frame in PX4 missions
        ({"command": 178, "frame": 3}, R.MAV_MISSION_UNSUPPORTED),  # DO items in frame 2 only
        ({"command": 16, "frame": 2}, R.MAV_MISSION_UNSUPPORTED),
        ({"command": 181, "frame": 2}, R.MAV_MISSION_UNSUPPORTED),  # no DO_SET_RELAY
    ],
)
def test_px4_item_checks(kwargs: dict[str, int], result: int) -> None:
    server = px4()
    server.handle(count(2), 0.0)
    refused = one(server.handle(item(0, **kwargs), 0.0), "MISSION_ACK")  # type: ignore[arg-type]
    assert refused.type == result


def test_downloads_are_transfers_too() -> None:
    server = px4()
    upload(server, 3)
    assert server.handle(request_int(0), 0.0) == []  # no MISSION_REQUEST_LIST first: ignored
    server.handle(request_list(), 0.0)
    server.handle(request_int(0), 0.0)
    assert one(server.handle(request_int(0), 0.0), "MISSION_ITEM_INT").seq == 0  # again: fine
    out = server.handle(request_int(2), 0.0)  # skipping one ends the download
    assert one(out, "MISSION_ACK").type == R.MAV_MISSION_ERROR
    assert server.handle(request_int(1), 0.0) == []


def test_float_upload_and_fence_vertex_check() -> None:
    server = px4()
    server.handle(count(1), 0.0)
    assert one(server.handle(float_item(0, 45.25, 7.5), 0.0), "MISSION_ACK").type == 0
    assert server.lists[MISSION][0].x == 452_500_000
    server.handle(count(1, FENCE), 0.0)
    bad = item(0, command=5001, frame=3, mission_type=FENCE, p=(2.0, 0, 0, 0))
    assert one(server.handle(bad, 0.0), "MISSION_ACK").type == R.MAV_MISSION_ERROR
