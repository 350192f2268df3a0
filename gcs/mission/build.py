"""Turn a planned route (local ENU) into a spraying Mission (geodetic, MAV_CMD items).

Input: one `MissionLeg` per visited target, in visiting order. ENU "up" is metres relative to
the ground at home (the ENU origin), so it is already the MAV_FRAME_GLOBAL_RELATIVE_ALT
altitude when home is the origin.

Mission content, in order:

1. NAV_TAKEOFF to `takeoff_alt_m` over home, then DO_CHANGE_SPEED to `speed_m_s`;
2. per leg: the leg's path waypoints; a waypoint over the target (arrival, no hold); the spray
   ON item(s); the same waypoint again with hold = `hover_s`; the spray OFF item(s).
   (An autopilot runs DO_ items when the NAV item before them completes, so this ordering
   sprays during the hover and not on the way there.)
3. after a leg with `refill_after`: its `refill_path_enu` waypoints, a waypoint over the refill
   point, then either NAV_LAND + NAV_TAKEOFF (refill="land") or NAV_LOITER_TIME for
   `refill_time_s` (refill="loiter"), then DO_CHANGE_SPEED again;
4. the `return_path_enu` waypoints, then NAV_RETURN_TO_LAUNCH.

Altitudes: frame 3 "relative": height above home's ground; frame 0 "amsl": that plus
`home_ground_amsl_m`; frame 10 "terrain": height above the ground under the point
(terrain_height_at(xy) returns the ENU up of the ground). Heights are compared as geodetic
heights (enu_to_geodetic), which equals ENU up minus home's up near home and stays right
kilometres away, where the tangent plane rises d^2/2R above the ellipsoid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from gcs.errors import MissionError
from gcs.mission.items import (
    FIRMWARES,
    MavFrame,
    Mission,
    MissionItem,
    SprayAction,
    SprayTarget,
    spray_items,
    spray_on_indices,
)
from planner.geo import GeoOrigin, enu_to_geodetic

__all__ = ["AltFrame", "MissionLeg", "build_coverage_mission", "build_mission", "waypoint_items"]

FloatArray = npt.NDArray[np.float64]
AltFrame = Literal["relative", "amsl", "terrain"]
RefillMode = Literal["land", "loiter"]
TerrainHeightAt = Callable[[FloatArray], FloatArray]

_FRAMES: dict[str, int] = {
    "relative": MavFrame.GLOBAL_RELATIVE_ALT,
    "amsl": MavFrame.GLOBAL,
    "terrain": MavFrame.GLOBAL_TERRAIN_ALT,
}


def _points(value: npt.ArrayLike, name: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64)
    if arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise MissionError(f"{name} must be a (k, 3) array of ENU points, got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise MissionError(f"{name} holds NaN or infinite coordinates")
    arr.setflags(write=False)
    return arr


def _empty() -> FloatArray:
    return _points(np.zeros((0, 3)), "path")


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionLeg:
    """One visited target of a route.

    path_enu: (k, 3) ENU waypoints flown before the target (from the previous target, home or
        refill point; k may be 0), metres, up relative to home ground.
    target_enu: (3,) the spraying position over the target (already at spraying height).
    target_id: the plant's id (for logs and exports).
    hover_s: hold time over the target, seconds (the spray time).
    litres: dose sprayed there (bookkeeping; the pump rate sets the real amount).
    refill_after: fly to the refill point after this target.
    refill_path_enu: (m, 3) ENU waypoints from the target to the refill point (m may be 0).
    """

    path_enu: FloatArray
    target_enu: FloatArray
    target_id: str
    hover_s: float
    litres: float = 0.0
    refill_after: bool = False
    refill_path_enu: FloatArray = field(default_factory=_empty)

    def __post_init__(self) -> None:
        object.__setattr__(self, "path_enu", _points(self.path_enu, f"{self.target_id} path"))
        target = np.array(self.target_enu, dtype=np.float64)
        if target.shape != (3,) or not np.isfinite(target).all():
            raise MissionError(f"target {self.target_id}: position must be 3 finite ENU metres")
        target.setflags(write=False)
        object.__setattr__(self, "target_enu", target)
        object.__setattr__(
            self,
            "refill_path_enu",
            _points(self.refill_path_enu, f"{self.target_id} refill path"),
        )
        if not math.isfinite(self.hover_s) or self.hover_s < 0.0:
            raise MissionError(f"target {self.target_id}: hover time {self.hover_s} s is invalid")
        if not math.isfinite(self.litres) or self.litres < 0.0:
            raise MissionError(f"target {self.target_id}: dose {self.litres} L is invalid")


class _Writer:
    """Converts ENU points to items in one frame; collects the items."""

    def __init__(
        self,
        *,
        origin: GeoOrigin,
        frame: int,
        home: FloatArray,
        home_ground_amsl_m: float,
        terrain_height_at: TerrainHeightAt | None,
        acceptance_m: float,
    ) -> None:
        self.origin = origin
        self.frame = frame
        self.home_h_m = float(enu_to_geodetic(origin, home)[2])  # geodetic height, home ground
        self.home_ground_amsl_m = home_ground_amsl_m
        self.terrain_height_at = terrain_height_at
        self.acceptance_m = acceptance_m
        self.items: list[MissionItem] = []

    def geodetic(self, points: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(k, 3) ENU -> lat (k,), lon (k,), altitude (k,) in the writer's frame.

        Heights are compared as geodetic heights, so the Earth's curvature under the tangent
        plane (d^2 / 2R: 8 cm at 1 km) does not creep into the altitudes.
        """
        lat, lon, h = enu_to_geodetic(self.origin, points)
        if self.frame == MavFrame.GLOBAL_RELATIVE_ALT:
            return lat, lon, h - self.home_h_m
        if self.frame == MavFrame.GLOBAL:
            return lat, lon, h - self.home_h_m + self.home_ground_amsl_m
        assert self.terrain_height_at is not None
        ground_up = np.asarray(self.terrain_height_at(points[:, :2]), dtype=np.float64)
        bad = ~np.isfinite(ground_up)
        if bad.any():
            x, y = points[int(np.argmax(bad)), :2]
            raise MissionError(
                f"no terrain height at ENU ({x:.1f}, {y:.1f}) m for a terrain-frame waypoint"
            )
        ground = np.column_stack([points[:, :2], ground_up])
        return lat, lon, h - enu_to_geodetic(self.origin, ground)[2]

    def waypoints(self, points: FloatArray, *, hold_s: float = 0.0) -> None:
        if len(points) == 0:
            return
        lat, lon, alt = self.geodetic(points)
        for a, b, c in zip(lat, lon, alt, strict=True):
            self.items.append(
                MissionItem.waypoint(
                    float(a),
                    float(b),
                    float(c),
                    hold_s=hold_s,
                    acceptance_m=self.acceptance_m,
                    frame=self.frame,
                )
            )

    def point(self, enu: FloatArray) -> tuple[float, float, float]:
        lat, lon, alt = self.geodetic(enu.reshape(1, 3))
        return float(lat[0]), float(lon[0]), float(alt[0])


