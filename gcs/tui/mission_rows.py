"""The mission item list of the Fly screen, as the operator reads it: each item of the mission
(numbered 1..N as FlightStatus.item counts them, which on ArduPilot is also the wire seq, home
being seq 0) with its command's name and what it does for the job ("take-off 10 m", "spray plant
T12 4 s", "refill at depot", "RTL"). Pure: no Textual, no I/O."""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs.mavlink.flight import Plant, plants_of
from gcs.mission.items import MavCmd, Mission, MissionItem, command_name, is_spray_on

_NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands up to it are navigation commands
_SPRAY_COMMANDS = (MavCmd.DO_SPRAYER, MavCmd.DO_SET_SERVO, MavCmd.DO_SET_RELAY)


@dataclass(frozen=True, slots=True, kw_only=True)
class ItemRow:
    """One line of the list: `number` 1..N, the command's short name and the operator's words."""

    number: int
    command: str
    what: str


def _metres(value: float) -> str:
    return "?" if math.isnan(value) else f"{round(value, 1):g} m"


#: the list's command column: short names of the MAV_CMDs a spraying mission holds
_SHORT: dict[int, str] = {
    MavCmd.NAV_TAKEOFF: "TAKEOFF", MavCmd.NAV_WAYPOINT: "WAYPOINT", MavCmd.NAV_LAND: "LAND",
    MavCmd.NAV_LOITER_TIME: "LOITER_T", MavCmd.NAV_RETURN_TO_LAUNCH: "RTL",
    MavCmd.DO_SPRAYER: "SPRAYER", MavCmd.DO_SET_SERVO: "SERVO", MavCmd.DO_SET_RELAY: "RELAY",
    MavCmd.DO_CHANGE_SPEED: "SPEED", MavCmd.DO_JUMP: "JUMP",
}  # fmt: skip


def _short(command: int) -> str:
    """At most 8 characters: the MAV_CMD name without NAV_/DO_ (the number when unnamed)."""
    if command in _SHORT:
        return _SHORT[command]
    name = command_name(command).removeprefix("MAV_CMD ")
    return name.removeprefix("NAV_").removeprefix("DO_")[:8]


def mission_rows(mission: Mission) -> tuple[ItemRow, ...]:
    """One ItemRow per mission item, in order (see the module docstring)."""
    items = mission.items
    plants = plants_of(mission, firmware="generic")  # offset 0: hold_seq is the item index
    hover_of = {p.hold_seq: p for p in plants}
    on_of = {p.on_index: p for p in plants}
    arrive_of = {p.on_index - 1: p for p in plants if p.on_index >= 1}
    refill_land = {
        k for k, item in enumerate(items)
        if item.command == MavCmd.NAV_LAND
        and any(i.command == MavCmd.NAV_TAKEOFF for i in items[k + 1:])
    }  # fmt: skip
    taken_off = False
    rows = []
    for k, item in enumerate(items):
        what = _what(item, k, items, hover_of, on_of, arrive_of, refill_land, taken_off)
        taken_off |= item.command == MavCmd.NAV_TAKEOFF
        rows.append(ItemRow(number=k + 1, command=_short(item.command), what=what))
    return tuple(rows)


def _what(
    item: MissionItem,
    k: int,
    items: tuple[MissionItem, ...],
    hover_of: dict[int, Plant],
    on_of: dict[int, Plant],
    arrive_of: dict[int, Plant],
    refill_land: set[int],
    taken_off: bool,
) -> str:
    cmd = item.command
    plant = hover_of.get(k)
    if cmd == MavCmd.NAV_TAKEOFF:
        again = " (refilled)" if taken_off else ""
        return f"take-off {_metres(item.alt_m)}{again}"
    if cmd == MavCmd.NAV_WAYPOINT:
        if plant is not None:
            return f"spray plant {plant.target_id} {item.param1:g} s"
        if k in arrive_of:
            return f"over plant {arrive_of[k].target_id}"
        following = items[k + 1] if k + 1 < len(items) else None
        if following is not None and following.command == MavCmd.NAV_LAND and k + 1 in refill_land:
            return "to the depot"
        hold = f", hold {item.param1:g} s" if item.param1 > 0 else ""
        return f"fly via {_metres(item.alt_m)}{hold}"
    if cmd == MavCmd.NAV_LAND:
        return "land at depot: refill" if k in refill_land else "land"
    if cmd == MavCmd.NAV_LOITER_TIME:
        return f"refill at depot (hover {item.param1:g} s)"
    if cmd == MavCmd.NAV_RETURN_TO_LAUNCH:
        return "RTL: home and land"
    if cmd == MavCmd.DO_CHANGE_SPEED:
        return f"speed {item.param2:g} m/s"
    if cmd in _SPRAY_COMMANDS:
        if is_spray_on(item):
            on = on_of.get(k)
            return f"pump on ({on.target_id})" if on else "pump on"
        return "pump off"
    if cmd == MavCmd.DO_JUMP:
        return f"jump to item {item.param1:g} ({item.param2:g} times)"
    return "navigate" if cmd <= _NAV_LAST else "command"
