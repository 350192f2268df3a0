"""The SITL's flight logic: ArduCopter's mission executor and the RTL / LAND / holding modes.

A mixin of sim.sitl_autopilot.Autopilot (which owns the state it reads: the flight model, the
mission lists, the mode, the parameters and the telemetry). Navigation items take time and are
checked every step (reached within WPNAV_RADIUS, then the hold time); DO items run at once, in
a chain, between them. Spray commands switch the model's pump, so the tank drains while on.

ArduCopter behaviours reproduced here (ArduCopter/mode_auto.cpp, motors.cpp, AP_Mission.cpp):

- NAV_TAKEOFF aims at max(target, current altitude (+1 m when landed)) (`takeoff_start`), so a
  takeoff entered in the air completes at once instead of descending.
- A NAV_LAND that touches down disarms and leaves the mission at that item (`verify_land`),
  unless MIS_OPTIONS bit 2 (ContinueAfterLand) is set and the next navigation command is a
  takeoff (`AP_Mission::continue_after_land_check_for_takeoff`); then the mission goes on. The
  SITL then stands `refill_wait_s` on the ground (the crew refilling the tank) before it.
- A mission that ends in the air holds there; one that ends on the ground disarms
  (`exit_mission`). Every disarm resets the mission to its first item (AP_Arming_Copter::disarm).
- LAND and RTL disarm at touchdown; any other landed, armed, idle state disarms after
  DISARM_DELAY seconds (`Copter::auto_disarm_check`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, geodetic_to_enu
from sim.mission_server import MISSION, MissionServer, StoredItem
from sim.sitl_model import FlightModel
from sim.sitl_modes import Mode

if TYPE_CHECKING:
    from collections.abc import Callable

    from sim.sitl_autopilot import AutopilotConfig
    from sim.sitl_telemetry import Telemetry

__all__ = ["FlightExecutor"]

R = mavlink
_CONTINUE_AFTER_LAND = 1 << 2  # MIS_OPTIONS bit (AP_Mission::Option::CONTINUE_AFTER_LAND)
_TAKEOFFS = frozenset({22, 84, 24})  # NAV_TAKEOFF, NAV_VTOL_TAKEOFF, NAV_TAKEOFF_LOCAL
_SKIPPABLE = frozenset({93})  # NAV_DELAY (AP_Mission::is_takeoff_next)
_NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands at or below it are navigation commands


class FlightExecutor:
    """Mission execution and the RTL/LAND/holding modes (mixed into Autopilot)."""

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
    _rtl_phase: str
    _clock_s: float
    _armed: bool
    _idle_since_s: float | None
    climb_override_m_s: float | None = None  # DO_CHANGE_SPEED types 2/3 until the mode changes
    descent_override_m_s: float | None = None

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
    def _goto(self, target: np.ndarray) -> None:
        self._target_enu = np.asarray(target, dtype=float)
        self._vertical_limits(landing=False)
        self.model.set_position_target(self._target_enu, speed_m_s=self.speed_m_s)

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
        home_xy = self.home_enu[:2]
        if self._rtl_phase == "climb":
            if self.model.landed:  # RTL on the ground stays there (auto-disarm follows)
                self._rtl_phase = "ground"
                return
            self._goto(np.array([pos[0], pos[1], max(self.home_enu[2] + self.rtl_alt_m, pos[2])]))
            self._rtl_phase = "rising"
        elif self._rtl_phase == "rising" and target is not None and abs(pos[2] - target[2]) < 0.5:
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

    def _items(self) -> tuple[StoredItem, ...]:
        return self.server.lists[MISSION]

    def _start_item(self) -> None:
        """Begin executing `current_seq` (non-navigation items run at once, in a chain)."""
        items = self._items()
        for _ in range(len(items) + 1):
            if self.current_seq >= len(items):
                self._finish_mission()
                return
            self.mission_state = R.MISSION_STATE_ACTIVE
            item = items[self.current_seq]
            if self._begin(item):
                self.telemetry.mission_current_now()
                return
            self._reached(self.current_seq)
            self.current_seq += 1

    def _finish_mission(self) -> None:
        if self.mission_state != R.MISSION_STATE_COMPLETE:
            self.mission_state = R.MISSION_STATE_COMPLETE
            self.statustext("Mission complete")
            self.telemetry.mission_current_now()
        self._item_phase = "idle"
        if self.model.landed and self._armed:
            self._disarm("mission complete")  # ModeAuto::exit_mission on the ground
        else:
            self._hold_here()

    def starts_with_takeoff(self, seq: int) -> bool:
        """AP_Mission::is_takeoff_next: the next navigation command from `seq` is a takeoff
        (DO items skipped, NAV_DELAY passed over, at most 16 navigation commands looked at)."""
        navs = [i.command for i in self._items()[max(seq, 1) :] if i.command <= _NAV_LAST]
        for command in navs[:16]:
            if command in _TAKEOFFS:
                return True
            if command not in _SKIPPABLE:
                return False
        return False

    def _continue_after_land(self) -> bool:
        options = int(self.param("MIS_OPTIONS", float(self.config.mission_options)))
        return bool(options & _CONTINUE_AFTER_LAND) and self.starts_with_takeoff(
            self.current_seq + 1
        )

    def _begin(self, item: StoredItem) -> bool:
        """Start an item; True when it takes time (navigation), False when it is done."""
        cmd = item.command
        pos = np.asarray(self.model.pos_enu, dtype=float)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            up = self.up_m(item.frame, item.z, float(pos[0]), float(pos[1]))
            lowest = float(pos[2]) + (1.0 if self.model.landed else 0.0)
            self._goto(np.array([pos[0], pos[1], max(up, lowest)]))
            self._item_phase = "climb"
            return True
        if cmd in (R.MAV_CMD_NAV_WAYPOINT, R.MAV_CMD_NAV_LOITER_TIME):
            target = self.item_enu(item)
            self._goto(target if target is not None else pos.copy())
            self._item_phase = "goto"
            return True
        if cmd == R.MAV_CMD_NAV_DELAY:
            wait = item.param1 if math.isfinite(item.param1) and item.param1 > 0 else 0.0
            self._hold_until_s = self.t_s + wait
            self._hold_here()
            self._item_phase = "hold"
            return True
        if cmd == R.MAV_CMD_NAV_LAND:
            target = self.item_enu(item)
            if target is not None:
                self._goto(np.array([target[0], target[1], pos[2]]))
                self._item_phase = "goto_land"
            else:
                self._land_here()
                self._item_phase = "landing"
            return True
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:  # ModeAuto::rtl_start: RTL's own speed
            self.speed_m_s = self.rtl_speed_m_s
            alt = max(self.home_enu[2] + self.rtl_alt_m, float(pos[2]))
            self._goto(np.array([pos[0], pos[1], alt]))
            self._item_phase = "rtl_climb"
            return True
        self._do(item)
        return False

    def change_speed(self, speed_type: int, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: type 0/1 horizontal, 2 climb, 3 descent (Mode::set_speed_*)."""
        if speed_type in (0, 1):
            self.speed_m_s = speed_m_s
            if self._target_enu is not None and self._armed and not self.model.landed:
                self._goto(self._target_enu)
        elif speed_type == 2:
            self.climb_override_m_s = speed_m_s
        elif speed_type == 3:
            self.descent_override_m_s = speed_m_s

    def _do(self, item: StoredItem) -> None:
        cmd, cfg = item.command, self.config
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:  # ModeAuto::do_change_speed
            if math.isfinite(item.param2) and item.param2 > 0.0 and math.isfinite(item.param1):
                self.change_speed(int(item.param1), item.param2)
        elif cmd == R.MAV_CMD_DO_SPRAYER:
            self._spray(item.param1 >= 0.5)
        elif cmd == R.MAV_CMD_DO_SET_SERVO and int(item.param1) == cfg.spray_servo:
            self._spray(item.param2 > 1500.0)
        elif cmd == R.MAV_CMD_DO_SET_RELAY and int(item.param1) == cfg.spray_relay:
            self._spray(item.param2 >= 0.5)

    def _spray(self, on: bool) -> None:
        self.model.set_spray(on, rate_l_s=self.config.spray_rate_l_s)
        self.statustext("Sprayer on" if on else "Sprayer off")

    def _reached(self, seq: int) -> None:
        self.reached.append(seq)
        self._outbox.append(self.mav.mission_item_reached_encode(seq))

    def _run_mission(self) -> None:
        items = self._items()
        if self.current_seq >= len(items) or self._item_phase == "idle":
            return
        item = items[self.current_seq]
        pos = np.asarray(self.model.pos_enu, dtype=float)
        target = self._target_enu if self._target_enu is not None else pos
        phase = self._item_phase
        if phase == "climb":
            if abs(pos[2] - target[2]) <= self.config.takeoff_tolerance_m:
                self._advance()
        elif phase == "goto":
            if float(np.linalg.norm(pos - target)) <= self.wp_radius_m:
                hold = item.param1 if math.isfinite(item.param1) and item.param1 > 0 else 0.0
                self._hold_until_s = self.t_s + hold
                self._item_phase = "hold"
        elif phase == "hold":
            if self.t_s >= self._hold_until_s:
                self._advance()
        elif phase == "goto_land":
            if math.hypot(*(pos[:2] - target[:2])) <= self.wp_radius_m and self._slow():
                self._land_here()
                self._item_phase = "landing"
        elif phase == "landing":
            self._vertical_limits(landing=True)
            if self.model.landed:
                self._touched_down()
        elif phase == "refill":
            if self.t_s >= self._hold_until_s:
                self.statustext("Refilled, taking off")
                self._start_item()
        elif phase == "rtl_climb" and abs(pos[2] - target[2]) <= 0.5:
            self._goto(np.array([self.home_enu[0], self.home_enu[1], target[2]]))
            self._item_phase = "goto_land"

    def _touched_down(self) -> None:
        """A mission NAV_LAND (or RTL) reached the ground (ModeAuto::verify_land)."""
        items = self._items()
        is_rtl = items[self.current_seq].command == R.MAV_CMD_NAV_RETURN_TO_LAUNCH
        if not is_rtl and self._continue_after_land():
            # ContinueAfterLand: the motors stay armed and the mission goes on with the
            # takeoff; the SITL stands still for the refill first (a ground crew).
            self._reached(self.current_seq)
            self.current_seq += 1
            if not self.model.armed:
                self.model.arm()
            self._armed = True
            self._goto(np.asarray(self.model.pos_enu, dtype=float).copy())  # ends the landing
            refill = getattr(self.model, "refill_tank", None)
            if callable(refill):
                refill()
            self.statustext("Landed for refill")
            self._hold_until_s = self.t_s + self.config.refill_wait_s
            self._item_phase = "refill"
            self.telemetry.mission_current_now()
        elif is_rtl:
            # verify_RTL completes on the ground; the mission ends there and disarms
            self._reached(self.current_seq)
            self.current_seq += 1
            self._item_phase = "idle"
            self._finish_mission()  # on the ground: disarms (exit_mission)
        else:
            # verify_land: disarm and stay at this NAV_LAND (no MISSION_ITEM_REACHED)
            self._item_phase = "idle"
            self._disarm("landed")

    def _advance(self) -> None:
        self._reached(self.current_seq)
        self.current_seq += 1
        self._start_item()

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
        if self.mission_state != R.MISSION_STATE_COMPLETE:
            self.current_seq = 1  # (a completed mission keeps reporting its last item)
        self.statustext(f"Disarming motors ({why})")
        self.telemetry.mission_current_now()
