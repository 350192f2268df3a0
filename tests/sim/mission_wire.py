"""Scripted MAVLink peers for the mission-protocol tests: build messages as they come off a wire."""

from __future__ import annotations

import math
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

GCS = mavlink.MAVLink(None, 255, 190)
OTHER_GCS = mavlink.MAVLink(None, 250, 1)
VEHICLE = mavlink.MAVLink(None, 1, 1)
R = mavlink


def wire(msg: Any, sender: mavlink.MAVLink = GCS) -> Any:
    """`msg` packed by `sender` and parsed back, with its source ids as a receiver sees them."""
    return mavlink.MAVLink(None).parse_char(bytearray(msg.pack(sender)))


def item(
    seq: int,
    *,
    command: int = 16,
    frame: int = 3,
    mission_type: int = 0,
    p: tuple[float, float, float, float] = (0.0, 0.0, 0.0, math.nan),
    x: int | None = None,
    y: int = 76_000_000,
    z: float = 10.0,
    current: int = 0,
    sender: mavlink.MAVLink = GCS,
) -> Any:
    """A MISSION_ITEM_INT (x defaults to a latitude that differs per seq)."""
    x = 450_000_000 + seq * 100 if x is None else x
    return wire(
        sender.mission_item_int_encode(
            1, 1, seq, frame, command, current, 1, *p, x, y, z, mission_type
        ),
        sender,
    )


def float_item(seq: int, lat: float, lon: float, z: float = 10.0, frame: int = 3) -> Any:
    """A legacy MISSION_ITEM (float32 degrees)."""
    return wire(GCS.mission_item_encode(1, 1, seq, frame, 16, 0, 1, 0, 0, 0, 0, lat, lon, z, 0))


def count(n: int, mission_type: int = 0, sender: mavlink.MAVLink = GCS) -> Any:
    return wire(sender.mission_count_encode(1, 1, n, mission_type), sender)


def request_list(mission_type: int = 0, sender: mavlink.MAVLink = GCS) -> Any:
    return wire(sender.mission_request_list_encode(1, 1, mission_type), sender)


def request_int(seq: int, mission_type: int = 0, sender: mavlink.MAVLink = GCS) -> Any:
    return wire(sender.mission_request_int_encode(1, 1, seq, mission_type), sender)


def request(seq: int, mission_type: int = 0, sender: mavlink.MAVLink = GCS) -> Any:
    return wire(sender.mission_request_encode(1, 1, seq, mission_type), sender)


def ack(result: int, mission_type: int = 0, sender: mavlink.MAVLink = GCS) -> Any:
    return wire(sender.mission_ack_encode(1, 1, result, mission_type), sender)


def clear(mission_type: int = 0) -> Any:
    return wire(GCS.mission_clear_all_encode(1, 1, mission_type))


def of_type(msgs: list[Any], kind: str) -> list[Any]:
    return [m for m in msgs if m.get_type() == kind]


def one(msgs: list[Any], kind: str) -> Any:
    found = of_type(msgs, kind)
    assert len(found) == 1, [m.get_type() for m in msgs]
    return found[0]
