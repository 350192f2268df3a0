"""Judging a flight from its telemetry: the log, the planned polyline, the safety limits.

`Recorder` turns telemetry messages (GLOBAL_POSITION_INT, ATTITUDE, HEARTBEAT, BATTERY_STATUS,
MISSION_ITEM_REACHED, MISSION_CURRENT, STATUSTEXT) into a `FlightLog` in the ENU frame of the
terrain; `judge` measures it against the mission (cross-track error to the planned polyline
between the first and the last waypoint, clearance above the terrain and obstacles) with
sim.metrics' geometry, and lists what broke a `ValidationLimits` limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.errors import GcsError
from gcs.mission.items import Mission
from planner.geo import geodetic_to_enu
from planner.terrain import Terrain

__all__ = ["FlightLog", "Recorder", "ValidationLimits", "judge", "nav_seqs", "planned_enu"]

FloatArray = npt.NDArray[np.float64]
_NAV_POSITIONED = (16, 19, 21)  # items whose position the vehicle flies to
_AUTO = 3  # ArduCopter's AUTO custom mode


@dataclass(frozen=True, slots=True, kw_only=True)
class ValidationLimits:
    """The safety limits a validated flight must stay within (metres, percent)."""

    max_cross_track_m: float = 3.0
    min_terrain_clearance_m: float = 1.0
    min_obstacle_clearance_m: float = 0.5
    min_battery_left_pct: float = 15.0

    def __post_init__(self) -> None:
        for name in ("max_cross_track_m", "min_terrain_clearance_m", "min_obstacle_clearance_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) >= 0.0):
                raise GcsError(f"validation limit {name} must be a number >= 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightLog:
    """Telemetry of the flight: k position rows, m attitude rows (simulated seconds, ENU)."""

    t_s: FloatArray  # (k,)
    pos_enu: FloatArray  # (k, 3)
    agl_m: FloatArray  # (k,) height above the DEM
    att_t_s: FloatArray  # (m,)
    euler_rad: FloatArray  # (m, 3)
    reached: tuple[tuple[int, float], ...]  # (seq, t_s) of MISSION_ITEM_REACHED
    planned_enu: FloatArray  # (n, 3) the mission's positioned nav items, ENU
    statustext: tuple[str, ...] = ()
    speed_m_s: FloatArray = field(default_factory=lambda: np.zeros(0))  # (k,) ground speed
    battery_t_s: FloatArray = field(default_factory=lambda: np.zeros(0))  # (b,)
    battery_pct: FloatArray = field(default_factory=lambda: np.zeros(0))  # (b,) remaining
    # (seq, t_s) of the items the vehicle moved past in AUTO (MISSION_CURRENT went beyond them):
    # done, whether or not their MISSION_ITEM_REACHED arrived (it is sent once; on a loaded
    # machine a datagram of a fast simulation can be lost even on loopback)
    passed: tuple[tuple[int, float], ...] = ()

    def cross_track_m(self) -> FloatArray:
        """(k,) 3-D distance of each position row to the planned path (m)."""
        if len(self.planned_enu) < 2 or not len(self.pos_enu):
            return np.zeros(len(self.pos_enu))
        return _distance_to_polyline(self.pos_enu, self.planned_enu)


def planned_enu(mission: Mission, terrain: Terrain) -> FloatArray:
    """ENU (n, 3) of the positioned navigation items, altitudes resolved per frame."""
    rows = []
    origin = terrain.origin
    for item in mission.items:
        if item.command not in _NAV_POSITIONED or not item.has_position:
            continue
        if item.lat_deg == 0.0 and item.lon_deg == 0.0:
            continue
        enu = geodetic_to_enu(origin, item.lat_deg, item.lon_deg, origin.alt_m)
        x, y = float(enu[0]), float(enu[1])
        if item.frame in (0, 5):
            up = item.alt_m - origin.alt_m
        elif item.frame in (10, 11):
            up = float(terrain.height_at(np.array([x, y]))) + item.alt_m
        else:
            up = item.alt_m
        if item.command == 21:
            up = float(terrain.height_at(np.array([x, y])))
        rows.append((x, y, up))
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def nav_seqs(mission: Mission) -> list[int]:
    """Wire seqs (ArduPilot: home at 0) of the positioned navigation items."""
    return [
        seq
        for seq, item in enumerate(mission.items, start=1)
        if item.command in _NAV_POSITIONED and item.has_position
        and not (item.lat_deg == 0.0 and item.lon_deg == 0.0)
    ]  # fmt: skip


def final_land_seq(mission: Mission) -> int | None:
    """The wire seq of the mission's last item when it is a NAV_LAND (a mission split for the
    vehicle's storage ends so), else None."""
    items = mission.items
    if not items or items[-1].command != 21:  # MAV_CMD_NAV_LAND
        return None
    return len(items) - (0 if mission.firmware == "ardupilot" else 1)


