"""Verification by meaning: does the mission downloaded back hold what the firmware stores for
the mission that was sent?

An autopilot does not echo the bytes it was sent. ArduPilot converts every item into its own
`AP_Mission::Mission_Command` (AP_Mission.cpp, `mavlink_int_to_mission_cmd`) and back
(`mission_cmd_to_mavlink_int`): altitudes become int32 centimetres in a Location, most parameters
become small integers (a waypoint hold is a uint16 of seconds), the ones it has no room for come
back 0, commands without a position come back in frame 0 with x = y = z = 0, and seq 0 is its
home. PX4 (mavlink_mission.cpp, `parse_mavlink_mission_item` / `format_mavlink_mission_item`)
keeps positions as doubles and altitudes as float32, a few parameters per NAV command (yaw
wrapped to [0, 360) deg), every parameter of a DO item, and echoes positioned items in the INT
frames (5, 6).

So each firmware gets a table: for every command, whether it has a position, and for each of
param1..param4 how the firmware stores it (`_Rule`: kept as float32, truncated to an integer
type, reduced to a sign or a flag) or that it is not kept at all (None: not compared, so NaN
sent and 0 echoed is no difference). Positions are compared as 1e-7 degree integers, altitudes to
the centimetre (ArduPilot) or as float32 (PX4), frames by meaning (5 = 0, 6 = 3, 11 = 10), and
frames of items without a position not at all. Commands missing from a table are compared on
every parameter. A difference is reported with both values side by side.

Where each table entry comes from is listed in /work/notes/D_ground_station.md.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import VerifyError
from gcs.mission.items import Mission, MissionItem

__all__ = [
    "Difference",
    "command_name",
    "count_matching",
    "item_differences",
    "storage_notes",
    "verify_lists",
    "verify_mission",
]

#: A frame number -> the frame it means (the INT variants mean the same as the float ones).
FRAME_MEANING = {5: 0, 6: 3, 11: 10}

_F32 = np.float32
Rule = Callable[[float], float]


def _f32(value: float) -> float:
    return float(_F32(value))


def _keep(value: float) -> float:
    """Stored as a float32."""
    return _f32(value)


def _int_rule(lo: int, hi: int) -> Rule:
    """Stored in an integer type: C float -> int conversion truncates toward zero; out of range
    the ARM conversion saturates (and NaN becomes 0)."""

    def rule(value: float) -> float:
        if math.isnan(value):
            return 0.0
        return float(min(max(math.trunc(_f32(value)), lo), hi))

    return rule


U8, I8, U16, I16 = (
    _int_rule(0, 255),
    _int_rule(-128, 127),
    _int_rule(0, 65535),
    _int_rule(-32768, 32767),
)


def _sign(value: float) -> float:
    """Only the sign is kept (a loiter direction flag): -1 or +1; NaN reads as +1."""
    return -1.0 if (not math.isnan(value) and value < 0.0) else 1.0


def _flag(value: float) -> float:
    """Kept as a flag `value > 0` (NaN is not > 0)."""
    return 1.0 if value > 0.0 else 0.0


def _signed_u16(value: float) -> float:
    """|value| as a uint16 plus a direction flag (ArduPilot loiter radii)."""
    if math.isnan(value):
        return 0.0
    magnitude = U16(abs(value))
    return -magnitude if value < 0.0 else magnitude


def _turns_radius(value: float) -> float:
    """LOITER_TURNS radius: the high byte of p1; radii above 255 m stored divided by 10."""
    if math.isnan(value):
        return 0.0
    radius = abs(_f32(value))
    stored = (
        float(math.trunc(radius))
        if radius <= 255.0
        else min(255.0, math.trunc(radius * 0.1)) * 10.0
    )
    return -stored if value < 0.0 else stored


def _yaw_wrapped(value: float) -> float:
    """PX4 stores a yaw in radians wrapped to [0, 2 pi) and echoes it in degrees."""
    if math.isnan(value):
        return math.nan
    return value % 360.0


@dataclass(frozen=True, slots=True)
class _Form:
    """How a firmware stores a command: a position or not, a rule per param (None: dropped)."""

    position: bool
    params: tuple[Rule | None, Rule | None, Rule | None, Rule | None]


def _form(position: bool, *rules: Rule | None) -> _Form:
    padded = (*rules, None, None, None, None)[:4]
    return _Form(position, (padded[0], padded[1], padded[2], padded[3]))


# ArduCopter: AP_Mission.cpp mavlink_int_to_mission_cmd / mission_cmd_to_mavlink_int (the
# non-Plane branches), stored_in_location() for `position`, the AP_Mission.h structs for types.
ARDUPILOT: dict[int, _Form] = {
    16: _form(True, U16),  # NAV_WAYPOINT: p1 hold (uint16 s); acceptance/pass/yaw dropped
    17: _form(True, None, None, _signed_u16),  # NAV_LOITER_UNLIM: p3 radius + direction
    18: _form(True, _int_rule(0, 255), None, _turns_radius, _flag),  # NAV_LOITER_TURNS
    19: _form(True, U16, None, _sign, _flag),  # NAV_LOITER_TIME: p1 s, p3 direction, p4 xtrack
    20: _form(False),  # NAV_RETURN_TO_LAUNCH
    21: _form(True, U16, None, None, _sign),  # NAV_LAND: p1 abort alt, p4 direction
    22: _form(True, U16),  # NAV_TAKEOFF: p1 pitch (plane)
    30: _form(True, U16),  # NAV_CONTINUE_AND_CHANGE_ALT
    31: _form(True, None, _signed_u16, None, _flag),  # NAV_LOITER_TO_ALT
    82: _form(True, U16),  # NAV_SPLINE_WAYPOINT: p1 hold
    92: _form(True, U16),  # NAV_GUIDED_ENABLE (stored in a Location)
    93: _form(False, _keep, I8, I8, I8),  # NAV_DELAY
    112: _form(False, _keep),  # CONDITION_DELAY
    114: _form(False, _keep),  # CONDITION_DISTANCE
    115: _form(False, _keep, _keep, I8, U8),  # CONDITION_YAW
    177: _form(False, U16, I16),  # DO_JUMP: target, repeat
    178: _form(False, U8, _keep, _keep),  # DO_CHANGE_SPEED: type, speed, throttle
    179: _form(True, U16),  # DO_SET_HOME
    181: _form(False, U8, U8),  # DO_SET_RELAY
    182: _form(False, U8, I16, _keep),  # DO_REPEAT_RELAY
    183: _form(False, U8, U16),  # DO_SET_SERVO: channel, pwm
    184: _form(False, U8, U16, I16, _keep),  # DO_REPEAT_SERVO
    189: _form(True),  # DO_LAND_START
    191: _form(True),  # DO_GO_AROUND
    201: _form(True, U16),  # DO_SET_ROI
    205: _form(False, _keep, _keep, _keep),  # DO_MOUNT_CONTROL
    206: _form(False, _keep, None, U8),  # DO_SET_CAM_TRIGG_DIST
    207: _form(False, U16),  # DO_FENCE_ENABLE
    208: _form(False, U16),  # DO_PARACHUTE
    211: _form(False, U8, U8),  # DO_GRIPPER
    216: _form(False, U16),  # DO_SPRAYER: p1 enable
    218: _form(False, U16, U8),  # DO_AUX_FUNCTION
    222: _form(False, U16, _keep, _keep, _keep),  # DO_GUIDED_LIMITS
}

# PX4: mavlink_mission.cpp parse_mavlink_mission_item / format_mavlink_mission_item. NAV items in
# a global frame keep the fields of mission_item_s listed here; items in MAV_FRAME_MISSION keep
# params[0..6] as they came (DO_JUMP as its index and repeat count).
PX4: dict[int, _Form] = {
    16: _form(True, _keep, _keep, None, _yaw_wrapped),  # time_inside, acceptance_radius, yaw
    17: _form(True, None, None, _keep, _yaw_wrapped),  # loiter_radius, yaw
    19: _form(True, _keep, _flag, _keep, _flag),  # time_inside, force_heading, radius, xtrack
    21: _form(True, None, _keep, None, _yaw_wrapped),  # land_precision, yaw
    22: _form(True, None, None, None, _yaw_wrapped),  # yaw
    31: _form(True, _flag, _keep, None, _flag),  # force_heading, loiter_radius, xtrack
    84: _form(True, None, None, None, _yaw_wrapped),  # NAV_VTOL_TAKEOFF
    85: _form(True, None, None, None, _yaw_wrapped),  # NAV_VTOL_LAND
    177: _form(False, U16, U16),  # DO_JUMP: do_jump_mission_index, do_jump_repeat_count
}

#: Fence and rally items. ArduPilot: MissionItemProtocol_Fence.cpp (vertex count uint8, circle
#: radius float, no altitude) and MissionItemProtocol_Rally.cpp (altitude an int16 of metres).
_FENCE_AP: dict[int, _Form] = {
    5001: _form(True, U8), 5002: _form(True, U8), 5003: _form(True, _keep),
    5004: _form(True, _keep), 5000: _form(True),
}  # fmt: skip
_FENCE_PX4: dict[int, _Form] = {
    5001: _form(True, U16), 5002: _form(True, U16), 5003: _form(True, _keep),
    5004: _form(True, _keep), 5000: _form(True),
}  # fmt: skip
_RALLY: dict[int, _Form] = {5100: _form(True)}

_TABLES: dict[tuple[str, int], dict[int, _Form]] = {
    ("ardupilot", 0): ARDUPILOT,
    ("px4", 0): PX4,
    ("ardupilot", 1): _FENCE_AP,
    ("px4", 1): _FENCE_PX4,
    ("ardupilot", 2): _RALLY,
    ("px4", 2): _RALLY,
}

#: What param1..4 mean, for the messages.
_PARAM_NAMES: dict[int, tuple[str, str, str, str]] = {
    16: ("hold", "acceptance", "pass radius", "yaw"),
    17: ("", "", "radius", "yaw"),
    18: ("turns", "", "radius", "xtrack"),
    19: ("time", "heading required", "radius", "xtrack"),
    21: ("abort alt", "precision land", "", "yaw"),
    22: ("pitch", "", "", "yaw"),
    82: ("hold", "", "", ""),
    115: ("angle", "rate", "direction", "relative"),
    177: ("target", "repeat", "", ""),
    178: ("speed type", "speed", "throttle", ""),
    181: ("relay", "state", "", ""),
    183: ("servo", "pwm", "", ""),
    216: ("enable", "", "", ""),
    5001: ("vertices", "", "", ""),
    5002: ("vertices", "", "", ""),
    5003: ("radius", "", "", ""),
    5004: ("radius", "", "", ""),
}


def command_name(command: int) -> str:
    """ "NAV_WAYPOINT" for 16 (the MAV_CMD name without its prefix), "MAV_CMD 31000" if unknown."""
    entry = mavlink.enums["MAV_CMD"].get(command)
    if entry is None or not entry.name.startswith("MAV_CMD_"):
        return f"MAV_CMD {command}"
    return str(entry.name).removeprefix("MAV_CMD_")


@dataclass(frozen=True, slots=True, kw_only=True)
class Difference:
    """One field that differs between the item sent and the item the vehicle holds."""

    seq: int  # wire sequence number (ArduPilot: home is 0, the first mission item 1)
    command: int
    field: str  # "command", "param1 hold", "latitude", "altitude", "frame", ...
    sent: str
    vehicle: str

    def __str__(self) -> str:
        return (
            f"item {self.seq} ({command_name(self.command)}) {self.field}: "
            f"sent {self.sent}, vehicle has {self.vehicle}"
        )


def _num(value: float) -> str:
    if math.isnan(value):
        return "NaN"
    text = f"{_f32(value):.7g}"
    return text if any(c in text for c in ".en") else f"{text}.0"


def _e7(deg: float) -> int:
    return 0 if math.isnan(deg) else round(deg * 1e7)


def _same_degrees(a: float, b: float, *, legacy: bool) -> bool:
    if _e7(a) == _e7(b):
        return True
    if not legacy or math.isnan(a) or math.isnan(b):
        return False
    return abs(a - b) <= 2.0 * float(np.spacing(_F32(abs(a)))) + 1e-7


def _alt_cm_candidates(alt_m: float) -> tuple[int, ...]:
    """The centimetres ArduPilot may store for `alt_m` (float32 * 100, truncated; rounded by
    some converters)."""
    if math.isnan(alt_m):
        return (0,)
    scaled = float(_F32(_F32(alt_m) * _F32(100.0)))
    return tuple(sorted({math.trunc(scaled), round(scaled)}))


def _params_equal(expected: float, got: float, rule: Rule) -> bool:
    if math.isnan(expected) or math.isnan(got):
        return math.isnan(expected) and math.isnan(got)
    if rule is _yaw_wrapped:  # radians and back: a float32 rounding or two
        gap = abs(expected - got) % 360.0
        return min(gap, 360.0 - gap) <= 1e-3
    return _f32(expected) == _f32(got)


def _canonical_frame(frame: int) -> int:
    return FRAME_MEANING.get(frame, frame)


def item_differences(
    sent: MissionItem,
    back: MissionItem,
    *,
    firmware: str,
    seq: int,
    mission_type: int = 0,
    legacy: bool = False,
) -> list[Difference]:
    """Every field where `back` is not what `firmware` stores for `sent` (empty: it matches).

    `legacy`: the items travelled as float32 MISSION_ITEM (a vehicle without MISSION_INT), so a
    position is only as exact as a float32 of degrees (two float32 steps, ~0.4-0.8 m).
    """

    def diff(field: str, a: str, b: str) -> Difference:
        return Difference(seq=seq, command=sent.command, field=field, sent=a, vehicle=b)

    if sent.command != back.command:
        return [diff("command", command_name(sent.command), command_name(back.command))]
    table = _TABLES.get((firmware, mission_type))
    form = table.get(sent.command) if table is not None else None
    if form is None:  # unknown firmware or command: every field as the wire carries it
        positioned = sent.has_position or sent.frame not in (2,)
        form = _form(positioned, _keep, _keep, _keep, _keep)
        strict = True
    else:
        strict = False
    out: list[Difference] = []
    names = _PARAM_NAMES.get(sent.command, ("", "", "", ""))
    for i, rule in enumerate(form.params):
        if rule is None:
            continue
        a, b = sent.params[i], back.params[i]
        expected = a if strict else rule(a)
        if not _params_equal(expected, b, rule):
            label = f"param{i + 1}" + (f" {names[i]}" if names[i] else "")
            out.append(diff(label, _num(a), _num(b)))
    if form.position:
        out += _position_differences(sent, back, firmware, mission_type, diff, legacy=legacy)
    if firmware not in ("ardupilot",) and sent.autocontinue != back.autocontinue:
        out.append(diff("autocontinue", str(int(sent.autocontinue)), str(int(back.autocontinue))))
    return out


def _position_differences(
    sent: MissionItem,
    back: MissionItem,
    firmware: str,
    mission_type: int,
    diff: Callable[[str, str, str], Difference],
    *,
    legacy: bool = False,
) -> list[Difference]:
    out: list[Difference] = []
    for label, a, b in (
        ("latitude", sent.lat_deg, back.lat_deg),
        ("longitude", sent.lon_deg, back.lon_deg),
    ):
        if not _same_degrees(a, b, legacy=legacy):
            out.append(diff(label, f"{_e7(a) * 1e-7:.7f}", f"{_e7(b) * 1e-7:.7f}"))
    fence_ap = firmware == "ardupilot" and mission_type == 1
    if not fence_ap:  # ArduPilot's fence keeps no altitude
        out += _altitude_difference(sent, back, firmware, mission_type, diff)
    fixed_frame = firmware == "ardupilot" and mission_type in (1, 2)  # one frame echoed back
    if not fixed_frame and _canonical_frame(sent.frame) != _canonical_frame(back.frame):
        out.append(diff("frame", str(sent.frame), str(back.frame)))
    return out


def _altitude_difference(
    sent: MissionItem,
    back: MissionItem,
    firmware: str,
    mission_type: int,
    diff: Callable[[str, str, str], Difference],
) -> list[Difference]:
    a, b = sent.alt_m, back.alt_m
    if firmware == "ardupilot" and mission_type == 2:  # rally: int16 metres
        ok = not math.isnan(b) and I16(a) == I16(b)
    elif firmware == "ardupilot":
        ok = not math.isnan(b) and round(_f32(b) * 100.0) in _alt_cm_candidates(a)
    elif math.isnan(a) or math.isnan(b):
        ok = math.isnan(a) == math.isnan(b) or (math.isnan(a) and b == 0.0)
    else:
        ok = _f32(a) == _f32(b)
    if ok:
        return []
    return [diff("altitude", _metres(a), _metres(b))]


def _metres(value: float) -> str:
    if math.isnan(value):
        return "NaN"
    text = f"{value:.3f}".rstrip("0")
    return f"{text}0 m" if text.endswith(".") else f"{text} m"


def count_matching(
    sent: Sequence[MissionItem],
    back: Sequence[MissionItem],
    *,
    firmware: str,
    mission_type: int = 0,
    first_seq: int = 0,
    legacy: bool = False,
) -> int:
    """How many of `sent` the vehicle holds at the same position in `back`."""
    return sum(
        not item_differences(
            a, b, firmware=firmware, seq=first_seq + i, mission_type=mission_type, legacy=legacy
        )
        for i, (a, b) in enumerate(zip(sent, back, strict=False))
    )


def verify_lists(
    sent: Sequence[MissionItem],
    back: Sequence[MissionItem],
    *,
    firmware: str,
    mission_type: int = 0,
    first_seq: int = 0,
    what: str = "mission items",
    legacy: bool = False,
) -> None:
    """VerifyError naming the first differing item (and how many differ), or nothing."""
    if len(sent) != len(back):
        raise VerifyError(
            f"the vehicle holds {len(back)} {what} after the upload, {len(sent)} were sent"
        )
    found: list[Difference] = []
    bad_items = 0
    for i, (a, b) in enumerate(zip(sent, back, strict=True)):
        d = item_differences(
            a, b, firmware=firmware, seq=first_seq + i, mission_type=mission_type, legacy=legacy
        )
        if d:
            bad_items += 1
            found += d
    if not found:
        return
    more = f" ({bad_items} items differ)" if bad_items > 1 else ""
    extra = f"; also {found[1]}" if len(found) > 1 and found[1].seq == found[0].seq else ""
    raise VerifyError(f"the vehicle does not hold what was sent: {found[0]}{extra}{more}")


def verify_mission(sent: Mission, back: Mission, *, firmware: str, legacy: bool = False) -> None:
    """Mission items, fence and rally as `firmware` stores them; home (ArduPilot's seq 0) is not
    compared. Raises VerifyError with the first difference, sent and vehicle values side by side.
    `legacy`: sent as float32 MISSION_ITEM (see item_differences)."""
    first = 1 if firmware == "ardupilot" else 0
    verify_lists(sent.items, back.items, firmware=firmware, first_seq=first, legacy=legacy)
    for mission_type, a, b, what in (
        (1, sent.fence, back.fence, "fence items"),
        (2, sent.rally, back.rally, "rally points"),
    ):
        verify_lists(a, b, firmware=firmware, mission_type=mission_type, what=what, legacy=legacy)


def storage_notes(items: Sequence[MissionItem], *, firmware: str) -> tuple[str, ...]:
    """What `firmware` will store differently from what is sent, where it matters: a parameter
    it keeps as an integer but was given a fraction (ArduCopter keeps a waypoint hold as whole
    seconds, so a 3.7 s spray hold becomes 3 s). One line per command and parameter."""
    table = _TABLES.get((firmware, 0))
    if table is None:
        return ()
    found: dict[tuple[int, int], list[float]] = {}
    dropped: dict[tuple[int, int], int] = {}
    for item in items:
        form = table.get(item.command)
        if form is None:
            continue
        for i, rule in enumerate(form.params):
            value = item.params[i]
            if math.isnan(value):
                continue
            if rule is None:
                if value != 0.0:
                    dropped[(item.command, i)] = dropped.get((item.command, i), 0) + 1
                continue
            if rule in (_keep, _yaw_wrapped, _sign, _flag):
                continue
            stored = rule(value)
            if stored != _f32(value):
                found.setdefault((item.command, i), []).append(value - stored)
    notes = []
    for (command, i), lost in sorted(found.items()):
        notes.append(
            f"{firmware} keeps {command_name(command)} {_param_label(command, i)} as a whole "
            f"number: {len(lost)} item(s) stored {sum(lost):.3g} less in all (the verification "
            "expects that)"
        )
    for (command, i), count in sorted(dropped.items()):
        own = _OWN_SETTING.get((firmware, command, i), "its own setting")
        notes.append(
            f"{firmware} does not keep {command_name(command)} {_param_label(command, i)} "
            f"({count} item(s) set it): it comes back 0 and the vehicle uses {own}"
        )
    return tuple(notes)


#: What the firmware uses instead of a parameter it does not keep.
_OWN_SETTING = {
    ("ardupilot", 16, 1): "WPNAV_RADIUS (cm) for every waypoint",
    ("ardupilot", 16, 3): "its WP_YAW_BEHAVIOR",
}


def _param_label(command: int, i: int) -> str:
    return _PARAM_NAMES.get(command, ("", "", "", ""))[i] or f"param{i + 1}"