def waypoint_items(
    points_enu: npt.ArrayLike,
    *,
    origin: GeoOrigin,
    frame: int,
    home_ground_amsl_m: float,
    terrain_height_at: TerrainHeightAt | None = None,
    acceptance_m: float = 0.5,
    home_enu: npt.ArrayLike = (0.0, 0.0, 0.0),
) -> list[MissionItem]:
    """NAV_WAYPOINT items (no hold) through `points_enu` (k, 3), altitudes in `frame` (3
    relative, 0 AMSL, 10 terrain) as build_mission writes them."""
    if frame not in _FRAMES.values():
        raise MissionError(f"cannot write waypoints in frame {frame}: use 0, 3 or 10")
    if frame == MavFrame.GLOBAL_TERRAIN_ALT and terrain_height_at is None:
        raise MissionError("terrain-frame altitudes need the terrain (terrain_height_at)")
    writer = _Writer(
        origin=origin, frame=frame, home=np.asarray(home_enu, dtype=np.float64),
        home_ground_amsl_m=home_ground_amsl_m, terrain_height_at=terrain_height_at,
        acceptance_m=acceptance_m,
    )  # fmt: skip
    pts = np.asarray(points_enu, dtype=np.float64).reshape(-1, 3)
    writer.waypoints(_points(pts, "waypoints") if len(pts) else pts)
    return writer.items


@dataclass(frozen=True, slots=True, kw_only=True)
class _Build:
    """A validated start of a mission: the writer, spray items and the take-off helper."""

    writer: _Writer
    frame: int
    spray_on: tuple[MissionItem, ...]
    spray_off: tuple[MissionItem, ...]
    home: FloatArray
    home_air: FloatArray
    speed_m_s: float

    def takeoff(self, over: FloatArray) -> None:
        lat, lon, alt = self.writer.point(over)
        self.writer.items.append(
            MissionItem.takeoff(alt, lat_deg=lat, lon_deg=lon, frame=self.frame)
        )
        self.writer.items.append(MissionItem.change_speed(self.speed_m_s))


