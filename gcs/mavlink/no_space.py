"""What to tell the operator when the vehicle refuses a mission for its storage (NO_SPACE).

ArduPilot answers MISSION_COUNT with MAV_MISSION_NO_SPACE when the count (home at seq 0
included) is more than its storage holds, and sends the STATUSTEXT "Only N items are
supported" (GCS_MAVLink MissionItemProtocol::handle_mission_count); it keeps its old mission
untouched (the count is refused before anything is truncated). The storage is the board's
(ArduCopter: 650 items on a 16 KB board, 1306 on a 32 KB one) or, with BRD_SD_MISSION, up to
64 KB of the microSD card at 15 bytes an item (AP_Mission; a reboot applies it).
"""

from __future__ import annotations

import re

__all__ = ["SD_MISSION_MAX_ITEMS", "capacity_from_text", "no_space_message"]

_ONLY_N = re.compile(r"only (\d+) items are supported", re.IGNORECASE)
_BYTES_PER_ITEM = 15  # AP_Mission's packed command on storage
_SD_MISSION_MAX_KB = 64  # BRD_SD_MISSION's range
SD_MISSION_MAX_ITEMS = _SD_MISSION_MAX_KB * 1024 // _BYTES_PER_ITEM  # 4369


def capacity_from_text(text: str) -> int | None:
    """The item count an ArduPilot STATUSTEXT says it supports, or None."""
    found = _ONLY_N.search(text)
    return int(found[1]) if found else None


def no_space_message(
    *, wire_items: int, file_items: int, capacity: int | None, held_items: int | None,
    firmware: str,
) -> str:  # fmt: skip
    """One line: what the vehicle takes against what the file needs, what it kept, what to do."""
    home = " + home" if wire_items != file_items else ""
    need = f"this mission needs {wire_items} ({file_items} items{home})"
    if capacity is not None:
        takes = f"the vehicle stores at most {capacity} items and {need}"
        split = f"gcs plan ... --max-items {capacity}"
    else:
        takes = (f"the vehicle stores fewer items than {need} (ArduCopter: 650 on a 16 KB board, "
                 "1306 on a 32 KB one)")  # fmt: skip
        split = "gcs plan ... --max-items N (650 on a 16 KB ArduCopter board)"
    if held_items is None:
        kept = "what it holds now is unknown"
    elif held_items == 0:
        kept = "it holds no mission"
    else:
        kept = f"it kept its old mission ({held_items} items)"
    fix = f"split it at the refill landings with {split} and fly the parts in turn"
    if firmware == "ardupilot":
        kb = -(-wire_items * _BYTES_PER_ITEM // 1024)
        if wire_items <= SD_MISSION_MAX_ITEMS:
            fix += (f", or keep it whole on the microSD card: BRD_SD_MISSION {max(kb, 1)} (KB, "
                    "then reboot the autopilot)")  # fmt: skip
        else:
            fix += (f" (it is more than BRD_SD_MISSION's 64 KB on a microSD card hold: "
                    f"{SD_MISSION_MAX_ITEMS} items)")  # fmt: skip
    return f"vehicle rejected the mission (MAV_MISSION_NO_SPACE): {takes}; {kept}: {fix}"
