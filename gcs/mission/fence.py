"""A mission's geofence and rally points: planned in ENU (planner.fence), written as wire items.

`with_geofence(mission, ...)` fences the flight the mission describes (home, then every
positioned item in order, altitudes above home) and returns the mission with
`fence` = the inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, param1 the vertex
count, as QGC and ArduPilot's AC_PolyFence_loader keep them) then one exclusion polygon per
building, and `rally` = home and each refill depot (MAV_CMD_NAV_RALLY_POINT, altitude above home).

Rally points: ArduCopter's RTL (a failsafe's, a fence breach's, the operator's) flies to the
nearest rally point instead of home when it is nearer (RALLY_INCL_HOME 1) and within
RALLY_LIMIT_KM. The refill depots are places the operator already chose to land on, inside
the fence and clear of the trees, so an RTL from the far end of a field lands at the nearest
crew rather than crossing the field; home is listed too, so a vehicle set to RALLY_INCL_HOME 0
still has it. Rally altitudes are the planned flight height at each place.

`ceiling_for(mission)` is the FENCE_ALT_MAX the mission needs (gcs upload --set-params),
or None when its altitudes are terrain-relative (the ground station cannot know them).
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from gcs.mission.items import MavCmd, MavFrame, Mission, MissionItem
from planner.fence import (
    DEFAULT_ALT_MARGIN_M,
    DEFAULT_MARGIN_M,
    MIN_ALT_MAX_M,
    Geofence,
    plan_geofence,
)
from planner.geo import FloatArray, GeoOrigin, enu_to_geodetic, geodetic_to_enu
from planner.obstacles import Obstacles

__all__ = [
    "ceiling_for",
    "fence_items",
    "mission_track_enu",
    "rally_items",
    "with_geofence",
]

log = logging.getLogger(__name__)

_RELATIVE = (MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT)
_AMSL = (MavFrame.GLOBAL, MavFrame.GLOBAL_INT)
_TERRAIN = (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT)
_FLOWN = frozenset({16, 17, 18, 19, 21, 22, 31, 82})  # positioned NAV commands


def mission_track_enu(
    mission: Mission,
    origin: GeoOrigin,
    *,
    home_enu: npt.ArrayLike,
    terrain_height_at: Callable[[FloatArray], FloatArray] | None = None,
) -> FloatArray:
    """(n, 3): home on the ground, then every positioned NAV item (x, y ENU; up above home)."""
    home = np.asarray(home_enu, dtype=np.float64)
    items = [i for i in mission.items if i.command in _FLOWN and i.has_position]
    lat = np.array([i.lat_deg for i in items])
    lon = np.array([i.lon_deg for i in items])
    xy = geodetic_to_enu(origin, lat, lon, np.full(len(items), origin.alt_m))[:, :2]
    up = np.empty(len(items))
    ground = None
    if terrain_height_at is not None and len(items):
        ground = np.asarray(terrain_height_at(xy), dtype=np.float64)
    for k, item in enumerate(items):
        alt = 0.0 if not math.isfinite(item.alt_m) else item.alt_m
        if item.frame in _AMSL:
            up[k] = alt - mission.home_alt_m
        elif item.frame in _TERRAIN:
            if ground is None or not math.isfinite(ground[k]):
                raise ValueError("terrain-frame items need the terrain to be fenced")
            up[k] = float(ground[k]) + alt - float(home[2])
        else:
            up[k] = alt
    track = np.column_stack([xy, up])
    return np.vstack([[home[0], home[1], 0.0], track])


def fence_items(fence: Geofence, origin: GeoOrigin) -> tuple[MissionItem, ...]:
    """The inclusion polygon's vertices, then each exclusion's, as fence mission items (at the
    wire's 1e-7 degree, so the .plan says what the vehicle will hold)."""
    out: list[MissionItem] = []
    rings = [(MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION, fence.inclusion_enu)]
    rings += [(MavCmd.NAV_FENCE_POLYGON_VERTEX_EXCLUSION, r) for r in fence.exclusions_enu]
    for command, ring in rings:
        enu = np.column_stack([ring, np.full(len(ring), 0.0)])
        lat, lon, _ = enu_to_geodetic(origin, enu)
        out += [
            MissionItem(command=command, frame=MavFrame.GLOBAL, param1=float(len(ring)),
                        lat_deg=round(float(a), 7), lon_deg=round(float(b), 7), alt_m=0.0)
            for a, b in zip(lat, lon, strict=True)
        ]  # fmt: skip
    return tuple(out)


def rally_items(points_enu: npt.ArrayLike, origin: GeoOrigin) -> tuple[MissionItem, ...]:
    """Rally points at (x, y, altitude above home) (k, 3), relative-altitude frame."""
    pts = np.asarray(points_enu, dtype=np.float64).reshape(-1, 3)
    lat, lon, _ = enu_to_geodetic(origin, np.column_stack([pts[:, :2], np.zeros(len(pts))]))
    return tuple(
        MissionItem(command=MavCmd.NAV_RALLY_POINT, frame=MavFrame.GLOBAL_RELATIVE_ALT,
                    lat_deg=round(float(a), 7), lon_deg=round(float(b), 7), alt_m=float(round(z)))
        for a, b, z in zip(lat, lon, pts[:, 2], strict=True)
    )  # fmt: skip


def with_geofence(
    mission: Mission,
    *,
    origin: GeoOrigin,
    home_enu: npt.ArrayLike,
    depots_enu: npt.ArrayLike,
    rally_alt_m: float,
    obstacles: Obstacles | None = None,
    clearance_m: float = 1.0,
    field_enu: npt.ArrayLike | None = None,
    terrain_height_at: Callable[[FloatArray], FloatArray] | None = None,
    margin_m: float = DEFAULT_MARGIN_M,
) -> tuple[Mission, Geofence]:
    """`mission` with its fence and rally points (see the module docstring); `depots_enu`
    (d, 3): home then the refill depots at flight height (the rally altitudes above home);
    `rally_alt_m`: home's rally altitude. FenceError when the fence could not hold the flight."""
    home = np.asarray(home_enu, dtype=np.float64)
    track = mission_track_enu(mission, origin, home_enu=home, terrain_height_at=terrain_height_at)
    depots = np.asarray(depots_enu, dtype=np.float64).reshape(-1, 3)
    keep = [depots[:, :2], home[None, :2]]
    if field_enu is not None:
        keep.append(np.asarray(field_enu, dtype=np.float64).reshape(-1, 2))
    fence = plan_geofence(
        track, keep_inside_xy=np.vstack(keep), obstacles=obstacles, clearance_m=clearance_m,
        margin_m=margin_m,
    )  # fmt: skip
    for name in fence.unfenced:
        log.info("building %s is flown over: no exclusion zone for it", name)
    places = [np.array([home[0], home[1], rally_alt_m])]
    places += [np.array([d[0], d[1], max(float(d[2] - home[2]), 1.0)]) for d in depots[1:]]
    unique: list[FloatArray] = []
    for p in places:
        if all(float(np.hypot(*(p[:2] - q[:2]))) > 1.0 for q in unique):
            unique.append(p)
    rally = np.array(unique)
    fenced = dataclasses.replace(
        mission, fence=fence_items(fence, origin), rally=rally_items(rally, origin)
    )
    return fenced, fence


def ceiling_for(mission: Mission) -> float | None:
    """FENCE_ALT_MAX for `mission` (m above home): its highest item plus the planner's margin
    (planner.fence), None when an item's altitude is terrain-relative or unknown."""
    top = 0.0
    for item in mission.items:
        if item.command not in _FLOWN or not item.has_position:
            continue
        if item.frame in _TERRAIN or not math.isfinite(item.alt_m):
            return None
        top = max(top, item.alt_m - mission.home_alt_m if item.frame in _AMSL else item.alt_m)
    return max(top + DEFAULT_ALT_MARGIN_M, MIN_ALT_MAX_M)
