"""How PX4 stores a received mission item and what it echoes (mavlink_mission.cpp).

After `parse_mavlink_mission_item` / `format_mavlink_mission_item`: positions in frames 0/3
(5/6 when talking INT), lat/lon as doubles, altitude as float (exact), a few named fields per
command; items in frame 2 keep all seven parameters as floats; frames are re-derived on download
(5/6 in INT mode, 0/3 otherwise).
"""

from __future__ import annotations

import math
from dataclasses import replace

from sim.sitl.mission_storage import ItemRejected, StoredItem, WireItem, f32, stored_item, u16

__all__ = ["PX4_MISSION_FRAME_COMMANDS", "PX4_POSITION_COMMANDS", "px4_echo", "px4_store"]

# MAV_MISSION_RESULT values
UNSUPPORTED_FRAME, UNSUPPORTED = 2, 3
INVALID_PARAM1 = 6
_P = tuple[float, float, float, float]

#: Commands PX4 takes with a position (frame 0/3, or 5/6 from an INT client).
PX4_POSITION_COMMANDS = frozenset({16, 17, 19, 21, 22, 31, 84, 85, 195, 201, 4501, 5000,
                                   5001, 5002, 5003, 5004, 5100})  # fmt: skip
#: Commands PX4 takes in MAV_FRAME_MISSION (all seven parameters kept as floats).
PX4_MISSION_FRAME_COMMANDS = frozenset({
    20, 93, 112, 114, 177, 178, 179, 183, 189, 196, 197, 200, 201, 203, 204, 205, 206, 214,
    260, 530, 531, 532, 1000, 1001, 2000, 2001, 2003, 2500, 2501, 3000,
})  # fmt: skip


def _wrap_360(deg: float) -> float:
    """degrees(wrap_2pi(radians(p4))) in float32, NaN kept."""
    if not math.isfinite(deg):
        return f32(deg)
    rad = f32(math.radians(f32(deg)))
    two_pi = 2.0 * math.pi
    wrapped = rad - two_pi * math.floor(rad / two_pi)
    return f32(math.degrees(f32(wrapped)))


def px4_store(w: WireItem, mission_type: int, *, int_mode: bool) -> StoredItem:
    """What PX4 keeps for a received item (parse_mavlink_mission_item + the fence/rally store)."""
    del mission_type  # the same parser for all three lists
    positioned_frames = {0, 3} | ({5, 6} if int_mode else set())
    p: _P = (f32(w.param1), f32(w.param2), f32(w.param3), f32(w.param4))
    if w.frame in positioned_frames:
        if w.command not in PX4_POSITION_COMMANDS:
            raise ItemRejected(UNSUPPORTED, f"command {w.command} is not supported")
        if w.command in (201, 195) and int(p[0]) not in (0, 3):  # DO_SET_ROI: location or none
            raise ItemRejected(INVALID_PARAM1, "ROI mode not supported")
        if w.is_int:
            lat_e7, lon_e7 = int(w.x), int(w.y)
        else:
            lat_e7, lon_e7 = round(f32(w.x) * 1e7), round(f32(w.y) * 1e7)
        kept = _px4_positioned_params(w.command, p)
        z = f32(w.z)
        return stored_item(w.seq, w.frame, w.command, kept, lat_e7, lon_e7, z, w.autocontinue)
    if w.frame == 2:
        if w.command not in PX4_MISSION_FRAME_COMMANDS:
            raise ItemRejected(UNSUPPORTED, f"command {w.command} is not supported")
        if w.command == 201 and int(p[0]) not in (0, 1, 2):
            raise ItemRejected(INVALID_PARAM1, "ROI mode not supported")
        kept = p
        if w.command == 177:  # DO_JUMP: index and repeat count as uint16
            kept = (float(u16(p[0])), float(u16(p[1])), p[2], p[3])
        # params[4]/[5] are float32: an int32 x/y comes back rounded to float32 precision
        x, y = round(f32(w.x)), round(f32(w.y))
        return stored_item(w.seq, 2, w.command, kept, x, y, f32(w.z), w.autocontinue)
    raise ItemRejected(UNSUPPORTED_FRAME, f"frame {w.frame} is not supported")


def _px4_positioned_params(command: int, p: _P) -> _P:
    """format_mavlink_mission_item: the named fields each positioned command keeps."""
    if command == 16:
        return p[0], p[1], 0.0, _wrap_360(p[3])
    if command == 17:
        return 0.0, 0.0, p[2], _wrap_360(p[3])
    if command == 19:
        return p[0], 1.0 if p[1] > 0 else 0.0, p[2], 1.0 if p[3] > 0 else 0.0
    if command == 21:
        return 0.0, p[1], 0.0, _wrap_360(p[3])
    if command in (22, 84, 85):
        return 0.0, 0.0, 0.0, _wrap_360(p[3])
    if command == 31:
        return 1.0 if p[0] > 0 else 0.0, p[1], 0.0, 1.0 if p[3] > 0 else 0.0
    if command in (5001, 5002):
        return float(u16(p[0] + 0.5)), 0.0, 0.0, 0.0
    if command in (5003, 5004):
        return p[0], 0.0, 0.0, 0.0
    return 0.0, 0.0, 0.0, 0.0


def px4_echo(item: StoredItem, *, int_mode: bool) -> StoredItem:
    """The frame PX4 sends back: 5/6 to an INT client, 0/3 otherwise; frame 2 stays 2."""
    if item.frame == 2:
        return item
    relative = item.frame in (3, 6)
    frame = (6 if relative else 5) if int_mode else (3 if relative else 0)
    return replace(item, frame=frame)
