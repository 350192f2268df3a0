"""How ArduPilot stores a received mission, fence or rally item and what it echoes.

After libraries/AP_Mission/AP_Mission.cpp (`mavlink_int_to_mission_cmd`,
`mission_cmd_to_mavlink_int`, `sanity_check_params`, `convert_MISSION_ITEM_to_MISSION_ITEM_INT`,
`convert_MISSION_ITEM_INT_to_MISSION_ITEM`, `read_cmd_from_storage`; AP_Mission.h for the C
types) and libraries/GCS_MAVLink/MissionItemProtocol_Fence.cpp / _Rally.cpp:

- a location is lat/lon int32 1e7 plus an altitude in int32 centimetres (`z * 100.0f`, truncated)
  and two flags (relative, terrain); it comes back in frame 0, 3 or 10 (the INT frames 5, 6, 11
  are accepted and normalised) with z = alt_cm * 0.01f;
- each command keeps only some parameters, in small C types (the hold time of a copter
  NAV_WAYPOINT is a uint16 of seconds; its acceptance radius, pass radius and yaw are dropped);
  everything else comes back 0;
- commands without a location come back in frame 0 with x = y = z = 0 whatever was sent;
- fence items come back in frame 0 with z = 0 and param1 (vertex count as uint8, or radius);
  rally points in frame 3 with z truncated to whole metres (int16).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim.sitl.mission_storage import (
    FENCE,
    RALLY,
    ItemRejected,
    StoredItem,
    WireItem,
    c_int,
    check_lat_e7,
    check_lng_e7,
    f32,
    f32_mul,
    i8,
    i16,
    stored_item,
    u8,
    u16,
)

__all__ = [
    "ARDUPILOT_COMMANDS",
    "ardupilot_fence_valid",
    "ardupilot_float_item",
    "ardupilot_home",
    "ardupilot_store",
    "ardupilot_to_int",
]

# MAV_MISSION_RESULT values
UNSUPPORTED_FRAME, UNSUPPORTED, INVALID = 2, 3, 5
INVALID_PARAM = {1: 6, 2: 7, 3: 8, 4: 9}
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 10, 11, 12
_LOCATION_ALT_MAX_M = 83000.0  # AP_Common Location: 24-bit altitude in cm

# Each entry: (stored with a location, params -> kept params). The kept params are what
# mission_cmd_to_mavlink_int sends back (Copter build).
_P = tuple[float, float, float, float]


def _keep(*kinds: Callable[[float], float] | None) -> Callable[[_P], _P]:
    """Keep param i through `kinds[i]` (a C type), drop it (0) where the kind is None."""

    def convert(p: _P) -> _P:
        out = [float(k(v)) if k is not None else 0.0 for k, v in zip(kinds, p, strict=False)]
        out += [0.0] * (4 - len(out))
        return out[0], out[1], out[2], out[3]

    return convert


def _loiter_unlim(p: _P) -> _P:
    radius = u16(abs(p[2]))
    return 0.0, 0.0, -float(radius) if p[2] < 0 else float(radius), 0.0


def _loiter_turns(p: _P) -> _P:
    """Turns in the low byte of p1, radius in the high byte (stored /10 above 255 m)."""
    turns = u16(min(255.0, p[0])) & 0xFF
    radius = abs(p[2])
    big = radius > 255.0
    stored = min(255, u8(radius * 0.1)) if big else u8(radius)
    echo = float(stored * 10 if big else stored)
    return float(turns), 0.0, -echo if p[2] < 0 else echo, 1.0 if p[3] > 0 else 0.0


def _loiter_time(p: _P) -> _P:
    return float(u16(p[0])), 0.0, -1.0 if p[2] < 0 else 1.0, 1.0 if p[3] > 0 else 0.0


def _nav_land(p: _P) -> _P:
    ccw = not math.isnan(p[3]) and p[3] < 0
    return float(u16(p[0])), 0.0, 0.0, -1.0 if ccw else 1.0


def _loiter_to_alt(p: _P) -> _P:
    radius = float(u16(abs(p[1])))
    return 0.0, -radius if p[1] < 0 else radius, 0.0, 1.0 if p[3] > 0 else 0.0


def _payload_place(p: _P) -> _P:
    return f32(u16(f32_mul(p[0], 100.0)) / 100.0), 0.0, 0.0, 0.0


ARDUPILOT_COMMANDS: dict[int, tuple[bool, Callable[[_P], _P]]] = {
    16: (True, _keep(u16)),  # NAV_WAYPOINT: hold s (Copter; Plane packs radii instead)
    17: (True, _loiter_unlim),  # NAV_LOITER_UNLIM: radius with direction
    18: (True, _loiter_turns),  # NAV_LOITER_TURNS
    19: (True, _loiter_time),  # NAV_LOITER_TIME: time s, direction, xtrack
    20: (False, _keep()),  # NAV_RETURN_TO_LAUNCH
    21: (True, _nav_land),  # NAV_LAND: abort alt, yaw direction
    22: (True, _keep(u16)),  # NAV_TAKEOFF: min pitch (Plane)
    30: (True, _keep(u16)),  # NAV_CONTINUE_AND_CHANGE_ALT
    31: (True, _loiter_to_alt),  # NAV_LOITER_TO_ALT
    82: (True, _keep(u16)),  # NAV_SPLINE_WAYPOINT: hold s
    92: (True, _keep(u16)),  # NAV_GUIDED_ENABLE
    93: (False, _keep(f32, i8, i8, i8)),  # NAV_DELAY
    94: (True, _payload_place),  # NAV_PAYLOAD_PLACE: max descent, stored in cm
    112: (False, _keep(f32)),  # CONDITION_DELAY
    114: (False, _keep(f32)),  # CONDITION_DISTANCE
    115: (False, _keep(f32, f32, i8, u8)),  # CONDITION_YAW
    177: (False, _keep(u16, i16)),  # DO_JUMP: target, repeat
    178: (False, _keep(u8, f32, f32)),  # DO_CHANGE_SPEED: type, m/s, throttle
    179: (True, _keep(u16)),  # DO_SET_HOME
    181: (False, _keep(u8, u8)),  # DO_SET_RELAY
    182: (False, _keep(u8, i16, f32)),  # DO_REPEAT_RELAY
    183: (False, _keep(u8, u16)),  # DO_SET_SERVO: channel, PWM
    184: (False, _keep(u8, u16, i16, f32)),  # DO_REPEAT_SERVO
    189: (True, _keep()),  # DO_LAND_START
    191: (True, _keep()),  # DO_GO_AROUND
    201: (True, _keep(u16)),  # DO_SET_ROI
    205: (False, _keep(f32, f32, f32)),  # DO_MOUNT_CONTROL
    206: (False, _keep(f32, None, u8)),  # DO_SET_CAM_TRIGG_DIST
    207: (False, _keep(u16)),  # DO_FENCE_ENABLE
    208: (False, _keep(u16)),  # DO_PARACHUTE
    211: (False, _keep(u8, u8)),  # DO_GRIPPER
    215: (False, _keep(u16)),  # DO_SET_RESUME_REPEAT_DIST
    216: (False, _keep(u16)),  # DO_SPRAYER: on/off
    218: (False, _keep(u16, u8)),  # DO_AUX_FUNCTION
    222: (False, _keep(u16, f32, f32, f32)),  # DO_GUIDED_LIMITS
}
# sanity_check_params: param4 may be NaN for these; any other NaN (and any inf) is refused.
_NAN_P4_OK = frozenset({16, 21, 22, 84})
_NAN_P3_P4_OK = frozenset({85})
# frame -> (relative_alt, terrain_alt) of the stored Location
_AP_LOCATION_FLAGS = {
    0: (False, False), 2: (False, False), 5: (False, False),
    3: (True, False), 6: (True, False), 10: (True, True), 11: (True, True),
}  # fmt: skip
_AP_FENCE_COMMANDS = frozenset({5000, 5001, 5002, 5003, 5004})
_AP_FENCE_FRAMES = frozenset({0, 3, 5, 6, 10, 11})


def ardupilot_to_int(w: WireItem) -> WireItem:
    """convert_MISSION_ITEM_to_MISSION_ITEM_INT: legacy float degrees to int32 1e7.

    Float lat/lon outside +-90 / +-180 are refused here (the upload goes on; the item is not
    taken). The product is computed in float32, as the firmware does: ~0.4 m of rounding.
    """
    if w.is_int:
        return w
    if not (abs(w.x) <= 90.0):
        raise ItemRejected(INVALID_PARAM5_X, f"latitude {w.x} out of range")
    if not (abs(w.y) <= 180.0):
        raise ItemRejected(INVALID_PARAM6_Y, f"longitude {w.y} out of range")
    x, y = c_int(f32_mul(w.x, 1e7)), c_int(f32_mul(w.y, 1e7))
    return WireItem(
        seq=w.seq, frame=w.frame, command=w.command, current=w.current,
        autocontinue=w.autocontinue, param1=w.param1, param2=w.param2, param3=w.param3,
        param4=w.param4, x=x, y=y, z=w.z, mission_type=w.mission_type, is_int=True,
    )  # fmt: skip


def ardupilot_store(w: WireItem, mission_type: int) -> StoredItem:
    """What ArduPilot keeps (and echoes) for a received MISSION_ITEM_INT of `mission_type`."""
    if mission_type == FENCE:
        return _ardupilot_fence(w)
    if mission_type == RALLY:
        return _ardupilot_rally(w)
    p: _P = (w.param1, w.param2, w.param3, w.param4)
    if w.command in _NAN_P4_OK:
        nan_ok = {4}
    elif w.command in _NAN_P3_P4_OK:
        nan_ok = {3, 4}
    else:
        nan_ok = set()
    for i, v in enumerate(p, start=1):
        if math.isinf(v) or (math.isnan(v) and i not in nan_ok):
            raise ItemRejected(INVALID_PARAM[i], f"param{i} is {v}")
    if w.command in (0, 1):
        raise ItemRejected(INVALID, f"command {w.command} is reserved")
    entry = ARDUPILOT_COMMANDS.get(w.command)
    if entry is None:
        raise ItemRejected(UNSUPPORTED, f"command {w.command} is not supported")
    located, convert = entry
    kept = convert(p)
    if not located:
        return stored_item(w.seq, 0, w.command, kept, 0, 0, 0.0)
    if not check_lat_e7(w.x):
        raise ItemRejected(INVALID_PARAM5_X, f"latitude {w.x} out of range")
    if not check_lng_e7(w.y):
        raise ItemRejected(INVALID_PARAM6_Y, f"longitude {w.y} out of range")
    if math.isnan(w.z) or abs(w.z) >= _LOCATION_ALT_MAX_M:
        raise ItemRejected(INVALID_PARAM7, f"altitude {w.z} out of range")
    flags = _AP_LOCATION_FLAGS.get(w.frame)
    if flags is None:
        raise ItemRejected(UNSUPPORTED_FRAME, f"frame {w.frame} is not supported")
    relative, terrain = flags
    alt_cm = c_int(f32_mul(w.z, 100.0))
    frame = 10 if terrain else (3 if relative else 0)
    return stored_item(w.seq, frame, w.command, kept, int(w.x), int(w.y), f32_mul(alt_cm, 0.01))


def ardupilot_home(seq: int, lat_deg: float, lon_deg: float, alt_m: float) -> StoredItem:
    """Index 0 as read_cmd_from_storage serves it: the vehicle's home, NAV_WAYPOINT, frame 0."""
    alt_cm = round(alt_m * 100.0)
    return StoredItem(
        seq=seq, frame=0, command=16, autocontinue=True, param1=0.0, param2=0.0, param3=0.0,
        param4=0.0, x=round(lat_deg * 1e7), y=round(lon_deg * 1e7), z=f32_mul(alt_cm, 0.01),
    )  # fmt: skip