def _start(
    *,
    origin: GeoOrigin,
    home_ground_amsl_m: float,
    takeoff_alt_m: float,
    speed_m_s: float,
    spray_action: SprayAction,
    alt_frame: AltFrame,
    terrain_height_at: TerrainHeightAt | None,
    firmware: str,
    home_enu: npt.ArrayLike,
    acceptance_m: float,
    servo: int,
    pwm_on: int,
    pwm_off: int,
    relay: int,
) -> _Build:
    if alt_frame not in _FRAMES:
        raise MissionError(f"unknown altitude frame {alt_frame!r}: use relative, amsl or terrain")
    if alt_frame == "terrain" and terrain_height_at is None:
        raise MissionError("terrain-frame altitudes need the terrain (terrain_height_at)")
    if firmware not in FIRMWARES:
        raise MissionError(f"unknown firmware {firmware!r}: use one of {FIRMWARES}")
    if firmware == "px4" and spray_action in ("sprayer", "relay"):
        raise MissionError(
            "PX4 runs neither DO_SPRAYER (216) nor DO_SET_RELAY (181) in missions "
            "(mavlink_mission.cpp refuses them): use the 'servo' spray action"
        )
    if firmware == "px4" and alt_frame == "terrain":
        raise MissionError(
            "PX4 missions do not take terrain-frame altitudes (MAV_FRAME 10 is refused): "
            "use relative or amsl"
        )
    if not math.isfinite(takeoff_alt_m) or takeoff_alt_m <= 0.0:
        raise MissionError(f"take-off altitude {takeoff_alt_m} m must be positive")
    if not math.isfinite(speed_m_s) or speed_m_s <= 0.0:
        raise MissionError(f"speed {speed_m_s} m/s must be positive")
    if not math.isfinite(home_ground_amsl_m):
        raise MissionError(f"home ground altitude {home_ground_amsl_m} m is not a number")
    home = np.array(home_enu, dtype=np.float64)
    if home.shape != (3,) or not np.isfinite(home).all():
        raise MissionError("home_enu must be 3 finite ENU metres")
    frame = _FRAMES[alt_frame]
    writer = _Writer(
        origin=origin,
        frame=frame,
        home=home,
        home_ground_amsl_m=float(home_ground_amsl_m),
        terrain_height_at=terrain_height_at,
        acceptance_m=acceptance_m,
    )
    kw = {"servo": servo, "pwm_on": pwm_on, "pwm_off": pwm_off, "relay": relay}
    return _Build(
        writer=writer,
        frame=frame,
        spray_on=spray_items(spray_action, True, **kw),
        spray_off=spray_items(spray_action, False, **kw),
        home=home,
        home_air=home + np.array([0.0, 0.0, takeoff_alt_m]),
        speed_m_s=speed_m_s,
    )


def _finish(
    b: _Build,
    *,
    home_ground_amsl_m: float,
    firmware: str,
    vehicle_type: int,
    spray_targets: tuple[SprayTarget, ...] = (),
) -> Mission:
    home_lat, home_lon, _ = enu_to_geodetic(b.writer.origin, b.home)
    return Mission(
        spray_targets=spray_targets,
        items=tuple(b.writer.items),
        home_lat_deg=float(home_lat),
        home_lon_deg=float(home_lon),
        home_alt_m=float(home_ground_amsl_m),
        firmware=firmware,
        vehicle_type=vehicle_type,
        cruise_speed_m_s=b.speed_m_s,
        hover_speed_m_s=b.speed_m_s,
    )