class Recorder:
    """Collects telemetry rows from messages."""

    def __init__(self, terrain: Terrain, *, final_land_seq: int | None = None) -> None:
        """`final_land_seq`: the wire seq of a NAV_LAND that ends the mission. ArduCopter
        (ModeAuto::verify_land) disarms there and sends no MISSION_ITEM_REACHED; landing on it
        is recorded as reaching it (`landed_last`)."""
        self.terrain = terrain
        self.final_land_seq = final_land_seq
        self.on_final_land = False  # that item became current while armed
        self.landed_last = False  # and the vehicle then disarmed: the mission is done
        self.pos: list[tuple[float, float, float, float]] = []  # t, lat, lon, alt AMSL
        self.speed: list[float] = []  # ground speed (m/s) of each position row
        self.battery: list[tuple[float, float]] = []  # t, remaining %
        self.att: list[tuple[float, float, float, float]] = []
        self.reached: list[tuple[int, float]] = []
        self._reached_seqs: set[int] = set()
        self.passed: list[tuple[int, float]] = []  # FlightLog.passed
        self._current = -1  # the highest item current in AUTO while armed
        self.mode = -1
        self.texts: list[str] = []
        self.t_s = 0.0
        self.armed = False
        self.was_armed = False
        self.emergency = False
        self.battery_pct: float | None = None
        self.energy_wh: float | None = None
        self.mission_state = 0

    def feed(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "GLOBAL_POSITION_INT":
            self.t_s = msg.time_boot_ms * 1e-3
            self.pos.append((self.t_s, msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3))
            self.speed.append(math.hypot(msg.vx, msg.vy) * 1e-2)
        elif kind == "ATTITUDE":
            self.att.append((msg.time_boot_ms * 1e-3, msg.roll, msg.pitch, msg.yaw))
        elif kind == "HEARTBEAT" and msg.get_srcComponent() == 1 and msg.type != 6:
            self.armed = bool(msg.base_mode & 128)
            self.mode = int(msg.custom_mode)
            self.was_armed |= self.armed
            if self.on_final_land and not self.armed and not self.landed_last:
                self.landed_last = True
                assert self.final_land_seq is not None
                self.reached.append((self.final_land_seq, self.t_s))
            self.emergency |= msg.system_status == 6  # MAV_STATE_EMERGENCY
        elif kind == "MISSION_ITEM_REACHED":
            if int(msg.seq) not in self._reached_seqs:
                self._reached_seqs.add(int(msg.seq))
                self.reached.append((int(msg.seq), self.t_s))
        elif kind == "MISSION_CURRENT":
            self.mission_state = int(msg.mission_state)
            seq = int(msg.seq)
            if self.armed and self.mode == _AUTO and seq > self._current:
                if self._current >= 0:  # every item from the last current one up to seq is done
                    self.passed += [(s, self.t_s) for s in range(self._current, seq)]
                self._current = seq
            if self.armed and self.final_land_seq is not None and msg.seq == self.final_land_seq:
                self.on_final_land = True
        elif kind == "BATTERY_STATUS":
            self.battery_pct = float(msg.battery_remaining)
            if msg.battery_remaining >= 0:
                self.battery.append((self.t_s, self.battery_pct))
            self.energy_wh = msg.energy_consumed / 36.0 if msg.energy_consumed >= 0 else None
        elif kind == "STATUSTEXT":
            self.texts.append(str(msg.text))
            self.emergency |= int(msg.severity) == 0  # MAV_SEVERITY_EMERGENCY

    def flight(self, planned: FloatArray) -> FlightLog:
        rows = np.array(self.pos, dtype=np.float64).reshape(-1, 4)
        origin = self.terrain.origin
        enu = geodetic_to_enu(origin, rows[:, 1], rows[:, 2], rows[:, 3]).reshape(-1, 3)
        ground = self.terrain.height_at(enu[:, :2]) if len(enu) else np.zeros(0)
        att = np.array(self.att, dtype=np.float64).reshape(-1, 4)
        bat = np.array(self.battery, dtype=np.float64).reshape(-1, 2)
        return FlightLog(
            t_s=rows[:, 0], pos_enu=enu, agl_m=enu[:, 2] - ground, att_t_s=att[:, 0],
            euler_rad=att[:, 1:], reached=tuple(self.reached), planned_enu=planned,
            statustext=tuple(self.texts), speed_m_s=np.array(self.speed, dtype=np.float64),
            battery_t_s=bat[:, 0], battery_pct=bat[:, 1], passed=tuple(self.passed),
        )  # fmt: skip


def _distance_to_polyline(points: FloatArray, line: FloatArray) -> FloatArray:
    from sim.metrics import distance_to_polyline

    return distance_to_polyline(points, line)


_REFILL_RADIUS_M = 2.5


def _refill_points_xy(mission: Mission, terrain: Terrain) -> list[FloatArray]:
    """ENU (x, y) of the NAV_LAND items: the refill stops, and a landing that ends the mission
    (its descent is planned too)."""
    items = mission.items
    points = []
    for item in items:
        if item.command == 21 and item.has_position:
            enu = geodetic_to_enu(terrain.origin, item.lat_deg, item.lon_deg, terrain.origin.alt_m)
            points.append(np.asarray(enu[:2], dtype=np.float64))
    return points


def judge(
    flight: FlightLog,
    mission: Mission,
    *,
    solid: Any,
    terrain: Terrain,
    limits: ValidationLimits,
) -> tuple[dict[str, Any], list[str]]:
    nav = nav_seqs(mission)
    reached_t = dict(flight.passed) | dict(flight.reached)  # the vehicle's own word first
    t = flight.t_s
    mission_rows = np.zeros(len(t), dtype=bool)
    if nav and nav[0] in reached_t:
        end = reached_t.get(nav[-1], math.inf)
        mission_rows = (t >= reached_t[nav[0]]) & (t <= end)
    pos = flight.pos_enu
    # Touching down at a refill stop (a NAV_LAND before the end) is planned, not a loss of
    # clearance: the descent and climb over those points are left out of the terrain and
    # cross-track checks.
    refill_xy = _refill_points_xy(mission, terrain)
    near_refill = np.zeros(len(t), dtype=bool)
    for xy in refill_xy:
        near_refill |= np.hypot(pos[:, 0] - xy[0], pos[:, 1] - xy[1]) < _REFILL_RADIUS_M
    judged = mission_rows & ~near_refill
    xt = (
        _distance_to_polyline(pos[judged], flight.planned_enu)
        if np.any(judged) and len(flight.planned_enu)
        else np.zeros(0)
    )
    agl = flight.agl_m[judged]
    airborne = flight.agl_m > 0.3
    obstacle = None
    if solid is not None and np.any(airborne):
        from sim.metrics import min_obstacle_clearance_m

        obstacle = min_obstacle_clearance_m(pos[airborne], solid, terrain)
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1) if len(pos) > 1 else np.zeros(0)
    flying_t = t[airborne]
    report: dict[str, Any] = {
        "waypoints_reached": sum(1 for seq in nav if seq in reached_t),
        "waypoints_total": len(nav),
        "flight_time_s": round(float(flying_t[-1] - flying_t[0]), 3) if len(flying_t) else 0.0,
        "distance_m": round(float(np.sum(steps)), 3),
        "max_cross_track_m": round(float(np.max(xt)), 3) if len(xt) else None,
        "rms_cross_track_m": round(float(np.sqrt(np.mean(xt**2))), 3) if len(xt) else None,
        "min_terrain_clearance_m": round(float(np.nanmin(agl)), 3) if len(agl) else None,
        "min_obstacle_clearance_m": None if obstacle is None else round(obstacle, 3),
    }
    problems = []
    if report["waypoints_reached"] < report["waypoints_total"]:
        problems.append(
            f"only {report['waypoints_reached']} of {report['waypoints_total']} waypoints reached"
        )
    xt_max = report["max_cross_track_m"]
    if xt_max is not None and xt_max > limits.max_cross_track_m:
        problems.append(f"cross-track error {xt_max:.2f} m > {limits.max_cross_track_m:g} m")
    clear = report["min_terrain_clearance_m"]
    if clear is not None and clear < limits.min_terrain_clearance_m:
        problems.append(f"terrain clearance {clear:.2f} m < {limits.min_terrain_clearance_m:g} m")
    if obstacle is not None and obstacle < limits.min_obstacle_clearance_m:
        problems.append(
            f"obstacle clearance {obstacle:.2f} m < {limits.min_obstacle_clearance_m:g} m"
        )
    return report, problems