def ardupilot_float_item(item: StoredItem) -> tuple[float, float]:
    """convert_MISSION_ITEM_INT_to_MISSION_ITEM: (x, y) in float32 degrees (x * 1.0e-7f)."""
    return f32_mul(float(np.float32(item.x)), 1e-7), f32_mul(float(np.float32(item.y)), 1e-7)


def _ardupilot_fence(w: WireItem) -> StoredItem:
    """MissionItemProtocol_Fence convert_MISSION_ITEM_INT_to_AC_PolyFenceItem / get_item."""
    if w.frame not in _AP_FENCE_FRAMES:
        raise ItemRejected(UNSUPPORTED_FRAME, f"fence frame {w.frame} is not supported")
    if not math.isfinite(w.param1):
        raise ItemRejected(INVALID_PARAM[1], "fence param1 is not finite")
    if w.command in (5001, 5002):
        if not 0.0 <= w.param1 <= 255.0:
            raise ItemRejected(INVALID_PARAM[1], f"vertex count {w.param1} out of range")
        p1 = float(u8(w.param1))
    elif w.command in (5003, 5004):
        p1 = f32(w.param1)
    elif w.command == 5000:
        p1 = 0.0
    else:
        raise ItemRejected(UNSUPPORTED, f"fence command {w.command} is not supported")
    # get_item_as_mission_item builds the reply from zero: frame 0, z 0, autocontinue 0
    return stored_item(w.seq, 0, w.command, (p1, 0.0, 0.0, 0.0), int(w.x), int(w.y), 0.0, False)


