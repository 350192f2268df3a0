"""What a firmware keeps of a received mission item, in the terms both sides share.

A ground station only sees a vehicle's mission through what the vehicle echoes on download, and
real autopilots do not echo the bytes they were sent. `WireItem` is a received MISSION_ITEM(_INT)
as it came off the wire; `StoredItem` is what the vehicle keeps, in the MAVLink fields it sends
back. The per-firmware conversions are sim.sitl.mission_storage_ardupilot (AP_Mission) and
sim.sitl.mission_storage_px4 (mavlink_mission.cpp); this module holds the shared types and the C
conversions both use.

C conversions from float to the small integer types follow what the ARM targets do: truncate
toward zero with saturation to 32 bits (VCVT), then keep the low bits; NaN becomes 0.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "FENCE",
    "MISSION",
    "RALLY",
    "ItemRejected",
    "StoredItem",
    "WireItem",
    "c_int",
    "check_lat_e7",
    "check_lng_e7",
    "f32",
    "f32_mul",
    "i8",
    "i16",
    "stored_item",
    "u8",
    "u16",
]

MISSION, FENCE, RALLY = 0, 1, 2  # MAV_MISSION_TYPE


class ItemRejected(ValueError):
    """The firmware refused the item; `result` is the MAV_MISSION_RESULT it answers."""

    def __init__(self, result: int, why: str) -> None:
        super().__init__(why)
        self.result = result


@dataclass(frozen=True, slots=True, kw_only=True)
class WireItem:
    """A received MISSION_ITEM / MISSION_ITEM_INT as it came off the wire.

    `x`/`y` are the raw fields: int32 degrees * 1e7 for MISSION_ITEM_INT (`is_int`), float32
    degrees for the legacy MISSION_ITEM.
    """

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: bool
    param1: float
    param2: float
    param3: float
    param4: float
    x: float
    y: float
    z: float
    mission_type: int
    is_int: bool

    @classmethod
    def from_message(cls, msg: Any) -> WireItem:
        is_int = msg.get_type() == "MISSION_ITEM_INT"
        return cls(
            seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
            current=int(msg.current), autocontinue=bool(msg.autocontinue),
            param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
            param4=float(msg.param4),
            x=int(msg.x) if is_int else float(msg.x), y=int(msg.y) if is_int else float(msg.y),
            z=float(msg.z), mission_type=int(getattr(msg, "mission_type", 0)), is_int=is_int,
        )  # fmt: skip


@dataclass(frozen=True, slots=True, kw_only=True)
class StoredItem:
    """One item as the vehicle keeps it, in the MAVLink fields it echoes on download.

    x/y are latitude/longitude * 1e7; `frame` is the frame the firmware reports (ArduPilot: 0, 3
    or 10; PX4: the received frame, re-derived on download by `px4_echo`); parameters the
    firmware does not keep are 0.
    """

    seq: int
    frame: int
    command: int
    autocontinue: bool
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def wire_bytes(self) -> bytes:
        return struct.pack(
            "<HBH?4fiif", self.seq, self.frame, self.command, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
        )  # fmt: skip


def stored_item(
    seq: int, frame: int, command: int, p: tuple[float, float, float, float],
    x: int, y: int, z: float, autocontinue: bool = True,
) -> StoredItem:
    return StoredItem(
        seq=seq, frame=frame, command=command, autocontinue=autocontinue,
        param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z,
    )  # fmt: skip


# -- C conversions ---------------------------------------------------------------------------
def f32(v: float) -> float:
    """The float32 nearest to `v` (what a C float field holds)."""
    return float(np.float32(v))


def c_int(v: float) -> int:
    """float -> int32 as ARM's VCVT does it: truncate, saturate, NaN -> 0."""
    if math.isnan(v):
        return 0
    if math.isinf(v):
        return 2**31 - 1 if v > 0 else -(2**31)
    return max(-(2**31), min(2**31 - 1, math.trunc(v)))


def _c_uint(v: float) -> int:
    """float -> uint32 (VCVT.U32): negative and NaN -> 0."""
    if math.isnan(v) or v <= 0.0:
        return 0
    return min(2**32 - 1, math.trunc(v)) if math.isfinite(v) else 2**32 - 1


def u8(v: float) -> int:
    return _c_uint(v) & 0xFF


def u16(v: float) -> int:
    return _c_uint(v) & 0xFFFF


def i8(v: float) -> int:
    b = c_int(v) & 0xFF
    return b - 0x100 if b & 0x80 else b


def i16(v: float) -> int:
    b = c_int(v) & 0xFFFF
    return b - 0x10000 if b & 0x8000 else b


def f32_mul(a: float, b: float) -> float:
    return float(np.float32(a) * np.float32(b))


def check_lat_e7(x: float) -> bool:
    return -900_000_000 <= x <= 900_000_000


def check_lng_e7(y: float) -> bool:
    return -1_800_000_000 <= y <= 1_800_000_000
