"""The ArduCopter parameters an uploaded geofence needs to be enforced, checked or set.

A fence list on the vehicle does nothing by itself: AC_Fence enforces it only with FENCE_ENABLE
= 1 and the polygon bit (4) in FENCE_TYPE; bit 0 adds the FENCE_ALT_MAX ceiling (m above home),
bit 1 a FENCE_RADIUS circle around home, which would cut into a field reaching farther; and
FENCE_ACTION 0 only reports a breach. `fence_param_lines(link, mission, set_params=...)` reads
them and returns one line each: with `set_params` what it set ("set FENCE_ENABLE 0 -> 1 ..."),
otherwise what the vehicle has ("note: ..."), never refusing the upload (the operator may
enforce the fence some other way, or not want to).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from gcs.errors import MissionParamsError
from gcs.mission.fence import ceiling_for
from gcs.mission.items import MavCmd, Mission

if TYPE_CHECKING:
    from gcs.mavlink.params import LinkLike

__all__ = ["FENCE_ALT_MAX_BIT", "FENCE_CIRCLE_BIT", "FENCE_POLYGON_BIT", "fence_param_lines"]

FENCE_ALT_MAX_BIT, FENCE_CIRCLE_BIT, FENCE_POLYGON_BIT = 1, 2, 4  # AC_FENCE_TYPE_*
_ACTION_RTL = 1
_NAMES = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION", "FENCE_ALT_MAX", "FENCE_RADIUS")


def _farthest_vertex_m(mission: Mission) -> float:
    """Distance (m) from home to the farthest fence vertex or circle edge (equirectangular)."""
    lat0 = math.radians(mission.home_lat_deg)
    far = 0.0
    for item in mission.fence:
        dn = math.radians(item.lat_deg - mission.home_lat_deg) * 6371000.0
        de = math.radians(item.lon_deg - mission.home_lon_deg) * 6371000.0 * math.cos(lat0)
        extra = item.param1 if item.command == MavCmd.NAV_FENCE_CIRCLE_INCLUSION else 0.0
        far = max(far, math.hypot(dn, de) + extra)
    return far


def _has_fence(mission: Mission) -> bool:
    return any(i.command in (MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
                             MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION,
                             MavCmd.NAV_FENCE_CIRCLE_INCLUSION,
                             MavCmd.NAV_FENCE_CIRCLE_EXCLUSION) for i in mission.fence)  # fmt: skip


def wanted_fence_params(
    mission: Mission, current: dict[str, float]
) -> dict[str, tuple[float, str]]:
    """{name: (value, why)} of the parameters to change, from the vehicle's `current` ones."""
    out: dict[str, tuple[float, str]] = {}
    ceiling = ceiling_for(mission)
    fence_type = int(current["FENCE_TYPE"])
    want = fence_type | FENCE_POLYGON_BIT | (FENCE_ALT_MAX_BIT if ceiling is not None else 0)
    far = _farthest_vertex_m(mission)
    if want & FENCE_CIRCLE_BIT and current["FENCE_RADIUS"] < far:
        want &= ~FENCE_CIRCLE_BIT  # the home circle would cut into the planned area
    if want != fence_type:
        why = "polygon" + (" and max altitude" if want & FENCE_ALT_MAX_BIT else "")
        if fence_type & FENCE_CIRCLE_BIT and not want & FENCE_CIRCLE_BIT:
            why += f"; no {current['FENCE_RADIUS']:g} m home circle, the fence reaches {far:.0f} m"
        out["FENCE_TYPE"] = (float(want), why)
    if ceiling is not None and abs(current["FENCE_ALT_MAX"] - ceiling) > 0.5:
        out["FENCE_ALT_MAX"] = (float(round(ceiling)), "10 m over the highest mission item")
    if int(current["FENCE_ACTION"]) == 0:
        out["FENCE_ACTION"] = (float(_ACTION_RTL), "RTL on a breach")
    if int(current["FENCE_ENABLE"]) != 1:  # last: the other settings are in place by then
        out["FENCE_ENABLE"] = (1.0, "the fence is enforced")
    return out


def fence_param_lines(link: LinkLike, mission: Mission, *, set_params: bool) -> tuple[str, ...]:
    """Check (and with `set_params`, set) what the mission's fence needs; one line each."""
    from gcs.errors import ParamNotFoundError
    from gcs.mavlink.params import read_param, set_param

    if not _has_fence(mission):
        return ()
    try:
        current = {name: float(read_param(link, name).value) for name in _NAMES}
    except ParamNotFoundError as exc:
        return (f"note: the vehicle has no fence parameters ({exc}): the uploaded fence may not "
                "be enforced",)  # fmt: skip
    wanted = wanted_fence_params(mission, current)
    if not wanted:
        return ()
    if not set_params:
        shown = ", ".join(f"{n} {current[n]:g} (wants {v:g}: {why})"
                          for n, (v, why) in wanted.items())  # fmt: skip
        return (f"note: the vehicle's fence parameters differ from the mission's: {shown}; rerun "
                "with --set-params to set them",)  # fmt: skip
    lines = []
    for name, (value, why) in wanted.items():
        _, stored = set_param(link, name, value)
        if abs(float(stored.value) - value) > 1e-3:
            raise MissionParamsError(f"the vehicle kept {name} = {stored.text()} (asked {value:g})")
        lines.append(f"set {name} {current[name]:g} -> {stored.text()} ({why})")
    return tuple(lines)