def _ardupilot_rally(w: WireItem) -> StoredItem:
    """MissionItemProtocol_Rally convert_MISSION_ITEM_INT_to_RallyLocation / get_item."""
    if w.command != 5100:
        raise ItemRejected(UNSUPPORTED, f"rally command {w.command} is not supported")
    if w.frame not in (3, 6):
        raise ItemRejected(UNSUPPORTED_FRAME, f"rally frame {w.frame} is not supported")
    if not check_lat_e7(w.x):
        raise ItemRejected(INVALID_PARAM5_X, f"latitude {w.x} out of range")
    if not check_lng_e7(w.y):
        raise ItemRejected(INVALID_PARAM6_Y, f"longitude {w.y} out of range")
    if not -32768.0 <= w.z <= 32767.0:  # NaN passes the C comparison and becomes 0
        raise ItemRejected(INVALID_PARAM7, f"rally altitude {w.z} out of range")
    zero = (0.0, 0.0, 0.0, 0.0)  # get_item fills frame, command and x/y/z only: autocontinue 0
    return stored_item(w.seq, 3, 5100, zero, int(w.x), int(w.y), float(i16(w.z)), False)


def ardupilot_fence_valid(items: tuple[StoredItem, ...]) -> bool:
    """AC_PolyFence_loader's check of a whole fence: polygons are complete runs of >= 3
    vertices that all carry the same count, positions are valid, circles have a radius > 0."""
    i = 0
    while i < len(items):
        it = items[i]
        if not (check_lat_e7(it.x) and check_lng_e7(it.y)):
            return False
        if it.command in (5001, 5002):
            n = int(it.param1)
            run = items[i : i + n]
            if n < 3 or len(run) < n or any(
                (v.command, int(v.param1)) != (it.command, n) for v in run
            ):
                return False
            i += n
            continue
        if it.command in (5003, 5004) and not it.param1 > 0.0:
            return False
        i += 1
    return True
