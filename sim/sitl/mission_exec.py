"""ArduCopter's AUTO mission executor for the SITL (a mixin of sim.sitl.autopilot.Autopilot).

Navigation items take time and are checked every step (reached within WPNAV_RADIUS, then the
hold time); DO items run at once, in a chain, between them. Spray commands switch the model's
pump, so the tank drains while on. ArduCopter behaviours (ArduCopter/mode_auto.cpp,
libraries/AP_Mission/AP_Mission.cpp):

- NAV_TAKEOFF aims at max(target, current altitude (+1 m when landed)) (`takeoff_start`), so a
  takeoff entered in the air completes at once instead of descending.
- A NAV_LAND that touches down disarms and leaves the mission at that item (`verify_land`),
  unless MIS_OPTIONS bit 2 (ContinueAfterLand) is set and the next navigation command is a
  takeoff (`AP_Mission::continue_after_land_check_for_takeoff`); then the mission goes on. The
  SITL then stands `refill_wait_s` on the ground (the crew refilling the tank) before it.
- A mission that ends in the air holds there; one that ends on the ground disarms
  (`exit_mission`); the mission RTL item flies RTL's path (`rtl_start`: to home or the best
  rally point, as RTL mode does) and completes on the ground (`verify_RTL`).
- NAV_DELAY holds for param1 seconds; DO_CHANGE_SPEED types 0/1 (horizontal), 2 (climb),
  3 (descent).
- Fast waypoints (ModeAuto::set_next_wp, AC_WPNav::set_wp_destination_next): a NAV_WAYPOINT
  without a hold time whose next navigation command is a waypoint or a loiter is not stopped
  at: the vehicle turns the corner towards the next position (at the corner speed of
  sim.guidance.corner_speed_m_s for WPNAV_RADIUS) and the item is reached once the corner is
  turned, with no radius check (AC_WPNav::advance_wp_target_along_track). Any other waypoint is
  reached once the vehicle has all but stopped within WPNAV_RADIUS (the S-curve finished), and
  held for its hold time from then.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.guidance import ARRIVE_M, ARRIVE_M_S
from sim.sitl.fence import rtl_return
from sim.sitl.flight import FlightExecutor
from sim.sitl.mission_server import MISSION, StoredItem
from sim.sitl.sprayer import SprayEvent

__all__ = ["MissionExecutor"]

R = mavlink
_CONTINUE_AFTER_LAND = 1 << 2  # MIS_OPTIONS bit (AP_Mission::Option::CONTINUE_AFTER_LAND)
_TAKEOFFS = frozenset({22, 84, 24})  # NAV_TAKEOFF, NAV_VTOL_TAKEOFF, NAV_TAKEOFF_LOCAL
_SKIPPABLE = frozenset({93})  # NAV_DELAY (AP_Mission::is_takeoff_next)
_NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands at or below it are navigation commands
_FLY_THROUGH_TO = frozenset({16, 17, 19})  # NAV_WAYPOINT, LOITER_UNLIM, LOITER_TIME


class MissionExecutor(FlightExecutor):
    """AUTO: runs the stored mission item by item (mixed into Autopilot)."""

    spray_log: list[SprayEvent]
    position_geodetic: Callable[[], tuple[float, float, float]]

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
            target = target if target is not None else pos.copy()
            nxt = self._next_destination(item, target) if cmd == R.MAV_CMD_NAV_WAYPOINT else None
            self._goto(target, next_enu=nxt)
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
        if cmd == R.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            # ModeAuto::rtl_start runs ModeRTL's path: its speed, and its return target
            # (compute_return_target: home or the best rally point, at the return altitude)
            self.speed_m_s = self.rtl_speed_m_s
            self._rtl_dest_xy, return_up = rtl_return(self)
            self._goto(np.array([pos[0], pos[1], return_up]))
            self._item_phase = "rtl_climb"
            return True
        self._do(item)
        return False

    def _arrived(self, dist_m: float) -> bool:
        """AC_WPNav::advance_wp_target_along_track: a waypoint that is stopped at is reached
        once its S-curve has finished (the target has arrived and stopped) and the vehicle is
        within WPNAV_RADIUS. The models here fly to the destination itself, so "finished" is the
        vehicle all but stopped there (sim.guidance.ARRIVE_M, ARRIVE_M_S)."""
        speed = float(np.linalg.norm(np.asarray(self.model.vel_enu, dtype=float)))
        return speed < ARRIVE_M_S or dist_m < ARRIVE_M

    def _next_destination(self, item: StoredItem, target: np.ndarray) -> np.ndarray | None:
        """Where the vehicle flies after `item` without stopping (ModeAuto::set_next_wp): the
        next navigation command's position when `item` has no hold time and that command is a
        waypoint or a loiter at another place; else None."""
        if math.isfinite(item.param1) and item.param1 > 0:
            return None
        items = self._items()
        for later in items[self.current_seq + 1 :]:
            if later.command > _NAV_LAST:
                continue
            if later.command not in _FLY_THROUGH_TO:
                return None
            there = self.item_enu(later)
            if there is None or float(np.linalg.norm(there - target)) <= 1e-3:
                return None  # the same place: no corner to turn, the vehicle stops there
            return there
        return None

    def change_speed(self, speed_type: int, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: type 0/1 horizontal, 2 climb, 3 descent (Mode::set_speed_*)."""
        if speed_type in (0, 1):
            self.speed_m_s = speed_m_s
            if self._target_enu is not None and self._armed and not self.model.landed:
                self._goto(self._target_enu, next_enu=self._next_enu)
        elif speed_type == 2:
            self.climb_override_m_s = speed_m_s
        elif speed_type == 3:
            self.descent_override_m_s = speed_m_s

    def _do(self, item: StoredItem) -> None:
        cmd, cfg = item.command, self.config
        if cmd == R.MAV_CMD_DO_CHANGE_SPEED:  # ModeAuto::do_change_speed
            if math.isfinite(item.param2) and item.param2 > 0.0 and math.isfinite(item.param1):
                self.change_speed(int(item.param1), item.param2)
        elif cmd == R.MAV_CMD_DO_SPRAYER:  # AC_Sprayer::run: never on while SPRAY_ENABLE 0
            self._spray(item.param1 >= 0.5 and self.param("SPRAY_ENABLE", 1.0) != 0.0)
        elif cmd == R.MAV_CMD_DO_SET_SERVO and int(item.param1) == cfg.spray_servo:
            self._spray(item.param2 > 1500.0)
        elif cmd == R.MAV_CMD_DO_SET_RELAY and int(item.param1) == cfg.spray_relay:
            self._spray(item.param2 >= 0.5)

    def _spray(self, on: bool) -> None:
        self.model.set_spray(on, rate_l_s=self.config.spray_rate_l_s)
        lat, lon, alt = self.position_geodetic()
        self.spray_log.append(
            SprayEvent(
                t_s=self.t_s, on=on, pumping=bool(self.model.spraying), seq=self.current_seq,
                lat_deg=lat, lon_deg=lon, alt_m=alt,
            )
        )  # fmt: skip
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
            dist = float(np.linalg.norm(pos - target))
            if self._next_enu is not None:  # a fast waypoint: done once the corner is turned
                if self.model.target_passed:
                    self._advance()
            elif dist <= self.wp_radius_m and self._arrived(dist):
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
            dest = self.home_enu[:2] if self._rtl_dest_xy is None else self._rtl_dest_xy
            self._goto(np.array([dest[0], dest[1], target[2]]))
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