def build_mission(
    *,
    origin: GeoOrigin,
    home_ground_amsl_m: float,
    legs: Sequence[MissionLeg],
    takeoff_alt_m: float,
    speed_m_s: float,
    spray_action: SprayAction = "sprayer",
    alt_frame: AltFrame = "relative",
    terrain_height_at: TerrainHeightAt | None = None,
    firmware: str = "ardupilot",
    home_enu: npt.ArrayLike = (0.0, 0.0, 0.0),
    refill: RefillMode = "land",
    refill_enu: npt.ArrayLike | None = None,
    refill_time_s: float = 60.0,
    return_path_enu: npt.ArrayLike | None = None,
    acceptance_m: float = 0.5,
    servo: int = 9,
    pwm_on: int = 1900,
    pwm_off: int = 1100,
    relay: int = 0,
    vehicle_type: int = 2,
) -> Mission:
    """The spraying Mission for `legs` (see the module docstring for its content).

    home_enu: (3,) the launch point on the ground in ENU (default the origin).
    refill_enu: (3,) the waypoint over the refill point; default `takeoff_alt_m` over home.
    return_path_enu: (k, 3) waypoints flown after the last target, before RTL.
    refill: "land" (NAV_LAND then a new NAV_TAKEOFF) or "loiter" (NAV_LOITER_TIME).
    terrain_height_at: xy (k, 2) -> (k,) ENU up of the ground; needed for alt_frame="terrain".
    """
    if refill not in ("land", "loiter"):
        raise MissionError(f"unknown refill mode {refill!r}: use 'land' or 'loiter'")
    b = _start(
        origin=origin,
        home_ground_amsl_m=home_ground_amsl_m,
        takeoff_alt_m=takeoff_alt_m,
        speed_m_s=speed_m_s,
        spray_action=spray_action,
        alt_frame=alt_frame,
        terrain_height_at=terrain_height_at,
        firmware=firmware,
        home_enu=home_enu,
        acceptance_m=acceptance_m,
        servo=servo,
        pwm_on=pwm_on,
        pwm_off=pwm_off,
        relay=relay,
    )
    if not legs:
        raise MissionError("the route visits no target: nothing to spray")
    w, frame = b.writer, b.frame
    refill_point = (
        b.home_air
        if refill_enu is None
        else _points(np.asarray(refill_enu, dtype=np.float64)[np.newaxis], "refill point")[0]
    )
    b.takeoff(b.home_air)
    for leg in legs:
        w.waypoints(leg.path_enu)
        w.waypoints(leg.target_enu.reshape(1, 3))
        w.items.extend(b.spray_on)
        w.waypoints(leg.target_enu.reshape(1, 3), hold_s=leg.hover_s)
        w.items.extend(b.spray_off)
        if leg.refill_after:
            w.waypoints(leg.refill_path_enu)
            w.waypoints(refill_point.reshape(1, 3))
            lat, lon, alt = w.point(refill_point)
            if refill == "land":
                # Autopilots descend to the ground whatever the altitude; QGC writes 0 relative.
                land_frame = frame if frame == MavFrame.GLOBAL_TERRAIN_ALT else _FRAMES["relative"]
                w.items.append(MissionItem.land(lat, lon, 0.0, frame=land_frame))
                b.takeoff(refill_point)
            else:
                w.items.append(MissionItem.loiter_time(refill_time_s, lat, lon, alt, frame=frame))
    if return_path_enu is not None:
        w.waypoints(_points(return_path_enu, "return path"))
    w.items.append(MissionItem.return_to_launch())
    targets = tuple(SprayTarget(target_id=leg.target_id, litres=leg.litres) for leg in legs)
    one_on = len(spray_on_indices(b.spray_on)) == 1  # else the items do not say which is which
    return _finish(
        b, home_ground_amsl_m=home_ground_amsl_m, firmware=firmware, vehicle_type=vehicle_type,
        spray_targets=targets if one_on else (),
    )  # fmt: skip


def build_coverage_mission(
    *,
    origin: GeoOrigin,
    home_ground_amsl_m: float,
    passes: Sequence[tuple[npt.ArrayLike, bool]],
    takeoff_alt_m: float,
    speed_m_s: float,
    spray_action: SprayAction = "sprayer",
    alt_frame: AltFrame = "relative",
    terrain_height_at: TerrainHeightAt | None = None,
    firmware: str = "ardupilot",
    home_enu: npt.ArrayLike = (0.0, 0.0, 0.0),
    acceptance_m: float = 0.5,
    servo: int = 9,
    pwm_on: int = 1900,
    pwm_off: int = 1100,
    relay: int = 0,
    vehicle_type: int = 2,
) -> Mission:
    """A coverage Mission: `passes` is the flown polyline in pieces, (path_enu (k, 3) from the
    end of the previous piece, spraying?). Spray on at the start of a spraying piece, off at
    its end; takeoff first, return to launch last."""
    b = _start(
        origin=origin,
        home_ground_amsl_m=home_ground_amsl_m,
        takeoff_alt_m=takeoff_alt_m,
        speed_m_s=speed_m_s,
        spray_action=spray_action,
        alt_frame=alt_frame,
        terrain_height_at=terrain_height_at,
        firmware=firmware,
        home_enu=home_enu,
        acceptance_m=acceptance_m,
        servo=servo,
        pwm_on=pwm_on,
        pwm_off=pwm_off,
        relay=relay,
    )
    if not any(spray for _, spray in passes):
        raise MissionError("the coverage route has no lane: nothing to spray")
    b.takeoff(b.home_air)
    for k, (path, spray) in enumerate(passes):
        pts = _points(path, f"pass {k + 1}")
        if spray:
            b.writer.items.extend(b.spray_on)
        b.writer.waypoints(pts[1:])
        if spray:
            b.writer.items.extend(b.spray_off)
    b.writer.items.append(MissionItem.return_to_launch())
    return _finish(
        b, home_ground_amsl_m=home_ground_amsl_m, firmware=firmware, vehicle_type=vehicle_type
    )
