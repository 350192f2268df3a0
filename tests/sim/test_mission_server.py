"""The ArduPilot-flavoured vehicle side of the mission protocol, message by message, fake time.

Each test pins one behaviour of ArduPilot's MissionItemProtocol / AP_Mission that a ground
station can observe (see sim/sitl/mission_ardupilot.py for the source functions).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from mission_wire import (
    OTHER_GCS,
    VEHICLE,
    R,
    ack,
    clear,
    count,
    float_item,
    item,
    of_type,
    one,
    request,
    request_int,
    request_list,
)

from sim.sitl.mission_server import FENCE, MISSION, RALLY, MissionServer

HOME = (45.5, 7.25, 250.004)


def upload(server: MissionServer, n: int, *, t: float = 0.0, x0: int = 450_000_000,
           mission_type: int = 0, command: int = 16) -> list[object]:  # fmt: skip
    """Upload n items answering every request at once; returns the last answer."""
    out = server.handle(count(n, mission_type), t)
    for seq in range(n):
        req = one(out, "MISSION_REQUEST")
        assert req.seq == seq
        out = server.handle(
            item(seq, x=x0 + seq, mission_type=mission_type, command=command), t
        )
    return out


def xs(server: MissionServer, mission_type: int = MISSION) -> list[int]:
    return [i.x for i in server.lists[mission_type]]


def test_upload_is_driven_with_legacy_requests_and_acknowledged() -> None:
    changes: list[int] = []
    server = MissionServer(mav=VEHICLE, on_change=changes.append)
    assert server.opaque_id() == 0
    out = upload(server, 4)
    done = one(out, "MISSION_ACK")
    assert done.type == R.MAV_MISSION_ACCEPTED
    assert (done.target_system, done.target_component) == (255, 190)
    assert one(out, "STATUSTEXT").text == "Flight plan received"
    assert of_type(out, "MISSION_REQUEST_INT") == []
    assert xs(server) == [450_000_000, 450_000_001, 450_000_002, 450_000_003]
    assert changes == [MISSION]
    first = server.opaque_id()
    upload(server, 4, x0=460_000_000)
    assert server.opaque_id() not in (0, first)


def test_re_request_after_one_second_and_cancel_after_eight_seconds_of_silence() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    assert server.tick(0.9) == []
    assert one(server.tick(1.01), "MISSION_REQUEST").seq == 0
    assert server.tick(1.5) == []
    assert one(server.tick(2.02), "MISSION_REQUEST").seq == 0
    assert one(server.handle(item(0), 3.0), "MISSION_REQUEST").seq == 1
    assert one(server.tick(4.01), "MISSION_REQUEST").seq == 1  # 1 s after the last request
    ticks = [m for t in np.arange(4.1, 11.0, 0.1) for m in server.tick(float(t))]
    assert of_type(ticks, "MISSION_ACK") == [] and server.uploading  # 8 s from the last item
    out = server.tick(11.01)
    cancelled = one(out, "MISSION_ACK")
    assert cancelled.type == R.MAV_MISSION_OPERATION_CANCELLED
    assert (cancelled.target_system, cancelled.target_component) == (255, 190)
    assert one(out, "STATUSTEXT").text == "Mission upload timeout"
    assert not server.uploading and server.tick(30.0) == []


def test_a_second_uploader_is_denied_and_the_first_upload_goes_on() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    denied = one(server.handle(count(2, sender=OTHER_GCS), 0.1), "MISSION_ACK")
    assert denied.type == R.MAV_MISSION_DENIED and denied.target_system == 250
    assert one(server.handle(item(0), 0.2), "MISSION_REQUEST").seq == 1
    other = one(server.handle(item(1, sender=OTHER_GCS), 0.3), "MISSION_ACK")
    assert other.type == R.MAV_MISSION_DENIED and server.uploading
    # the same ground station may start again
    assert one(server.handle(count(2), 0.4), "MISSION_REQUEST").seq == 0
    server.handle(item(0), 0.5)
    assert one(server.handle(item(1), 0.6), "MISSION_ACK").type == R.MAV_MISSION_ACCEPTED
    assert len(server.lists[MISSION]) == 2


def test_downloads_of_the_list_being_received_are_denied() -> None:
    server = MissionServer(mav=VEHICLE, home=lambda: HOME)
    upload(server, 2, mission_type=RALLY, command=5100)
    server.handle(count(3), 0.0)
    for msg in (request_list(), request_int(0), request(0)):
        assert one(server.handle(msg, 0.1), "MISSION_ACK").type == R.MAV_MISSION_DENIED
    assert one(server.handle(request_list(RALLY), 0.1), "MISSION_COUNT").count == 2
    assert server.uploading


def test_a_wrong_sequence_number_is_answered_but_does_not_end_the_upload() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    server.handle(item(0), 0.0)
    assert server.handle(item(0), 0.1)[0].type == R.MAV_MISSION_INVALID_SEQUENCE  # a duplicate
    assert one(server.handle(item(2), 0.2), "MISSION_ACK").type == R.MAV_MISSION_INVALID_SEQUENCE
    assert server.uploading
    assert one(server.handle(item(1), 0.3), "MISSION_REQUEST").seq == 2
    assert one(server.handle(item(2), 0.4), "MISSION_ACK").type == R.MAV_MISSION_ACCEPTED


def test_a_cut_off_upload_leaves_k_new_items_then_the_old_ones_up_to_the_new_count() -> None:
    changes: list[int] = []
    server = MissionServer(mav=VEHICLE, on_change=changes.append)
    upload(server, 6, x0=400_000_000)
    changes.clear()
    server.handle(count(5), 0.0)  # truncates to 5
    for seq in range(3):
        server.handle(item(seq, x=410_000_000 + seq), 0.1)
    assert one(server.tick(8.2), "MISSION_ACK").type == R.MAV_MISSION_OPERATION_CANCELLED
    assert xs(server) == [410_000_000, 410_000_001, 410_000_002, 400_000_003, 400_000_004]
    assert changes == [MISSION]
    server.handle(count(2), 10.0)  # a shorter one cut off after its first item
    server.handle(item(0, x=420_000_000), 10.0)
    server.tick(20.0)
    assert xs(server) == [420_000_000, 410_000_001]


def test_a_refused_item_ends_the_upload_and_keeps_what_was_written() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 4, x0=400_000_000)
    server.handle(count(4), 0.0)
    server.handle(item(0, x=410_000_000), 0.0)
    server.handle(item(1, x=410_000_001), 0.0)
    refused = one(server.handle(item(2, command=31000, p=(0, 0, 0, 0)), 0.0), "MISSION_ACK")
    assert refused.type == R.MAV_MISSION_UNSUPPORTED and not server.uploading
    assert xs(server) == [410_000_000, 410_000_001, 400_000_002, 400_000_003]
    late = one(server.handle(item(3), 0.1), "MISSION_ACK")  # nothing is being received now
    assert late.type == R.MAV_MISSION_ERROR


@pytest.mark.parametrize(
    ("kwargs", "result"),
    [
        ({"frame": 7}, R.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"command": 31000, "p": (0.0, 0.0, 0.0, 0.0)}, R.MAV_MISSION_UNSUPPORTED),
        ({"command": 31000}, R.MAV_MISSION_INVALID_PARAM4),  # params are checked first
        ({"x": 950_000_000}, R.MAV_MISSION_INVALID_PARAM5_X),
        ({"y": -1_900_000_000}, R.MAV_MISSION_INVALID_PARAM6_Y),
        ({"z": math.nan}, R.MAV_MISSION_INVALID_PARAM7),
        ({"z": 90_000.0}, R.MAV_MISSION_INVALID_PARAM7),
        ({"p": (math.nan, 0.0, 0.0, 0.0)}, R.MAV_MISSION_INVALID_PARAM1),
        ({"p": (0.0, 0.0, 0.0, math.inf)}, R.MAV_MISSION_INVALID_PARAM4),
        ({"command": 178, "p": (1.0, 5.0, 0.0, math.nan)}, R.MAV_MISSION_INVALID_PARAM4),
        ({"command": 177, "p": (0.0, 1.0, 0.0, 0.0)}, R.MAV_MISSION_ERROR),  # DO_JUMP to 0
    ],
)
def test_item_checks(kwargs: dict[str, object], result: int) -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    server.handle(item(0), 0.0)
    refused = one(server.handle(item(1, **kwargs), 0.0), "MISSION_ACK")  # type: ignore[arg-type]
    assert refused.type == result and not server.uploading


def test_items_come_back_in_ap_missions_stored_form() -> None:
    server = MissionServer(mav=VEHICLE, home=lambda: HOME)
    sent = [
        item(0, frame=0, z=99.0),
        item(1, command=22, frame=6, p=(15.0, 0.0, 0.0, math.nan), z=10.057),
        item(2, frame=5, p=(2.7, 3.0, 1.5, 90.0), z=312.349),
        item(3, frame=11, p=(0.0, 0.0, 0.0, 0.0), z=-2.4),
        item(4, command=178, frame=3, p=(1.0, 8.5, 40.0, 0.0), x=451_000_000, z=33.0),
        item(5, command=216, frame=2, p=(1.0, 7.0, 0.0, 0.0), x=0, y=0, z=0.0),
        item(6, command=183, frame=0, p=(9.7, 1900.6, 3.0, 0.0), z=4.0),
        item(7, command=19, frame=3, p=(30.9, 1.0, -5.0, 1.0)),
        item(8, command=21, frame=3, p=(0.0, 0.0, 0.0, math.nan), x=0, y=0, z=0.0),
        item(9, command=20, frame=3, p=(0.0, 0.0, 0.0, 0.0), z=30.0),
    ]
    server.handle(count(len(sent)), 0.0)
    for msg in sent:
        server.handle(msg, 0.0)
    back = [one(server.handle(request_int(seq), 1.0), "MISSION_ITEM_INT") for seq in range(10)]
    got = [(m.frame, m.command, m.param1, m.param2, m.param3, m.param4, m.x, m.y) for m in back]
    assert got[0] == (0, 16, 0, 0, 0, 0, 455_000_000, 72_500_000)  # home, not what was sent
    assert back[0].z == pytest.approx(250.0, abs=1e-4)  # home altitude in whole cm
    assert got[1][:6] == (3, 22, 15.0, 0, 0, 0)  # frame 6 -> 3, takeoff pitch kept
    assert back[1].z == pytest.approx(10.05, abs=1e-5)  # 1005.7 cm truncated to 1005
    assert got[2][:6] == (0, 16, 2.0, 0, 0, 0)  # hold as whole seconds; radius, pass, yaw dropped
    assert back[2].z == pytest.approx(312.34, abs=1e-4)
    assert got[3][0] == 10 and back[3].z == pytest.approx(-2.4, abs=1e-5)  # frame 11 -> 10
    assert got[4] == (0, 178, 1.0, 8.5, 40.0, 0, 0, 0) and back[4].z == 0  # a DO item: no position
    assert got[5] == (0, 216, 1.0, 0, 0, 0, 0, 0)
    assert got[6][:4] == (0, 183, 9.0, 1900.0)  # servo channel uint8, PWM uint16
    assert got[7][:6] == (3, 19, 30.0, 0, -1.0, 1.0)  # loiter time s, direction, xtrack
    assert got[8][:6] == (3, 21, 0, 0, 0, 1.0)
    assert got[9] == (0, 20, 0, 0, 0, 0, 0, 0)
    assert [m.autocontinue for m in back] == [1] * 10


def test_legacy_download_and_upload_use_float32_degrees() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(1), 0.0)
    out = server.handle(float_item(0, 45.1234567, 7.7654321), 0.0)
    assert one(out, "MISSION_ACK").type == 0
    texts = [m.text for m in of_type(out, "STATUSTEXT")]
    assert texts == ["got MISSION_ITEM; GCS should send MISSION_ITEM_INT", "Flight plan received"]
    stored = server.lists[MISSION][0]
    expected = int(np.float32(np.float32(45.1234567) * np.float32(1e7)))
    assert stored.x == expected and abs(stored.x - 451_234_567) <= 40
    legacy = one(server.handle(request(0), 1.0), "MISSION_ITEM")
    assert legacy.x == pytest.approx(float(np.float32(expected) * np.float32(1e-7)), abs=1e-9)
    bad = one(server.handle(float_item(0, 95.0, 7.0), 1.0), "MISSION_ACK")
    assert bad.type == R.MAV_MISSION_INVALID_PARAM5_X


def test_download_counts_home_and_refuses_beyond_the_list() -> None:
    server = MissionServer(mav=VEHICLE, home=lambda: HOME)
    assert one(server.handle(request_list(), 0.0), "MISSION_COUNT").count == 1  # just home
    assert one(server.handle(request_int(0), 0.0), "MISSION_ITEM_INT").x == 455_000_000
    upload(server, 3)
    out = server.handle(request_int(3), 0.0)
    assert one(out, "MISSION_COUNT").count == 3  # Waypoints::get_item tells the real size
    assert one(out, "MISSION_ACK").type == R.MAV_MISSION_ERROR
    assert one(server.handle(request_list(FENCE), 0.0), "MISSION_COUNT").count == 0
    assert one(server.handle(request_int(0, FENCE), 0.0), "MISSION_ACK").type == (
        R.MAV_MISSION_INVALID_SEQUENCE
    )


def test_a_ground_station_ack_does_not_stop_an_upload() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    assert server.handle(ack(R.MAV_MISSION_OPERATION_CANCELLED), 0.1) == []
    assert server.uploading and one(server.tick(1.1), "MISSION_REQUEST").seq == 0


def test_no_space_count_zero_and_clear() -> None:
    server = MissionServer(mav=VEHICLE, capacity=10)
    assert one(server.handle(count(11), 0.0), "MISSION_ACK").type == R.MAV_MISSION_NO_SPACE
    upload(server, 3)
    assert one(server.handle(count(0), 0.0), "MISSION_ACK").type == 0
    assert server.lists[MISSION] == ()
    upload(server, 3)
    upload(server, 2, mission_type=RALLY, command=5100)
    server.handle(count(2), 1.0)  # truncates the mission to 2 at once
    assert one(server.handle(clear(), 1.0), "MISSION_ACK").type == R.MAV_MISSION_ERROR  # receiving
    assert one(server.handle(clear(RALLY), 1.0), "MISSION_ACK").type == 0
    assert len(server.lists[MISSION]) == 2 and server.lists[RALLY] == ()
    server.tick(10.0)
    assert one(server.handle(clear(255), 10.0), "MISSION_ACK").type == 0
    assert all(server.lists[t] == () for t in (MISSION, FENCE, RALLY))
    assert one(server.handle(count(1, 7), 0.0), "MISSION_ACK").type == R.MAV_MISSION_UNSUPPORTED


def test_fence_is_staged_checked_and_echoed_in_frame_0() -> None:
    server = MissionServer(mav=VEHICLE)
    poly = [item(s, command=5001, frame=6, mission_type=FENCE, p=(4.0, 0, 0, 0)) for s in range(4)]
    circle = item(4, command=5004, frame=3, mission_type=FENCE, p=(25.5, 0, 0, 0), z=40.0)
    server.handle(count(5, FENCE), 0.0)
    for msg in [*poly, circle]:
        out = server.handle(msg, 0.0)
    assert one(out, "MISSION_ACK").type == 0
    back = [one(server.handle(request_int(s, FENCE), 0.0), "MISSION_ITEM_INT") for s in range(5)]
    assert [(m.frame, m.command, m.param1, m.z) for m in back[3:]] == [
        (0, 5001, 4.0, 0.0), (0, 5004, 25.5, 0.0)
    ]  # fmt: skip
    before = server.lists[FENCE]
    server.handle(count(3, FENCE), 1.0)  # cut off: the stored fence is not touched
    server.handle(poly[0], 1.0)
    server.tick(10.0)
    assert server.lists[FENCE] == before
    server.handle(count(3, FENCE), 11.0)  # a polygon of 4 with only 3 vertices
    for msg in poly[:3]:
        out = server.handle(msg, 11.0)
    assert one(out, "MISSION_ACK").type == R.MAV_MISSION_ERROR and server.lists[FENCE] == before


def test_rally_points_keep_whole_metres_in_frame_3() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(2, RALLY), 0.0)
    server.handle(item(0, command=5100, frame=6, mission_type=RALLY, z=52.7), 0.0)
    amsl = item(1, command=5100, frame=0, mission_type=RALLY)
    wrong = one(server.handle(amsl, 0.0), "MISSION_ACK")
    assert wrong.type == R.MAV_MISSION_UNSUPPORTED_FRAME
    back = one(server.handle(request_int(0, RALLY), 0.0), "MISSION_ITEM_INT")
    assert (back.frame, back.command, back.z, back.x) == (3, 5100, 52.0, 450_000_000)


def test_mission_and_fence_uploads_run_side_by_side_and_guided_items_are_not_stored() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(2), 0.0)
    assert one(server.handle(count(3, FENCE), 0.0), "MISSION_REQUEST").mission_type == FENCE
    assert server.handle(item(0, current=2), 0.0) == []  # a guided goto: not a mission item
    assert one(server.handle(item(0), 0.1), "MISSION_REQUEST").seq == 1
    assert {m.mission_type for m in server.tick(1.2)} == {MISSION, FENCE}



def test_timing_can_be_scaled_for_loopback_tests() -> None:
    server = MissionServer(mav=VEHICLE, item_timeout_s=0.04, upload_timeout_s=0.5)
    server.handle(count(2), 0.0)
    assert one(server.tick(0.05), "MISSION_REQUEST").seq == 0
    assert one(server.tick(0.51), "MISSION_ACK").type == R.MAV_MISSION_OPERATION_CANCELLED
    with pytest.raises(ValueError, match="flavour"):
        MissionServer(mav=VEHICLE, flavour="inav")  # type: ignore[arg-type]
