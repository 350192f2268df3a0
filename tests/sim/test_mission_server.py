"""The vehicle side of the mission protocol, driven message by message with fake time."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.mission_server import FENCE, MISSION, RALLY, MissionServer

GCS = mavlink.MAVLink(None, 255, 190)
VEHICLE = mavlink.MAVLink(None, 1, 1)
R = mavlink


def wire(msg: object, sender: mavlink.MAVLink = GCS) -> object:
    parser = mavlink.MAVLink(None)
    return parser.parse_char(bytearray(msg.pack(sender)))  # type: ignore[attr-defined]


def item(
    seq: int, *, command: int = 16, frame: int = 3, mission_type: int = 0, **kw: float
) -> object:
    fields = {"p1": 0.0, "x": 450000000 + seq * 100, "y": 76000000, "z": 10.0} | kw
    return wire(
        GCS.mission_item_int_encode(
            1, 1, seq, frame, command, 0, 1, fields["p1"], 0.0, 0.0, math.nan,
            int(fields["x"]), int(fields["y"]), fields["z"], mission_type,
        )
    )  # fmt: skip


def count(n: int, mission_type: int = 0) -> object:
    return wire(GCS.mission_count_encode(1, 1, n, mission_type))


def only(msgs: list[object]) -> object:
    assert len(msgs) == 1, msgs
    return msgs[0]


def upload(server: MissionServer, n: int, mission_type: int = 0, command: int = 16) -> object:
    req = only(server.handle(count(n, mission_type), 0.0))
    for seq in range(n):
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == seq
        req = only(server.handle(item(seq, command=command, mission_type=mission_type), 0.0))
    return req


def test_upload_download_and_opaque_id() -> None:
    changes: list[int] = []
    server = MissionServer(mav=VEHICLE, on_change=changes.append)
    assert server.opaque_id() == 0
    ack = upload(server, 4)
    assert ack.get_type() == "MISSION_ACK" and ack.type == R.MAV_MISSION_ACCEPTED
    assert ack.target_system == 255 and ack.target_component == 190
    assert len(server.lists[MISSION]) == 4 and changes == [MISSION]
    first_id = server.opaque_id()
    assert first_id != 0
    (cnt,) = server.handle(wire(GCS.mission_request_list_encode(1, 1, 0)), 0.0)
    assert cnt.get_type() == "MISSION_COUNT" and cnt.count == 4
    (it,) = server.handle(wire(GCS.mission_request_int_encode(1, 1, 2, 0)), 0.0)
    assert it.get_type() == "MISSION_ITEM_INT" and it.seq == 2 and it.x == 450000200
    (legacy,) = server.handle(wire(GCS.mission_request_encode(1, 1, 3, 0)), 0.0)
    assert legacy.get_type() == "MISSION_ITEM" and math.isclose(legacy.x, 45.00003, abs_tol=1e-6)
    upload(server, 5)
    assert server.opaque_id() != first_id


def test_home_at_seq_0_is_the_current_home() -> None:
    server = MissionServer(mav=VEHICLE, home=lambda: (45.5, 7.25, 250.0))
    upload(server, 3)
    (it,) = server.handle(wire(GCS.mission_request_int_encode(1, 1, 0, 0)), 0.0)
    assert (it.x, it.y, it.frame) == (455000000, 72500000, 0)
    assert it.z == pytest.approx(250.0)


def test_re_requests_lost_items_then_gives_up() -> None:
    server = MissionServer(mav=VEHICLE, retries=3)
    server.handle(count(2), 0.0)
    assert server.tick(0.2) == []
    for k in range(3):
        (req,) = server.tick(0.25 * (k + 1) + 0.01)
        assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    (ack,) = server.tick(2.0)
    assert ack.type == R.MAV_MISSION_OPERATION_CANCELLED
    assert not server.uploading and server.lists[MISSION] == ()


def test_duplicates_are_ignored_and_out_of_sequence_is_an_error() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    server.handle(item(0), 0.0)
    assert server.handle(item(0), 0.0) == []  # duplicate
    assert server.handle(count(3), 0.0) == []  # a repeated count of the same transfer
    (ack,) = server.handle(item(2), 0.0)
    assert ack.type == R.MAV_MISSION_INVALID_SEQUENCE
    assert not server.uploading


def test_failed_upload_keeps_the_previous_mission() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 3)
    before = server.lists[MISSION]
    server.handle(count(2), 0.0)
    server.handle(item(0), 0.0)
    (ack,) = server.handle(item(1, command=31000), 0.0)
    assert ack.type == R.MAV_MISSION_UNSUPPORTED
    assert server.lists[MISSION] == before


@pytest.mark.parametrize(
    ("kwargs", "result"),
    [
        ({"frame": 7}, R.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"command": 84}, R.MAV_MISSION_UNSUPPORTED),
        ({"x": 950000000}, R.MAV_MISSION_INVALID_PARAM5_X),
        ({"y": -1900000000}, R.MAV_MISSION_INVALID_PARAM6_Y),
        ({"z": math.nan}, R.MAV_MISSION_INVALID_PARAM7),
        ({"p1": -3.0}, R.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_item_errors(kwargs: dict[str, float], result: int) -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    server.handle(item(0), 0.0)
    (ack,) = server.handle(item(1, **kwargs), 0.0)  # type: ignore[arg-type]
    assert ack.get_type() == "MISSION_ACK" and ack.type == result


def test_no_space() -> None:
    server = MissionServer(mav=VEHICLE, capacity=10)
    (ack,) = server.handle(count(11), 0.0)
    assert ack.type == R.MAV_MISSION_NO_SPACE


def test_fence_rally_and_clear() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 3)
    assert upload(server, 4, FENCE, command=5003).type == 0
    assert upload(server, 2, RALLY, command=5100).type == 0
    assert [len(server.lists[t]) for t in (MISSION, FENCE, RALLY)] == [3, 4, 2]
    (bad,) = server.handle(count(2, FENCE), 0.0)
    (ack,) = server.handle(item(0, command=16, mission_type=FENCE), 0.0)
    assert ack.type == R.MAV_MISSION_UNSUPPORTED
    (ack,) = server.handle(wire(GCS.mission_clear_all_encode(1, 1, FENCE)), 0.0)
    assert ack.type == 0 and ack.mission_type == FENCE
    assert [len(server.lists[t]) for t in (MISSION, FENCE, RALLY)] == [3, 0, 2]
    server.handle(wire(GCS.mission_clear_all_encode(1, 1, 255)), 0.0)
    assert all(len(server.lists[t]) == 0 for t in (MISSION, FENCE, RALLY))
    (ack,) = server.handle(count(1, 7), 0.0)
    assert ack.type == R.MAV_MISSION_UNSUPPORTED


def test_download_requests_beyond_count_are_refused() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 2)
    (ack,) = server.handle(wire(GCS.mission_request_int_encode(1, 1, 2, 0)), 0.0)
    assert ack.get_type() == "MISSION_ACK" and ack.type == R.MAV_MISSION_INVALID_SEQUENCE


def test_lost_final_ack_is_resent_on_a_repeated_last_item() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 2)
    (ack,) = server.handle(item(1), 1.0)
    assert ack.get_type() == "MISSION_ACK" and ack.type == 0
    assert server.handle(item(1), 30.0) == []  # long after: no longer a retry


def test_ground_station_cancel_ends_the_upload() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(3), 0.0)
    server.handle(wire(GCS.mission_ack_encode(1, 1, R.MAV_MISSION_OPERATION_CANCELLED, 0)), 0.0)
    assert not server.uploading and server.tick(5.0) == []


def test_count_zero_clears() -> None:
    server = MissionServer(mav=VEHICLE)
    upload(server, 2)
    (ack,) = server.handle(count(0), 0.0)
    assert ack.type == 0 and server.lists[MISSION] == ()


def test_legacy_mission_item_upload() -> None:
    server = MissionServer(mav=VEHICLE)
    server.handle(count(1), 0.0)
    msg = wire(GCS.mission_item_encode(1, 1, 0, 3, 16, 0, 1, 0, 0, 0, 0, 45.1, 7.2, 12.0, 0))
    (ack,) = server.handle(msg, 0.0)
    assert ack.type == 0
    assert abs(server.lists[MISSION][0].x - 451000000) <= 40  # float32 degrees: ~0.4 m


def test_empty_mission_list_still_serves_home() -> None:
    server = MissionServer(mav=VEHICLE, home=lambda: (45.0, 7.0, 100.0))
    (cnt,) = server.handle(wire(GCS.mission_request_list_encode(1, 1, 0)), 0.0)
    assert cnt.count == 1
    (it,) = server.handle(wire(GCS.mission_request_int_encode(1, 1, 0, 0)), 0.0)
    assert it.get_type() == "MISSION_ITEM_INT" and it.x == 450000000
    (fence,) = server.handle(wire(GCS.mission_request_list_encode(1, 1, FENCE)), 0.0)
    assert fence.count == 0
