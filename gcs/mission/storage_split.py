"""Missions longer than the autopilot can store, split at their refill landings into parts.

An ArduCopter keeps its mission in a fixed storage area of 15-byte records after a 4-byte
header, home included as item 0 (AP_Mission: `(size - 4) / 15` commands). With the copter
layout of libraries/StorageManager/StorageManager.cpp that is 303 items on 8 KB boards, 650 on
16 KB boards (Pixhawk 1, Cube Black) and 1306 on 32 KB boards (the H7 Cubes, Pixhawk 6); more
only with BRD_SD_MISSION (missions on the microSD card). A field of a thousand plants is some
four thousand items, so an upload of it ends in MAV_MISSION_NO_SPACE.

`split_mission(mission, max_items, ground_amsl_at=...)` cuts such a mission where the drone
lands to refill (a NAV_LAND followed by a NAV_TAKEOFF): each part holds whole sorties, ends with
its landing (ArduCopter's verify_land then disarms) and the next starts with the take-off and
speed that followed it. The operator uploads and flies the parts one after another, the next
one while the drone stands at the refill point.

A part flown from a refill point other than home is armed there, and ArduCopter sets home where
it arms: the part's home is that point, and its relative altitudes (frame 3, and its rally
points) are re-based on the ground height there, so that each item stays at the same height
above the sea. Terrain (10) and AMSL (0) frames are unchanged. The last part keeps the
mission's RTL, which then returns to where that part was armed.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Sequence

from gcs.errors import MissionError
from gcs.mission.items import MavCmd, MavFrame, Mission, MissionItem, spray_on_indices
from planner.geo import GeoOrigin, geodetic_to_enu

__all__ = ["ARDUCOPTER_STORAGE_ITEMS", "split_mission", "stored_items"]

#: mission items an ArduCopter stores (home included), by flight controller storage size
ARDUCOPTER_STORAGE_ITEMS = {"8 KB": 303, "16 KB": 650, "32 KB": 1306}

_SAME_PLACE_M = 1.0  # a refill point this close to home is home: nothing to re-base


def stored_items(mission: Mission) -> int:
    """How many items the vehicle stores for `mission` (ArduPilot adds home as item 0)."""
    return len(mission.items) + (1 if mission.firmware == "ardupilot" else 0)


def _cuts(items: Sequence[MissionItem]) -> list[int]:
    """Indices just after each refill landing (where a part may end)."""
    return [
        k + 1
        for k in range(len(items) - 1)
        if items[k].command == MavCmd.NAV_LAND and items[k + 1].command == MavCmd.NAV_TAKEOFF
    ]


def _rebased(item: MissionItem, shift_m: float) -> MissionItem:
    if item.frame != MavFrame.GLOBAL_RELATIVE_ALT or not math.isfinite(item.alt_m):
        return item
    if item.command == MavCmd.NAV_LAND:
        return item  # lands on the ground whatever the altitude (0 relative, as QGC writes)
    return dataclasses.replace(item, alt_m=item.alt_m + shift_m)


def split_mission(
    mission: Mission,
    max_items: int | None,
    *,
    ground_amsl_at: Callable[[float, float], float],
    sortie_wh: Sequence[float] = (),
    battery_wh: float | None = None,
) -> tuple[Mission, ...]:
    """`mission` as parts that each store in `max_items` (home included; None: any size) and,
    given each sortie's energy `sortie_wh` (in mission order) and the usable `battery_wh`, that
    each fly on one battery: a refill landing keeps the motors armed (ArduCopter's
    ContinueAfterLand takes off again at once), so the battery is changed only between parts.
    The mission itself when it fits. `ground_amsl_at(lat, lon)`: the ground's height above the
    sea at a refill point. MissionError when a single sortie does not fit the storage."""
    if max_items is not None and max_items < 3:
        raise MissionError(f"a mission needs room for at least 3 items, not {max_items}")
    items = mission.items
    extra = stored_items(mission) - len(items)
    bounds = [0, *_cuts(items), len(items)]
    energy = list(sortie_wh) if len(sortie_wh) == len(bounds) - 1 else []
    room = math.inf if max_items is None else max_items
    sortie_sizes = [b - a + extra for a, b in itertools.pairwise(bounds)]
    if max(sortie_sizes) > room:
        raise MissionError(
            f"one sortie alone needs {max(sortie_sizes)} mission items and the vehicle stores "
            f"{max_items}: plan smaller sorties (a smaller --tank or --max-flight), or give the "
            "autopilot more mission storage (ArduCopter's BRD_SD_MISSION)"
        )
    spans: list[tuple[int, int]] = []
    start, used_wh = 0, energy[0] if energy else 0.0
    for k, (end_prev, end) in enumerate(itertools.pairwise(bounds[1:]), start=1):
        next_wh = energy[k] if energy else 0.0
        over_battery = battery_wh is not None and bool(energy) and used_wh + next_wh > battery_wh
        if end - start + extra > room or over_battery:
            spans.append((start, end_prev))
            start, used_wh = end_prev, 0.0
        used_wh += next_wh
    spans.append((start, len(items)))
    if len(spans) == 1:
        return (mission,)
    ons = spray_on_indices(items)
    named = len(mission.spray_targets) == len(ons)
    parts = []
    for a, b in spans:
        part_items = items[a:b]
        home = (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m)
        rally = mission.rally
        if a > 0:
            landed = items[a - 1]
            at_home = GeoOrigin(lat_deg=home[0], lon_deg=home[1], alt_m=0.0)
            away = geodetic_to_enu(at_home, landed.lat_deg, landed.lon_deg)[:2]
            if math.hypot(*away) > _SAME_PLACE_M:
                ground = float(ground_amsl_at(landed.lat_deg, landed.lon_deg))
                shift = mission.home_alt_m - ground
                part_items = tuple(_rebased(i, shift) for i in part_items)
                rally = tuple(_rebased(i, shift) for i in rally)
                home = (landed.lat_deg, landed.lon_deg, ground)
        targets = (
            tuple(t for t, k in zip(mission.spray_targets, ons, strict=True) if a <= k < b)
            if named
            else ()
        )
        parts.append(
            dataclasses.replace(
                mission, items=tuple(part_items), home_lat_deg=home[0], home_lon_deg=home[1],
                home_alt_m=home[2], rally=rally, spray_targets=targets,
            )
        )  # fmt: skip
    return tuple(parts)
