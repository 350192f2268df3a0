"""The SITL's telemetry: which messages, how often (settable), built from the autopilot state.

Rates are in simulated seconds and follow ArduPilot's stream defaults; SET_MESSAGE_INTERVAL
(param1 message id, param2 interval in microseconds, -1 off, 0 default) changes them and
REQUEST_MESSAGE sends one message once. Timestamps are simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

if TYPE_CHECKING:
    from sim.sitl_autopilot import Autopilot

__all__ = ["DEFAULT_INTERVALS_S", "Telemetry"]

R = mavlink

#: message id -> interval in simulated seconds (ArduPilot-like defaults).
DEFAULT_INTERVALS_S: dict[int, float] = {
    0: 1.0,  # HEARTBEAT
    1: 1.0,  # SYS_STATUS
    147: 1.0,  # BATTERY_STATUS
    24: 0.5,  # GPS_RAW_INT
    33: 0.1,  # GLOBAL_POSITION_INT
    32: 0.25,  # LOCAL_POSITION_NED
    30: 0.1,  # ATTITUDE
    74: 0.25,  # VFR_HUD
    242: 2.0,  # HOME_POSITION
    245: 1.0,  # EXTENDED_SYS_STATE
    42: 1.0,  # MISSION_CURRENT
}
_BASE_CUSTOM = R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | R.MAV_MODE_FLAG_STABILIZE_ENABLED


class Telemetry:
    """Builds and schedules telemetry for one Autopilot."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.intervals_s = dict(DEFAULT_INTERVALS_S)
        self._next_s: dict[int, float] = dict.fromkeys(self.intervals_s, 0.0)
        self._requested: list[int] = []
        self._builders: dict[int, Callable[[], Any]] = {
            0: self.heartbeat, 1: self.sys_status, 147: self.battery_status,
            24: self.gps_raw_int, 33: self.global_position_int, 32: self.local_position_ned,
            30: self.attitude, 74: self.vfr_hud, 242: self.home_position,
            245: self.extended_sys_state, 42: self.mission_current, 148: self.autopilot_version,
        }  # fmt: skip

    # -- scheduling ---------------------------------------------------------------------------
    def set_interval(self, p: list[float], _z: float) -> int:
        if not math.isfinite(p[0]) or not math.isfinite(p[1]):
            return int(R.MAV_RESULT_DENIED)
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id not in self._builders or msg_id == 148:
            return int(R.MAV_RESULT_UNSUPPORTED)
        if interval_us < 0:
            self.intervals_s.pop(msg_id, None)
        elif interval_us == 0:
            if msg_id in DEFAULT_INTERVALS_S:
                self.intervals_s[msg_id] = DEFAULT_INTERVALS_S[msg_id]
            else:
                self.intervals_s.pop(msg_id, None)
        else:
            self.intervals_s[msg_id] = max(interval_us * 1e-6, 0.001)
        self._next_s[msg_id] = self.ap.t_s
        return int(R.MAV_RESULT_ACCEPTED)

    def request(self, p: list[float], _z: float) -> int:
        if not math.isfinite(p[0]) or int(p[0]) not in self._builders:
            return int(R.MAV_RESULT_UNSUPPORTED)
        self._requested.append(int(p[0]))
        return int(R.MAV_RESULT_ACCEPTED)

    def request_data_stream(self, msg: Any) -> list[Any]:
        """REQUEST_DATA_STREAM (stream rates; replaced by the SR0_ stream model below)."""
        return []

    def mission_current_now(self) -> None:
        self._requested.append(42)

    def due(self, t_s: float) -> list[Any]:
        out = [self._builders[msg_id]() for msg_id in self._requested]
        self._requested.clear()
        for msg_id, interval in self.intervals_s.items():
            if t_s + 1e-9 >= self._next_s.get(msg_id, 0.0):
                out.append(self._builders[msg_id]())
                last = self._next_s.get(msg_id, 0.0)
                self._next_s[msg_id] = max(last + interval, t_s + 0.5 * interval)
        return out

    # -- state --------------------------------------------------------------------------------
    @property
    def _boot_ms(self) -> int:
        return int(self.ap.t_s * 1000.0) & 0xFFFFFFFF

    @property
    def _usec(self) -> int:
        return int(self.ap.t_s * 1e6)

    def _agl_m(self) -> float:
        pos = self.ap.model.pos_enu
        return float(pos[2]) - self.ap.ground_at(float(pos[0]), float(pos[1]))

    # -- builders -----------------------------------------------------------------------------
    def heartbeat(self) -> Any:
        ap = self.ap
        base = _BASE_CUSTOM
        if ap.model.armed:
            base |= R.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.mode == 3:
            base |= R.MAV_MODE_FLAG_AUTO_ENABLED
        if ap.mode == 4:
            base |= R.MAV_MODE_FLAG_GUIDED_ENABLED
        state = R.MAV_STATE_ACTIVE if ap.model.armed else R.MAV_STATE_STANDBY
        if ap.failure is not None:
            state = R.MAV_STATE_EMERGENCY
        return ap.mav.heartbeat_encode(
            R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_ARDUPILOTMEGA, base, ap.mode, state
        )

    def sys_status(self) -> Any:
        sensors = (
            R.MAV_SYS_STATUS_SENSOR_3D_GYRO | R.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | R.MAV_SYS_STATUS_SENSOR_GPS | R.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | R.MAV_SYS_STATUS_SENSOR_3D_MAG | R.MAV_SYS_STATUS_SENSOR_BATTERY
        )  # fmt: skip
        pct = int(np.clip(self.ap.model.battery_pct, 0, 100))
        volts_mv = int(14800 + 2000 * pct / 100)
        return self.ap.mav.sys_status_encode(
            sensors, sensors, sensors, 200, volts_mv, -1, pct, 0, 0, 0, 0, 0, 0
        )

    def battery_status(self) -> Any:
        pct = int(np.clip(self.ap.model.battery_pct, 0, 100))
        volts_mv = int(14800 + 2000 * pct / 100)
        cells = [volts_mv // 4] * 4 + [65535] * 6
        consumed_hj = int(self.ap.model.energy_used_wh * 36.0)  # hJ = 100 J
        return self.ap.mav.battery_status_encode(
            0, R.MAV_BATTERY_FUNCTION_ALL, R.MAV_BATTERY_TYPE_LIPO, 32767, cells, -1, -1,
            consumed_hj, pct,
        )  # fmt: skip

    def _lat_lon_alt(self) -> tuple[int, int, float]:
        lat, lon, alt = self.ap.position_geodetic()
        return round(lat * 1e7), round(lon * 1e7), alt

    def gps_raw_int(self) -> Any:
        lat, lon, alt = self._lat_lon_alt()
        vel = self.ap.model.vel_enu
        ground_cm_s = int(math.hypot(vel[0], vel[1]) * 100)
        cog = int((math.degrees(math.atan2(vel[0], vel[1])) % 360.0) * 100) if ground_cm_s else 0
        return self.ap.mav.gps_raw_int_encode(
            self._usec, R.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000), 80, 120,
            ground_cm_s, cog, 14,
        )  # fmt: skip

    def global_position_int(self) -> Any:
        lat, lon, alt = self._lat_lon_alt()
        pos, vel = self.ap.model.pos_enu, self.ap.model.vel_enu
        heading = int((math.degrees(float(self.ap.model.euler_rad[2])) % 360.0) * 100)
        return self.ap.mav.global_position_int_encode(
            self._boot_ms, lat, lon, int(alt * 1000), int(float(pos[2]) * 1000),
            int(vel[1] * 100), int(vel[0] * 100), int(-vel[2] * 100), heading,
        )  # fmt: skip

    def local_position_ned(self) -> Any:
        pos, vel = self.ap.model.pos_enu, self.ap.model.vel_enu
        return self.ap.mav.local_position_ned_encode(
            self._boot_ms, pos[1], pos[0], -pos[2], vel[1], vel[0], -vel[2]
        )

    def attitude(self) -> Any:
        roll, pitch, yaw = (float(v) for v in self.ap.model.euler_rad)
        yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
        return self.ap.mav.attitude_encode(self._boot_ms, roll, pitch, yaw, 0.0, 0.0, 0.0)

    def vfr_hud(self) -> Any:
        vel = self.ap.model.vel_enu
        speed = math.hypot(float(vel[0]), float(vel[1]))
        heading = int(math.degrees(float(self.ap.model.euler_rad[2])) % 360.0)
        throttle = 50 if self.ap.model.armed and not self.ap.model.landed else 0
        _, _, alt = self.ap.position_geodetic()
        return self.ap.mav.vfr_hud_encode(speed, speed, heading, throttle, alt, float(vel[2]))

    def home_position(self) -> Any:
        home = self.ap.home
        return self.ap.mav.home_position_encode(
            round(home.lat_deg * 1e7), round(home.lon_deg * 1e7), int(home.alt_m * 1000),
            0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self._usec,
        )  # fmt: skip

    def extended_sys_state(self) -> Any:
        model = self.ap.model
        if not model.armed or model.landed:
            landed = R.MAV_LANDED_STATE_ON_GROUND
        elif self.ap.mode == 9 or (model.vel_enu[2] < -0.3 and self._agl_m() < 3.0):
            landed = R.MAV_LANDED_STATE_LANDING
        else:
            landed = R.MAV_LANDED_STATE_IN_AIR
        return self.ap.mav.extended_sys_state_encode(R.MAV_VTOL_STATE_UNDEFINED, landed)

    def mission_current(self) -> Any:
        ap = self.ap
        total = max(len(ap.server.lists[0]) - 1, 0)
        seq = min(ap.current_seq, max(len(ap.server.lists[0]) - 1, 0))
        mode = 1 if ap.mode == 3 else 2
        return ap.mav.mission_current_encode(seq, total, ap.mission_state, mode)

    def autopilot_version(self) -> Any:
        caps = (
            R.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | R.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | R.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | R.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
            | R.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | R.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
        )  # fmt: skip
        return self.ap.mav.autopilot_version_encode(
            caps, 0x04050000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
        )
