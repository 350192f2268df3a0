"""The SITL's flight logic: the ArduCopter-like mission executor and the RTL / LAND modes.

A mixin of sim.sitl_autopilot.Autopilot (which owns the state it reads: the flight model, the
mission lists, the mode and the telemetry). Navigation items take time and are checked every
step (reached within the acceptance radius, then the hold time); DO items run at once, in a
chain, between them. Spray commands switch the model's pump, so the tank drains while on.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, geodetic_to_enu
from sim.mission_server import MISSION, MissionServer, StoredItem
from sim.sitl_model import FlightModel

if TYPE_CHECKING:
    from collections.abc import Callable

    from sim.sitl_autopilot import AutopilotConfig
    from sim.sitl_telemetry import Telemetry

__all__ = ["FlightExecutor"]

R = mavlink
AUTO, RTL, LAND = 3, 6, 9


class FlightExecutor:
    """Mission execution and the RTL/LAND modes (mixed into Autopilot)."""

    model: FlightModel
    home: GeoOrigin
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

    @property
    def t_s(self) -> float:
        """Simulated time (s); it keeps running when a lost flight model stops its own clock."""
        return max(float(self.model.t_s), self._clock_s)

    def statustext(self, text: str, severity: int = R.MAV_SEVERITY_INFO) -> None:
        raise NotImplementedError

    def _disarm(self, why: str) -> None:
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
        enu = geodetic_to_enu(self.home, item.lat_deg, item.lon_deg, self.home.alt_m)
        x, y = float(enu[0]), float(enu[1])
        if item.frame in (0, 5):
            up = item.z - self.home.alt_m
        elif item.frame in (10, 11):
            up = self.ground_at(x, y) + item.z
        else:
            up = item.z
        return np.array([x, y, up])

    # -- flight -------------------------------------------------------------------------------
    def _goto(self, target: np.ndarray) -> None:
        self._target_enu = np.asarray(target, dtype=float)
        self.model.set_position_target(self._target_enu, speed_m_s=self.speed_m_s)

    def _hold_here(self) -> None:
        if not self.model.landed:
            self._goto(np.asarray(self.model.pos_enu, dtype=float).copy())

    def _run_mode(self) -> None:
        if not self.model.armed:
            # a flight model that disarms itself on touchdown ends the landing here
            if self.mode == AUTO and self._item_phase == "landing" and self.model.landed:
                self._run_mission()
            return
        if self.mode in (LAND, RTL) and self.model.landed and self._rtl_phase != "climb":
            self._disarm("landed")
            self._rtl_phase = ""
            return
        if self.mode == RTL:
            self._run_rtl()
        elif self.mode == AUTO:
            self._run_mission()

    def _run_rtl(self) -> None:
        pos = np.asarray(self.model.pos_enu, dtype=float)
        alt = max(self.config.rtl_alt_m, float(pos[2]))
        target = self._target_enu  # set by the "climb" phase's _goto before "rising"
        if self._rtl_phase == "climb":
            self._goto(np.array([pos[0], pos[1], alt]))
            self._rtl_phase = "rising"
        elif self._rtl_phase == "rising" and target is not None and abs(pos[2] - target[2]) < 0.5:
            self._goto(np.array([0.0, 0.0, target[2]]))
            self._rtl_phase = "home"
        elif self._rtl_phase == "home" and math.hypot(pos[0], pos[1]) < self.config.acceptance_m:
            if not self._slow():
                return
            self.model.land()
            self._rtl_phase = "landing"
        elif self._rtl_phase == "":
            self._rtl_phase = "climb"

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
        self._hold_here()

    def _begin(self, item: StoredItem) -> bool:
        """Start an item; True when it takes time (navigation), False when it is done."""
        cmd = item.command
        pos = np.asarray(self.model.pos_enu, dtype=float)
        if cmd == R.MAV_CMD_NAV_TAKEOFF:
            up = item.z if item.frame not in (0, 5) else item.z - self.home.alt_m
            if item.frame in (10, 11):
                up = self.ground_at(pos[0], pos[1]) + item.z
            self._goto(np.array([pos[0], pos[1], up]))
            self._item_phase = "climb"
            return True
        if cmd in (R.MAV_CMD_NAV_WAYPOINT, R.MAV_CMD_NAV_LOITER_TIME):
            target = self.item_enu(item)
            self._goto(target if target is not None else pos.copy())
            self._item_phase = "goto"
            return True
        if cmd == R.MAV_CMD_NAV_LAND:
            target = self.item_enu(item)
            if target is not None:
                self._goto(np.array([target[0], target[1], pos[2]]))
                self._item_phase = "goto_land"
            else:
                self.model.land()
                self._item_phase = "landing"
            return True
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            alt = max(self.config.rtl_alt_m, float(pos[2]))
            self._goto(np.array([pos[0], pos[1], alt]))
            self._item_phase = "rtl_climb"
            return True
        self._do(item)
        return False

    def _do(self, item: StoredItem) -> None:
        cmd, cfg = item.command, self.config
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:
            if math.isfinite(item.param2) and item.param2 > 0.0:
                self.speed_m_s = item.param2
                if self._target_enu is not None:
                    self._goto(self._target_enu)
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
            radius = item.param2 if math.isfinite(item.param2) and item.param2 > 0 else None
            radius = radius or self.config.acceptance_m
            if float(np.linalg.norm(pos - target)) <= radius:
                hold = item.param1 if math.isfinite(item.param1) and item.param1 > 0 else 0.0
                self._hold_until_s = self.t_s + hold
                self._item_phase = "hold"
        elif phase == "hold":
            if self.t_s >= self._hold_until_s:
                self._advance()
        elif phase == "goto_land":
            if math.hypot(*(pos[:2] - target[:2])) <= self.config.acceptance_m and self._slow():
                self.model.land()
                self._item_phase = "landing"
        elif phase == "landing":
            if self.model.landed and self.current_seq + 1 < len(items):
                # A NAV_LAND inside the mission is a refill stop (the planner's refill mode
                # "land"): stay armed on the ground while the tank is refilled, then go on with
                # the next item (its NAV_TAKEOFF), as ArduCopter does with a landing mid-mission.
                self._reached(self.current_seq)
                self.current_seq += 1
                self.model.arm()
                self._goto(np.asarray(self.model.pos_enu, dtype=float).copy())  # ends the landing
                refill = getattr(self.model, "refill_tank", None)
                if callable(refill):
                    refill()
                self.statustext("Landed for refill")
                self._hold_until_s = self.t_s + self.config.refill_wait_s
                self._item_phase = "refill"
            elif self.model.landed:
                self._reached(self.current_seq)
                self.current_seq += 1
                self._item_phase = "idle"
                if self.model.armed:
                    self._disarm("landed")
                else:
                    self.statustext("Disarming motors (landed)")
                self._finish_after_landing()
        elif phase == "refill":
            if self.t_s >= self._hold_until_s:
                self.statustext("Refilled, taking off")
                self._start_item()
        elif phase == "rtl_climb" and abs(pos[2] - target[2]) <= 0.5:
            self._goto(np.array([0.0, 0.0, target[2]]))
            self._item_phase = "goto_land"

    def _finish_after_landing(self) -> None:
        if self.current_seq >= len(self._items()):
            self.mission_state = R.MISSION_STATE_COMPLETE
            self.statustext("Mission complete")
        self.telemetry.mission_current_now()

    def _advance(self) -> None:
        self._reached(self.current_seq)
        self.current_seq += 1
        self._start_item()
