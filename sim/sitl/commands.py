"""The SITL's answers to COMMAND_LONG / COMMAND_INT and SET_MODE: arming, modes, takeoff.

A mixin of sim.sitl.autopilot.Autopilot. Results and conditions follow ArduCopter 4.5
(ArduCopter/GCS_MAVLink_Copter.cpp `handle_command_int_packet`, libraries/GCS_MAVLink/
GCS_Common.cpp `handle_command_component_arm_disarm`, `_set_mode_common`, `handle_set_mode`,
`handle_mission_item`): a refused arm or mode change is MAV_RESULT_FAILED, bad parameters are
DENIED, unknown commands UNSUPPORTED, and every COMMAND_ACK goes to the sender's system and
component. SET_MODE is answered with COMMAND_ACK(command = 11, the SET_MODE message id), as
ArduPilot does.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.fence import fence_prearm_failure
from sim.sitl.guided import ACCEPTED, DENIED, FAILED, UNSUPPORTED, Command, GuidedCommands
from sim.sitl.modes import Mode

__all__ = ["Command", "CommandHandler"]

log = logging.getLogger(__name__)

R = mavlink
FORCE_ARM = 2989.0  # GCS_Common.cpp magic_force_arm_value
FORCE_DISARM = 21196.0  # magic_force_disarm_value
SET_MODE_MSG_ID = 11
_BRAKE_DECEL_M_S2 = 7.5  # ArduCopter BRAKE_MODE_DECEL_RATE (750 cm/s/s)


class CommandHandler(GuidedCommands):
    """Command dispatch, arming, modes, mission start, takeoff, speed (mixed into Autopilot)."""

    failure: str | None

    def _handlers(self) -> dict[int, Callable[[Command], int]]:
        return {
            R.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            R.MAV_CMD_DO_SET_MODE: lambda c: self._set_mode_common(int(c.p[0]), c.p[1]),
            R.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            R.MAV_CMD_MISSION_START: self._cmd_mission_start,
            R.MAV_CMD_DO_SET_MISSION_CURRENT: lambda c: self._set_current(int(c.p[0])),
            R.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda c: self._mode_result(Mode.RTL),
            R.MAV_CMD_NAV_LAND: lambda c: self._mode_result(Mode.LAND),
            R.MAV_CMD_NAV_LOITER_UNLIM: lambda c: self._mode_result(Mode.LOITER),
            R.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            R.MAV_CMD_DO_REPOSITION: self._cmd_reposition,
            R.MAV_CMD_CONDITION_YAW: self._cmd_condition_yaw,
            R.MAV_CMD_DO_SET_HOME: self._cmd_set_home,
            R.MAV_CMD_GET_HOME_POSITION: self._cmd_get_home,
            R.MAV_CMD_SET_MESSAGE_INTERVAL: lambda c: self.telemetry.set_interval(list(c.p), c.z),
            R.MAV_CMD_REQUEST_MESSAGE: lambda c: self.telemetry.request(list(c.p), c.z),
            R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda c: self.telemetry.request(
                [148.0, 0, 0, 0], 0.0
            ),
        }

    def _command(self, msg: Any) -> list[Any]:
        cmd = Command.from_message(msg)
        handler = self._handlers().get(cmd.command)
        if handler is None:
            result = UNSUPPORTED
        elif any(math.isinf(v) for v in (*cmd.p, cmd.z)):
            result = DENIED
        else:
            try:
                result = handler(cmd)
            except (ValueError, OverflowError) as exc:  # e.g. NaN where a number is needed
                log.info("command %d refused: %s", cmd.command, exc)
                result = DENIED
        return [self.ack(msg, cmd.command, result)]

    def ack(self, msg: Any, command: int, result: int) -> Any:
        """COMMAND_ACK addressed to the sender of `msg`."""
        return self.mav.command_ack_encode(
            command, result, 0, 0, int(msg.get_srcSystem()), int(msg.get_srcComponent())
        )

    # -- arming -------------------------------------------------------------------------------
    def _cmd_arm(self, c: Command) -> int:
        if c.p[0] == 1.0:
            return self._arm(force=c.p[1] == FORCE_ARM)
        if c.p[0] == 0.0:
            if not self._armed:
                return ACCEPTED
            if not self.model.landed and c.p[1] != FORCE_DISARM:
                self.statustext("Disarm refused: vehicle is flying", R.MAV_SEVERITY_WARNING)
                return FAILED
            self._disarm("disarmed by command")
            return ACCEPTED
        return UNSUPPORTED

    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm now (None when it may)."""
        if self._armed:
            return "already armed"
        if self.failure is not None:
            return f"vehicle lost ({self.failure}): restart the simulator"
        auto_ok = int(self.param("AUTO_OPTIONS", float(self.config.auto_options))) & 1
        if self.mode not in Mode.ARMABLE and not (self.mode == Mode.AUTO and auto_ok):
            return f"Mode {Mode.NAMES[self.mode]} not armable"
        if not self.model.landed:
            return "not on the ground"
        if self.model.battery_pct < self.config.min_battery_pct:
            return f"battery {self.model.battery_pct:.0f}% below {self.config.min_battery_pct:.0f}%"
        if self.mode == Mode.AUTO and len(self._items()) <= 1:
            return "AUTO mode without a mission"
        return fence_prearm_failure(self)  # AP_Arming::fence_checks

    def _arm(self, *, force: bool = False) -> int:
        """Arm after the pre-arm checks (`force`, param2 = 2989 as in ArduPilot, skips the
        battery and mission checks but never a mode that cannot arm, a lost vehicle or one in
        the air: AP_Arming_Copter::arm checks the mode whatever the force)."""
        problem = self.prearm_failure()
        if problem == "already armed":
            return ACCEPTED
        skipped = ("battery", "AUTO", "fence", "Fence", "FENCE")  # what a forced arm skips
        if force and problem is not None and any(word in problem for word in skipped):
            problem = None
        if problem is not None:
            self.statustext(f"PreArm: {problem}", R.MAV_SEVERITY_CRITICAL)
            return FAILED
        self.model.arm()
        here = np.asarray(self.model.pos_enu, dtype=float).copy()
        # a fresh hold on the ground: ends whatever landing the flight model still follows
        self.model.set_position_target(here, speed_m_s=self.speed_m_s)
        self._armed = True
        self._idle_since_s = None
        self._target_enu = None
        if not self.home_locked:
            self._set_home_here()  # AP_Arming_Copter::arm re-homes unless a GCS locked home
        self.statustext("Arming motors")
        if self.mode == Mode.AUTO:
            self._resume_mission()
        return ACCEPTED

    # -- modes --------------------------------------------------------------------------------
    def _set_mode_common(self, base_mode: int, custom_mode: float) -> int:
        """GCS_MAVLINK::_set_mode_common: only custom modes (base_mode bit 0) are accepted."""
        if not base_mode & int(R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return DENIED
        if not math.isfinite(custom_mode):
            return DENIED
        return self._mode_result(int(custom_mode))

    def _mode_result(self, mode: int) -> int:
        return ACCEPTED if self.set_mode(mode) else FAILED

    def set_mode(self, mode: int) -> bool:
        """Copter::set_mode: False when the mode is unknown or refuses to start now."""
        if mode not in Mode.ALL:
            self.statustext(f"Unknown mode {mode}", R.MAV_SEVERITY_WARNING)
            return False
        if mode == self.mode:
            return True
        if mode == Mode.AUTO:
            if len(self._items()) <= 1:
                return False
            complete = self.mission_state == R.MISSION_STATE_COMPLETE
            first = 1 if complete else max(self.current_seq, 1)
            if self._armed and self.model.landed and not self.starts_with_takeoff(first):
                self.statustext("Auto: Missing Takeoff Cmd", R.MAV_SEVERITY_CRITICAL)
                return False
        if self.mode == Mode.AUTO and self.mission_state == R.MISSION_STATE_ACTIVE:
            self.mission_state = R.MISSION_STATE_NOT_STARTED  # ModeAuto::exit stops it
        self.mode = mode
        self._rtl_phase = ""
        self._item_phase = "idle"
        self._yaw_hold_deg = None
        self.climb_override_m_s = self.descent_override_m_s = None
        self.speed_m_s = self.wp_speed_m_s  # wp_and_spline_init: back to WPNAV_SPEED
        self.statustext(f"Mode {Mode.NAMES[mode]}")
        if not self._armed:
            return True
        if mode == Mode.AUTO:
            self._resume_mission()
        elif mode == Mode.RTL:
            self.speed_m_s = self.rtl_speed_m_s
            self._rtl_phase = "climb"
        elif mode == Mode.LAND:
            self._land_here()
        elif mode == Mode.LOITER:
            self._hold_here(brake_m_s2=self.param("LOIT_BRK_ACCEL", 250.0) / 100.0)
        elif mode == Mode.BRAKE:  # ModeBrake: as hard as the vehicle can (BRAKE_MODE_DECEL_RATE)
            limit = float(getattr(self.model, "accel_m_s2", _BRAKE_DECEL_M_S2))
            self._hold_here(brake_m_s2=min(_BRAKE_DECEL_M_S2, limit))
        else:  # GUIDED, ALT_HOLD, STABILIZE: the waypoint controller's stopping point
            self._hold_here(brake_m_s2=self.param("WPNAV_ACCEL", 250.0) / 100.0)
        return True

    def _resume_mission(self) -> None:
        """AP_Mission::start_or_resume with MIS_RESTART = 0: resume, or restart if complete."""
        if self.mission_state == R.MISSION_STATE_COMPLETE or self.current_seq < 1:
            self.current_seq = 1  # complete, or reset by a disarm (no item loaded: seq 0)
        self._start_item()

    def _set_current(self, seq: int) -> int:
        items = self._items()
        if not 0 <= seq < len(items) or len(items) <= 1:
            return DENIED
        self.current_seq = max(seq, 1)  # 0: restart at the first item (set_current_cmd)
        self.telemetry.mission_current_now()
        if self.mode == Mode.AUTO and self._armed:
            self._start_item()
        return ACCEPTED

    def _cmd_mission_start(self, c: Command) -> int:
        if c.p[0] != 0.0 or c.p[1] != 0.0:
            return DENIED  # first/last item not supported (handle_MAV_CMD_MISSION_START)
        if not self.set_mode(Mode.AUTO):
            return FAILED
        if self.mission_state != R.MISSION_STATE_ACTIVE and self._armed:
            self._resume_mission()
        return ACCEPTED

    # -- takeoff, guided targets --------------------------------------------------------------
    def _cmd_takeoff(self, c: Command) -> int:
        """Mode::do_user_takeoff: armed, landed, a mode with user takeoff, upwards."""
        if c.is_int and c.frame != 3:
            return DENIED
        if not math.isfinite(c.z):
            return DENIED
        must_navigate = c.p[2] == 0.0
        if not self._armed or not self.model.landed:
            return FAILED
        if self.mode not in Mode.USER_TAKEOFF or (self.mode == Mode.ALT_HOLD and must_navigate):
            return FAILED
        if c.z <= self.relative_alt_m:
            return FAILED  # can't take off downwards
        pos = np.asarray(self.model.pos_enu, dtype=float)
        self._goto(np.array([pos[0], pos[1], self.home_enu[2] + c.z]))
        self.statustext(f"Takeoff to {c.z:.1f} m")
        return ACCEPTED

    def _cmd_change_speed(self, c: Command) -> int:
        """handle_MAV_CMD_DO_CHANGE_SPEED: param1 speed type, param2 m/s (> 0)."""
        if not (math.isfinite(c.p[1]) and c.p[1] > 0.0) or not math.isfinite(c.p[0]):
            return DENIED
        kind = int(c.p[0])
        if kind >= 4:
            return DENIED if kind == 4 else FAILED
        if self.mode not in (Mode.AUTO, Mode.GUIDED, Mode.RTL):
            return FAILED  # Mode::set_speed_xy/up/down: only the navigating modes take it
        self.change_speed(kind, c.p[1])
        return ACCEPTED
