"""The SITL's geofence and rally points, enforced as ArduCopter does.

Read from ArduPilot's AC_Fence.cpp (`check`, `check_fence_alt_max`, `check_fence_circle`,
`check_fence_polygon`, `record_breach`, `get_breach_distance`, `print_fence_message`),
AC_PolyFence_loader (`breached`: outside an inclusion polygon or circle, inside an exclusion
one), ArduCopter/fence.cpp (`Copter::fence_check`) and AP_Rally (`find_nearest_rally_point`,
`calc_best_rally_or_home_location`, AP_Rally_Copter::is_valid):

- FENCE_ENABLE = 1 enables the FENCE_TYPE fences but the floor (bit 0 max altitude above home,
  bit 1 a FENCE_RADIUS circle around home, bit 2 the uploaded polygons and circles); the
  polygon fence exists only with a fence list uploaded.
- A fence is breached at or beyond its line (FENCE_MARGIN only warns, and lowers the RTL
  altitude under the ceiling). The altitude and circle fences re-trigger 20 m further on
  (their "backup" fences); the polygon fence triggers once until the vehicle is back inside.
- On a new breach while armed: "<names> fence breached" (NOTICE); landed: disarm; more than
  100 m outside: LAND; else by FENCE_ACTION: 0 report only, 1 RTL (LAND if RTL fails), 2 LAND,
  3 SmartRTL / RTL / LAND, 4 BRAKE / LAND, 5 SmartRTL / LAND (no SmartRTL here: it fails).
  All breaches gone: "Fence breach cleared".
- SYS_STATUS's MAV_SYS_STATUS_GEOFENCE is unhealthy while breached; FENCE_STATUS is sent at
  each new breach.
- RTL flies to the nearest rally point (inside the fence when one is enabled) unless one is
  farther than RALLY_LIMIT_KM, or home is nearer and RALLY_INCL_HOME = 1.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Union

import numpy as np
import numpy.typing as npt

from planner.geo import GeoOrigin, geodetic_to_enu
from sim.sitl.mission_storage import FENCE, RALLY, StoredItem

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

__all__ = [
    "ACTION_LAND",
    "ACTION_REPORT",
    "ACTION_RTL",
    "ALT_MAX",
    "CIRCLE",
    "POLYGON",
    "FenceAreas",
    "FenceMonitor",
    "enforce_fence",
    "fence_areas",
    "fence_names",
    "fence_prearm_failure",
    "geofence_unhealthy",
    "rally_destination",
    "rtl_return",
]

log = logging.getLogger(__name__)

ALT_MAX, CIRCLE, POLYGON, ALT_MIN = 1, 2, 4, 8  # AC_FENCE_TYPE_* bits
ACTION_REPORT, ACTION_RTL, ACTION_LAND, ACTION_SMART_RTL, ACTION_BRAKE, ACTION_SMART_LAND = range(6)
GIVE_UP_DISTANCE_M = 100.0  # AC_FENCE_GIVE_UP_DISTANCE
BACKUP_DISTANCE_M = 20.0  # AC_FENCE_ALT_MAX_BACKUP_DISTANCE, ..._CIRCLE_RADIUS_BACKUP_DISTANCE
CHECK_INTERVAL_S = 0.04  # Copter::fence_run_checks: 25 Hz
_NAMES = ("Max Alt", "Circle", "Polygon", "Min Alt")
_INCL_POLY, _EXCL_POLY, _INCL_CIRCLE, _EXCL_CIRCLE = 5001, 5002, 5003, 5004
FloatArray = npt.NDArray[np.float64]
_NOTICE = 5  # MAV_SEVERITY_NOTICE
XY = Union["Sequence[float]", FloatArray]


def fence_names(fences: int) -> str:
    """AC_Fence::get_fence_names: "Polygon fence", "Max Alt and Polygon fences"."""
    names = [name for bit, name in enumerate(_NAMES) if fences & (1 << bit)]
    if not names:
        return ""
    text = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
    return text + (" fences" if len(names) > 1 else " fence")


@dataclass(frozen=True, slots=True)
class FenceAreas:
    """The uploaded fence in the ENU frame: polygon rings (k, 2) and circles (x, y, r)."""

    inclusions: tuple[FloatArray, ...] = ()
    exclusions: tuple[FloatArray, ...] = ()
    inclusion_circles: tuple[tuple[float, float, float], ...] = ()
    exclusion_circles: tuple[tuple[float, float, float], ...] = ()

    @property
    def empty(self) -> bool:
        return not (self.inclusions or self.exclusions or self.inclusion_circles
                    or self.exclusion_circles)  # fmt: skip

    def breach_distance(self, xy: XY, *, union: bool = False) -> float:
        """How far (m) `xy` is outside the allowed area (> 0 breached, <= 0 inside by that
        much). Inclusions are intersected (FENCE_OPTIONS bit 1: united)."""
        p = np.asarray(xy, dtype=np.float64)[:2]
        outside: list[float] = []
        for ring in self.inclusions:
            d = _edge_distance(ring, p)
            outside.append(-d if _inside(ring, p) else d)
        for cx, cy, r in self.inclusion_circles:
            outside.append(math.hypot(p[0] - cx, p[1] - cy) - r)
        worst = (min(outside) if union else max(outside)) if outside else -math.inf
        for ring in self.exclusions:
            d = _edge_distance(ring, p)
            worst = max(worst, d if _inside(ring, p) else -d)
        for cx, cy, r in self.exclusion_circles:
            worst = max(worst, r - math.hypot(p[0] - cx, p[1] - cy))
        return worst

    def contains(self, xy: XY, *, union: bool = False) -> bool:
        return self.breach_distance(xy, union=union) <= 0.0


def _inside(ring: FloatArray, p: FloatArray) -> bool:
    a, b = ring, np.roll(ring, -1, axis=0)
    straddles = (a[:, 1] > p[1]) != (b[:, 1] > p[1])
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (p[1] - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    return bool(np.count_nonzero(straddles & (p[0] < x_cross)) % 2)


def _edge_distance(ring: FloatArray, p: FloatArray) -> float:
    a, b = ring, np.roll(ring, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab),
                                                               1e-12), 0.0, 1.0)  # fmt: skip
    nearest = a + t[:, None] * ab
    return float(np.min(np.hypot(*(p - nearest).T)))


def fence_areas(items: Sequence[StoredItem], origin: GeoOrigin) -> FenceAreas:
    """The fence list as stored (vertex runs of MAV_CMD 5001/5002 whose param1 is the vertex
    count, circles 5003/5004 with param1 the radius) in `origin`'s ENU frame; a malformed run
    is skipped with a warning (AC_PolyFence_loader refuses to load it)."""
    inclusions: list[FloatArray] = []
    exclusions: list[FloatArray] = []
    circles_in: list[tuple[float, float, float]] = []
    circles_out: list[tuple[float, float, float]] = []
    k = 0
    while k < len(items):
        item = items[k]
        enu = geodetic_to_enu(origin, item.lat_deg, item.lon_deg, origin.alt_m)
        if item.command in (_INCL_CIRCLE, _EXCL_CIRCLE):
            circle = (float(enu[0]), float(enu[1]), float(item.param1))
            (circles_in if item.command == _INCL_CIRCLE else circles_out).append(circle)
            k += 1
            continue
        if item.command not in (_INCL_POLY, _EXCL_POLY):
            log.warning("fence item %d: command %d is not a fence", k, item.command)
            k += 1
            continue
        count = int(item.param1)
        run = items[k : k + count]
        if count < 3 or len(run) != count or any(i.command != item.command for i in run):
            log.warning("fence item %d: polygon of %d vertices is incomplete", k, count)
            k += max(count, 1)
            continue
        lat = np.array([i.lat_deg for i in run])
        lon = np.array([i.lon_deg for i in run])
        ring = geodetic_to_enu(origin, lat, lon, np.full(count, origin.alt_m))[:, :2]
        (inclusions if item.command == _INCL_POLY else exclusions).append(ring)
        k += count
    return FenceAreas(tuple(inclusions), tuple(exclusions), tuple(circles_in),
                      tuple(circles_out))  # fmt: skip


class FenceMonitor:
    """The breach state of one vehicle (AC_Fence's): `check` returns the new breaches."""

    def __init__(self) -> None:
        self.breaches = 0
        self.breach_count = 0
        self.breach_time_ms = 0
        self.last_distance_m = 0.0
        self._alt_backup_m = 0.0
        self._circle_backup_m = 0.0
        self._next_check_s = 0.0
        self._areas_key: object = None
        self._areas = FenceAreas()

    def areas(self, items: Sequence[StoredItem], origin: GeoOrigin) -> FenceAreas:
        key = (id(items), len(items), origin)
        if key != self._areas_key:
            self._areas = fence_areas(items, origin)
            self._areas_key = key
        return self._areas

    def due(self, t_s: float) -> bool:
        if t_s + 1e-9 < self._next_check_s:
            return False
        self._next_check_s = t_s + CHECK_INTERVAL_S
        return True

    def check(
        self, *, enabled_fences: int, rel_alt_m: float, xy: XY, home_xy: XY, alt_max_m: float,
        radius_m: float, areas: FenceAreas, union: bool, t_ms: int,
    ) -> int:  # fmt: skip
        """New breaches (a bitmask) at this position; `breaches` keeps all current ones."""
        self.breaches &= enabled_fences
        new = 0
        distances: dict[int, float] = {}
        if enabled_fences & ALT_MAX:
            distances[ALT_MAX] = rel_alt_m - alt_max_m
            if rel_alt_m >= alt_max_m:
                if not self.breaches & ALT_MAX or (
                    self._alt_backup_m and rel_alt_m >= self._alt_backup_m
                ):
                    new |= ALT_MAX
                    self._alt_backup_m = rel_alt_m + BACKUP_DISTANCE_M
            elif self.breaches & ALT_MAX:
                self.breaches &= ~ALT_MAX
                self._alt_backup_m = 0.0
        if enabled_fences & CIRCLE:
            dist = math.hypot(xy[0] - home_xy[0], xy[1] - home_xy[1])
            distances[CIRCLE] = dist - radius_m
            if dist >= radius_m:
                if not self.breaches & CIRCLE or (
                    self._circle_backup_m and dist >= self._circle_backup_m
                ):
                    new |= CIRCLE
                    self._circle_backup_m = dist + BACKUP_DISTANCE_M
            elif self.breaches & CIRCLE:
                self.breaches &= ~CIRCLE
                self._circle_backup_m = 0.0
        if enabled_fences & POLYGON and not areas.empty:
            distance = areas.breach_distance(xy, union=union)
            distances[POLYGON] = distance
            if distance > 0.0:
                if not self.breaches & POLYGON:
                    new |= POLYGON
            else:
                self.breaches &= ~POLYGON
        else:
            self.breaches &= ~POLYGON
        if new:
            if not self.breaches:
                self.breach_time_ms = t_ms
            self.breach_count = min(self.breach_count + 1, 65500)
            self.breaches |= new
            self.last_distance_m = max(distances[b] for b in distances if new & b)
        return new

    def fence_status(self, mav: object) -> object:
        """FENCE_STATUS: breached, count, type (MAXALT / BOUNDARY), time of the breach."""
        kind = 0  # FENCE_BREACH_NONE
        if self.breaches & ALT_MAX:
            kind = 3  # FENCE_BREACH_MAXALT
        if self.breaches & (CIRCLE | POLYGON):
            kind = 4  # FENCE_BREACH_BOUNDARY
        encode: Callable[..., object] = mav.fence_status_encode  # type: ignore[attr-defined]
        return encode(int(self.breaches != 0), self.breach_count, kind, self.breach_time_ms)


def rally_destination(
    xy: XY,
    home_xy: XY,
    rally_xy: Sequence[tuple[float, float, float]],
    *,
    limit_km: float,
    include_home: bool,
    valid: Callable[[tuple[float, float, float]], bool] | None = None,
) -> tuple[float, float, float] | None:
    """The rally point (x, y, alt above home) RTL flies to, or None for home."""
    best: tuple[float, float, float] | None = None
    best_d = -1.0
    for point in rally_xy:
        if valid is not None and not valid(point):
            continue
        d = math.hypot(point[0] - xy[0], point[1] - xy[1])
        if best_d < 0.0 or d < best_d:
            best, best_d = point, d
    if best is None or (limit_km > 0.0 and best_d > limit_km * 1000.0):
        return None
    if include_home and math.hypot(home_xy[0] - xy[0], home_xy[1] - xy[1]) <= best_d:
        return None
    return best


# -- the autopilot side (sim.sitl.flight calls these; `ap` is the sim.sitl.autopilot.Autopilot)
def enabled_fences(ap: Any) -> int:
    """AC_Fence::get_enabled_fences: FENCE_TYPE without the floor when FENCE_ENABLE, and the
    polygon only with a fence uploaded."""
    if ap.param("FENCE_ENABLE", 0.0) < 0.5:
        return 0
    fences = int(ap.param("FENCE_TYPE", 7.0)) & ~ALT_MIN
    if not ap.server.lists[FENCE]:
        fences &= ~POLYGON
    return fences


def _monitor(ap: Any) -> FenceMonitor:
    monitor = getattr(ap, "fence_monitor", None)
    if monitor is None:
        monitor = FenceMonitor()
        ap.fence_monitor = monitor
    return monitor


def enforce_fence(ap: Any) -> None:
    """Copter::fence_check: look for new breaches and act on them (at 25 Hz of sim time)."""
    monitor = _monitor(ap)
    if not monitor.due(float(ap.t_s)):
        return
    fences = enabled_fences(ap)
    if not fences and not monitor.breaches:
        return
    before = monitor.breaches
    pos = np.asarray(ap.model.pos_enu, dtype=float)
    areas = monitor.areas(ap.server.lists[FENCE], ap.origin)
    new = monitor.check(
        enabled_fences=fences, rel_alt_m=float(pos[2] - ap.home_enu[2]), xy=pos[:2],
        home_xy=ap.home_enu[:2], alt_max_m=ap.param("FENCE_ALT_MAX", 100.0),
        radius_m=ap.param("FENCE_RADIUS", 300.0), areas=areas,
        union=bool(int(ap.param("FENCE_OPTIONS", 0.0)) & 2), t_ms=int(ap.t_s * 1000.0),
    )  # fmt: skip
    if not ap._armed:
        return
    landed = bool(ap.model.landed)
    if new:
        ap._outbox.append(monitor.fence_status(ap.mav))
        if not landed:
            ap.statustext(f"{fence_names(new)} breached", _NOTICE)
        _act(ap, int(ap.param("FENCE_ACTION", 1.0)), monitor.last_distance_m, landed)
    elif before and not monitor.breaches and not landed:
        ap.statustext("Fence breach cleared", _NOTICE)


def _act(ap: Any, action: int, distance_m: float, landed: bool) -> None:
    from sim.sitl.modes import Mode

    if action == ACTION_REPORT:
        return
    if landed:
        ap._disarm("fence breach")
        return
    if distance_m > GIVE_UP_DISTANCE_M or action in (ACTION_LAND, ACTION_SMART_LAND):
        ap.set_mode(Mode.LAND)  # SmartRTL (5) does not exist here: its fallback, LAND
    elif action == ACTION_BRAKE:
        if not ap.set_mode(Mode.BRAKE):
            ap.set_mode(Mode.LAND)
    elif not ap.set_mode(Mode.RTL):  # 1, 3 (SmartRTL's fallback) and unknown actions
        ap.set_mode(Mode.LAND)


def geofence_unhealthy(ap: Any) -> bool:
    """AC_Fence::sys_status_failed: a fence is present and breached."""
    monitor = getattr(ap, "fence_monitor", None)
    return monitor is not None and monitor.breaches != 0


def rtl_return(ap: Any) -> tuple[np.ndarray, float]:
    """ModeRTL::compute_return_target: (x, y) of home or the best rally point, and the return
    altitude (ENU up): the rally point's or RTL_ALT above home, whichever is higher, under the
    ceiling minus FENCE_MARGIN when the altitude fence is on, never below the current one."""
    pos = np.asarray(ap.model.pos_enu, dtype=float)
    home = np.asarray(ap.home_enu, dtype=float)
    fences = enabled_fences(ap)
    areas = _monitor(ap).areas(ap.server.lists[FENCE], ap.origin)
    union = bool(int(ap.param("FENCE_OPTIONS", 0.0)) & 2)
    points = []
    for item in ap.server.lists[RALLY]:
        enu = geodetic_to_enu(ap.origin, item.lat_deg, item.lon_deg, ap.origin.alt_m)
        points.append((float(enu[0]), float(enu[1]), float(item.z)))

    def valid(point: tuple[float, float, float]) -> bool:  # AP_Rally_Copter::is_valid
        if fences & POLYGON and not areas.contains(point[:2], union=union):
            return False
        return not (fences & ALT_MAX and point[2] > ap.param("FENCE_ALT_MAX", 100.0))

    rally = rally_destination(
        pos[:2], home[:2], points, limit_km=ap.param("RALLY_LIMIT_KM", 0.3),
        include_home=ap.param("RALLY_INCL_HOME", 1.0) >= 0.5, valid=valid,
    )  # fmt: skip
    target_xy = home[:2].copy() if rally is None else np.array(rally[:2])
    target_rel = max(0.0, rally[2] if rally is not None else 0.0, float(ap.rtl_alt_m))
    if fences & ALT_MAX:
        ceiling = ap.param("FENCE_ALT_MAX", 100.0) - ap.param("FENCE_MARGIN", 2.0)
        target_rel = min(target_rel, ceiling)
    return target_xy, max(float(home[2]) + target_rel, float(pos[2]))


def fence_prearm_failure(ap: Any) -> str | None:
    """AC_Fence::pre_arm_check's answers (the text after "PreArm: "), None when it passes;
    the breach state is brought up to date first (Copter checks the fence while disarmed)."""
    if ap.param("FENCE_ENABLE", 0.0) < 0.5:
        return None
    configured = int(ap.param("FENCE_TYPE", 7.0))
    present = configured & (CIRCLE | ALT_MIN | ALT_MAX)
    if ap.server.lists[FENCE]:
        present |= configured & POLYGON
    if not present:
        return "Fences enabled, but none selected"
    margin = ap.param("FENCE_MARGIN", 2.0)
    if configured & CIRCLE and ap.param("FENCE_RADIUS", 300.0) < margin:
        return "Circle FENCE_MARGIN is greater than FENCE_RADIUS"
    alt_max, alt_min = ap.param("FENCE_ALT_MAX", 100.0), ap.param("FENCE_ALT_MIN", -10.0)
    if alt_max < 0.0:
        return "Invalid FENCE_ALT_MAX value"
    monitor = _monitor(ap)
    monitor._next_check_s = 0.0
    enforce_fence(ap)
    if monitor.breaches:
        return f"Vehicle breaching {fence_names(monitor.breaches)}"
    if margin < 0.0:
        return "Invalid FENCE_MARGIN value"
    if alt_max - alt_min <= 2.0 * margin:
        return "FENCE_MARGIN too big"
    return None
