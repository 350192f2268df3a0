"""The SITL's flight logic: frames, the parameters it flies by, RTL / LAND, auto-disarm.

The base of sim.sitl.autopilot.Autopilot's mixins (the Autopilot owns the state read here: the
flight model, the mission lists, the mode, the parameters and the telemetry); the AUTO mission
executor is sim.sitl.mission_exec. ArduCopter behaviours (ArduCopter/motors.cpp, mode_rtl.cpp,
mode_land.cpp, AP_Arming_Copter.cpp):

- LAND and RTL disarm at touchdown; any other landed, armed, idle state disarms after
  DISARM_DELAY seconds (`Copter::auto_disarm_check`); 0 never.
- RTL climbs to max(RTL_ALT above home, current altitude), flies home at RTL_SPEED (WPNAV_SPEED
  when 0) and lands; entered on the ground it stays there.
- Every disarm resets the mission (AP_Arming_Copter::disarm): MISSION_CURRENT reports 0 and the
  next AUTO start begins at the first item.
- Climb and descent speeds come from WPNAV_SPEED_UP / WPNAV_SPEED_DN; a landing descends at
  LAND_SPEED below LAND_ALT_LOW, for models that expose those speeds (the kinematic one).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, geodetic_to_enu
from sim.sitl.fence import FenceMonitor, enforce_fence, rtl_return
from sim.sitl.mission_server import MissionServer, StoredItem
from sim.sitl.model import FlightModel
from sim.sitl.modes import Mode

if TYPE_CHECKING:
    from collections.abc import Callable

    from sim.sitl.autopilot import AutopilotConfig
    from sim.sitl.telemetry import Telemetry

__all__ = ["FlightExecutor"]

R = mavlink


class FlightExecutor:
    """Frames, flight primitives, RTL/LAND, auto-disarm (the base of Autopilot's mixins)."""

    model: FlightModel
    origin: GeoOrigin
    home: GeoOrigin
    home_enu: np.ndarray
    config: AutopilotConfig
    ground_m: Callable[[float, float], float] | None
    server: MissionServer
    telemetry: Telemetry
    mav: Any
    mode: int
    speed_m_s: float
    current_seq: int
    mission_state: int
    reached: list[int]
    _outbox: list[Any]
    _item_phase: str
    _hold_until_s: float
    _target_enu: np.ndarray | None
    _next_enu: np.ndarray | None = None  # a fast waypoint's next position (flown through)
    _rtl_phase: str
    _clock_s: float
    _armed: bool
    _idle_since_s: float | None
    climb_override_m_s: float | None = None  # DO_CHANGE_SPEED types 2/3 until the mode changes
    descent_override_m_s: float | None = None
    fence_monitor: FenceMonitor | None = None  # sim.sitl.fence: breach state
    _rtl_dest_xy: np.ndarray | None = None  # home or the rally point RTL flies to

    @property
    def t_s(self) -> float:
        """Simulated time (s); it keeps running when a lost flight model stops its own clock."""
        return max(float(self.model.t_s), self._clock_s)

    def statustext(self, text: str, severity: int = R.MAV_SEVERITY_INFO) -> None:
        raise NotImplementedError

    def param(self, name: str, default: float) -> float:
        raise NotImplementedError

    def ground_at(self, x_m: float, y_m: float) -> float:
        if self.ground_m is None:
            return 0.0
        h = float(self.ground_m(x_m, y_m))
        return h if math.isfinite(h) else 0.0

    def item_enu(self, item: StoredItem) -> np.ndarray | None:
        """The ENU target of a positioned item (None when it has no position: x = y = 0)."""
        if item.x == 0 and item.y == 0:
            return None
        enu = geodetic_to_enu(self.origin, item.lat_deg, item.lon_deg, self.origin.alt_m)
        x, y = float(enu[0]), float(enu[1])
        return np.array([x, y, self.up_m(item.frame, item.z, x, y)])

    def up_m(self, frame: int, z: float, x_m: float, y_m: float) -> float:
        """ENU up of altitude `z` in MAV_FRAME `frame` at (x, y)."""
        if frame in (0, 5):
            return z - self.origin.alt_m
        if frame in (10, 11):
            return self.ground_at(x_m, y_m) + z
        return z + float(self.home_enu[2])

    # -- parameters the simulation uses (ArduPilot units converted) ---------------------------
    @property
    def wp_speed_m_s(self) -> float:
        return max(self.param("WPNAV_SPEED", self.config.cruise_speed_m_s * 100.0) / 100.0, 0.2)

    @property
    def wp_radius_m(self) -> float:
        return max(self.param("WPNAV_RADIUS", self.config.acceptance_m * 100.0) / 100.0, 0.05)

    @property
    def rtl_speed_m_s(self) -> float:
        """RTL_SPEED, or WPNAV_SPEED when 0 (ModeRTL::init: wp_and_spline_init(rtl_speed))."""
        speed = self.param("RTL_SPEED", 0.0) / 100.0
        return speed if speed > 0.0 else self.wp_speed_m_s

    @property
    def rtl_alt_m(self) -> float:
        return self.param("RTL_ALT", self.config.rtl_alt_m * 100.0) / 100.0

    def _vertical_limits(self, landing: bool) -> None:
        """Climb and descent speeds of a model that has them (WPNAV_SPEED_UP/DN; below
        LAND_ALT_LOW a landing descends at LAND_SPEED, as ArduCopter's land controller)."""
        model: Any = self.model
        if hasattr(model, "climb_m_s"):
            up = self.climb_override_m_s or self.param("WPNAV_SPEED_UP", 250.0) / 100.0
            model.climb_m_s = max(up, 0.1)
        if hasattr(model, "descent_m_s"):
            down = self.descent_override_m_s or self.param("WPNAV_SPEED_DN", 150.0) / 100.0
            if landing:
                high = self.param("LAND_SPEED_HIGH", 0.0) / 100.0
                down = high if high > 0.0 else down
                if self._agl_m() <= self.param("LAND_ALT_LOW", 1000.0) / 100.0:
                    down = self.param("LAND_SPEED", 50.0) / 100.0
            model.descent_m_s = max(down, 0.1)

    def _agl_m(self) -> float:
        pos = self.model.pos_enu
        return float(pos[2]) - self.ground_at(float(pos[0]), float(pos[1]))

    # -- flight -------------------------------------------------------------------------------
    def _goto(self, target: np.ndarray, *, next_enu: np.ndarray | None = None) -> None:
        """Fly to `target` and hold there, or with `next_enu` turn towards it at `target`
        without stopping (a fast waypoint, AC_WPNav::set_wp_destination_next)."""
        self._target_enu = np.asarray(target, dtype=float)
        self._next_enu = None if next_enu is None else np.asarray(next_enu, dtype=float)
        self._vertical_limits(landing=False)
        if self._next_enu is None:
            self.model.set_position_target(self._target_enu, speed_m_s=self.speed_m_s)
        else:
            self.model.set_position_target(
                self._target_enu, speed_m_s=self.speed_m_s, next_enu=self._next_enu,
                radius_m=self.wp_radius_m,
            )  # fmt: skip

    def _land_here(self) -> None:
        self._vertical_limits(landing=True)
        self.model.land()

    def _hold_here(self, *, brake_m_s2: float | None = None) -> None:
        """Hold at the stopping point (the position reached decelerating at `brake_m_s2`;
        here when None), as ArduCopter's loiter/brake/guided-stop controllers do."""
        if self.model.landed:
            return
        pos = np.asarray(self.model.pos_enu, dtype=float).copy()
        if brake_m_s2 is not None and brake_m_s2 > 0.0:
            vel = np.asarray(self.model.vel_enu, dtype=float)
            pos[:2] += vel[:2] * float(np.hypot(*vel[:2])) / (2.0 * brake_m_s2)
        self._goto(pos)

    def _run_mode(self) -> None:
        enforce_fence(self)  # Copter::fence_check (may switch to RTL / LAND)
        in_mission_landing = self.mode == Mode.AUTO and self._item_phase == "landing"
        if self._armed and not self.model.armed and not in_mission_landing:
            # the flight model cut its motors on touchdown (the 6-DoF model's landing path)
            self._disarmed("landed")
            return
        if not self._armed:
            return
        if self.mode == Mode.LAND or (self.mode == Mode.RTL and self._rtl_phase == "landing"):
            self._vertical_limits(landing=True)
            if self.model.landed:
                self._disarm("landed")
                return
        if self.mode == Mode.RTL:
            self._run_rtl()
        elif self.mode == Mode.AUTO:
            self._run_mission()
        self._auto_disarm_check()

    def _auto_disarm_check(self) -> None:
        """Disarm after DISARM_DELAY s landed with the motors idle (Copter::auto_disarm_check)."""
        delay = self.param("DISARM_DELAY", 10.0)
        target = self._target_enu
        climbing = target is not None and target[2] > self.model.pos_enu[2] + 0.3
        idle = self.model.landed and not climbing and self._item_phase != "refill"
        if not self._armed or delay <= 0.0 or not idle:
            self._idle_since_s = None
            return
        if self._idle_since_s is None:
            self._idle_since_s = self.t_s
        elif self.t_s - self._idle_since_s >= min(delay, 127.0):
            self._disarm("disarm delay")

    def _run_rtl(self) -> None:
        pos = np.asarray(self.model.pos_enu, dtype=float)
        target = self._target_enu  # set by the "climb" phase's _goto before "rising"
        if self._rtl_phase == "climb":
            if self.model.landed:  # RTL on the ground stays there (auto-disarm follows)
                self._rtl_phase = "ground"
                return
            self._rtl_dest_xy, return_up = rtl_return(self)  # home or a rally point
            self._goto(np.array([pos[0], pos[1], return_up]))
            self._rtl_phase = "rising"
            return
        home_xy = self.home_enu[:2] if self._rtl_dest_xy is None else self._rtl_dest_xy
        if self._rtl_phase == "rising" and target is not None and abs(pos[2] - target[2]) < 0.5:
            self._goto(np.array([home_xy[0], home_xy[1], target[2]]))
            self._rtl_phase = "home"
        elif self._rtl_phase == "home" and math.hypot(*(pos[:2] - home_xy)) < self.wp_radius_m:
            if not self._slow():
                return
            self._land_here()
            self._rtl_phase = "landing"

    def _slow(self) -> bool:
        vel = np.asarray(self.model.vel_enu, dtype=float)
        return math.hypot(float(vel[0]), float(vel[1])) < 0.5

    def _run_mission(self) -> None:
        raise NotImplementedError  # sim.sitl.mission_exec.MissionExecutor

    # -- arming state -------------------------------------------------------------------------
    def _disarm(self, why: str) -> None:
        if self.model.armed:
            self.model.disarm()
        self._disarmed(why)

    def _disarmed(self, why: str) -> None:
        """Bookkeeping of a disarm: the mission goes back to its first item (mission.reset)."""
        self._armed = False
        self._idle_since_s = None
        self._rtl_phase = ""
        self._item_phase = "idle"
        self._target_enu = None
        self.current_seq = 0  # mission.reset(): no item loaded, MISSION_CURRENT reports 0
        self.statustext(f"Disarming motors ({why})")
        self.telemetry.mission_current_now()
