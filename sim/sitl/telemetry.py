"""The SITL's telemetry: which messages, how often (settable), built from the autopilot state.

Rates follow ArduPilot's stream model (GCS_MAVLINK's `all_stream_entries` and
`handle_request_data_stream`): messages belong to streams (EXT_STAT, POSITION, EXTRA1..3) whose
rates in Hz are the SR0_* parameters; REQUEST_DATA_STREAM sets a stream's rate (ALL: every stream
but PARAMS; start_stop 0 stops it) by setting its SR0_ parameter, and a set of the SR0_ parameter
changes the rate too. SET_MESSAGE_INTERVAL (param1 message id, param2 interval in microseconds,
-1 off, 0 back to the stream's rate) overrides one message until its stream's rate changes
again; REQUEST_MESSAGE sends one message once. HEARTBEAT is always 1 Hz; HOME_POSITION and
EXTENDED_SYS_STATE, in no ArduCopter stream, go out at fixed rates. Rates and timestamps are in
simulated seconds, so they stay consistent at any speed-up (at x1 they are wall-clock rates).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.fence import geofence_unhealthy
from sim.sitl.version import FLIGHT_SW_VERSION, GIT_HASH

if TYPE_CHECKING:
    from sim.sitl.autopilot import Autopilot

__all__ = ["DEFAULT_INTERVALS_S", "STREAMS", "Telemetry"]

R = mavlink

#: stream parameter suffix -> (MAV_DATA_STREAM id, message ids this SITL sends in it).
STREAMS: dict[str, tuple[int, tuple[int, ...]]] = {
    "RAW_SENS": (1, ()),
    "EXT_STAT": (2, (1, 42, 24)),  # SYS_STATUS, MISSION_CURRENT, GPS_RAW_INT
    "RC_CHAN": (3, ()),
    "RAW_CTRL": (4, ()),
    "POSITION": (6, (33, 32)),  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
    "EXTRA1": (10, (30,)),  # ATTITUDE
    "EXTRA2": (11, (74,)),  # VFR_HUD
    "EXTRA3": (12, (2, 147, 193)),  # SYSTEM_TIME, BATTERY_STATUS, EKF_STATUS_REPORT
}
_STREAM_OF_MSG = {m: name for name, (_, msgs) in STREAMS.items() for m in msgs}
#: messages outside the streams: HEARTBEAT, HOME_POSITION, EXTENDED_SYS_STATE.
FIXED_INTERVALS_S: dict[int, float] = {0: 1.0, 242: 2.0, 245: 1.0}
_MAX_STREAM_HZ = 50.0  # the SRn_ parameters' range
#: the intervals with the default SR0_ rates (for reference and tests).
DEFAULT_INTERVALS_S: dict[int, float] = {
    **FIXED_INTERVALS_S, 1: 0.5, 42: 0.5, 24: 0.5, 33: 0.1, 32: 0.1, 30: 0.1, 74: 0.25,
    2: 0.5, 147: 0.5, 193: 0.5,
}  # fmt: skip

# ArduCopter's sensor and control bits (AP_Vehicle::get_sensor_status_flags / Copter's
# update_sensor_status_flags); no RC receiver in this simulation.
_SENSORS = (
    R.MAV_SYS_STATUS_SENSOR_3D_GYRO | R.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | R.MAV_SYS_STATUS_SENSOR_3D_MAG | R.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | R.MAV_SYS_STATUS_SENSOR_GPS | R.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | R.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | R.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | R.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL | R.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | R.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS | R.MAV_SYS_STATUS_AHRS
    | R.MAV_SYS_STATUS_SENSOR_BATTERY | R.MAV_SYS_STATUS_GEOFENCE
    | R.MAV_SYS_STATUS_PREARM_CHECK | R.MAV_SYS_STATUS_LOGGING
)  # fmt: skip
# EKF3 with a good GPS (a healthy ArduCopter on the ground reports 831 = 0x33F).
EKF_FLAGS_OK = (
    R.EKF_ATTITUDE | R.EKF_VELOCITY_HORIZ | R.EKF_VELOCITY_VERT | R.EKF_POS_HORIZ_REL
    | R.EKF_POS_HORIZ_ABS | R.EKF_POS_VERT_ABS | R.EKF_PRED_POS_HORIZ_REL
    | R.EKF_PRED_POS_HORIZ_ABS
)  # fmt: skip
CAPABILITIES = (
    R.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | R.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | R.MAV_PROTOCOL_CAPABILITY_MISSION_INT | R.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | R.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
    | R.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | R.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | R.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)  # fmt: skip  (no FTP, no attitude/local-NED targets, no compass calibration)
_CELLS = 4  # a 4S pack: 14.8 V nominal, 16.8 V full
_CELL_FULL_V, _CELL_EMPTY_V = 4.2, 3.5


class Telemetry:
    """Builds and schedules telemetry for one Autopilot."""

    def __init__(self, autopilot: Autopilot) -> None:
        self.ap = autopilot
        self.booting = False  # HEARTBEAT MAV_STATE_BOOT while the I/O layer says so
        self.intervals_s: dict[int, float] = dict(FIXED_INTERVALS_S)
        self._overridden: set[int] = set()
        self._next_s: dict[int, float] = {}
        self._requested: list[int] = []
        self._power_w = 0.0
        self._energy_at: tuple[float, float] | None = None  # (t_s, energy_wh)
        self._builders: dict[int, Callable[[], Any]] = {
            0: self.heartbeat, 1: self.sys_status, 2: self.system_time, 147: self.battery_status,
            24: self.gps_raw_int, 33: self.global_position_int, 32: self.local_position_ned,
            30: self.attitude, 74: self.vfr_hud, 242: self.home_position,
            245: self.extended_sys_state, 42: self.mission_current, 148: self.autopilot_version,
            193: self.ekf_status_report,
        }  # fmt: skip
        params = getattr(autopilot, "params", None)
        self._params = params
        if params is not None:
            for name in STREAMS:
                if f"SR0_{name}" in params:
                    params.on_change(f"SR0_{name}", self._stream_param_changed)
            self._bind_totals(params)
            capacity_mah = self._capacity_mah()
            if capacity_mah is not None and "BATT_CAPACITY" in params:
                params.set_internal("BATT_CAPACITY", round(capacity_mah))
        for name in STREAMS:
            self._apply_stream(name)

    def _bind_totals(self, params: Any) -> None:
        """MIS_TOTAL (items incl. home, AP_Mission::num_commands), FENCE_TOTAL, RALLY_TOTAL."""
        for name, kind in (("MIS_TOTAL", 0), ("FENCE_TOTAL", 1), ("RALLY_TOTAL", 2)):
            if name in params and params.spec(name).read_only:
                params.bind(name, lambda k=kind: float(len(self.ap.server.lists.get(k, ()))))

    # -- scheduling ---------------------------------------------------------------------------
    def stream_rate_hz(self, name: str) -> float:
        key = f"SR0_{name}"
        if self._params is None or key not in self._params:
            rates = {"EXT_STAT": 2.0, "POSITION": 10.0, "EXTRA1": 10.0, "EXTRA2": 4.0,
                     "EXTRA3": 2.0}  # fmt: skip
            return rates.get(name, 0.0)
        return float(self._params.get(key))

    def _apply_stream(self, name: str) -> None:
        """Set the intervals of `name`'s messages from its rate (clears their overrides, as
        GCS_MAVLINK::initialise_message_intervals_for_stream does)."""
        rate_hz = min(self.stream_rate_hz(name), _MAX_STREAM_HZ)
        for msg_id in STREAMS[name][1]:
            self._overridden.discard(msg_id)
            if rate_hz > 0.0:
                self.intervals_s[msg_id] = 1.0 / rate_hz
                self._next_s.setdefault(msg_id, 0.0)
            else:
                self.intervals_s.pop(msg_id, None)

    def _stream_param_changed(self, name: str, _value: float) -> None:
        self._apply_stream(name.removeprefix("SR0_"))

    def request_data_stream(self, msg: Any) -> list[Any]:
        """REQUEST_DATA_STREAM: set a stream's rate (no answer, as ArduPilot)."""
        start_stop, stream_id = int(msg.start_stop), int(msg.req_stream_id)
        if start_stop not in (0, 1):
            return []
        rate = float(msg.req_message_rate) if start_stop == 1 else 0.0
        names = [n for n, (sid, _) in STREAMS.items() if stream_id in (0, sid)]
        for name in names:
            key = f"SR0_{name}"
            if self._params is not None and key in self._params:
                self._params.set(key, rate)  # the change callback re-applies a new rate
            self._apply_stream(name)  # an unchanged rate restarts its messages too
        return []

    def set_interval(self, p: list[float], _z: float) -> int:
        if not math.isfinite(p[0]) or not math.isfinite(p[1]):
            return int(R.MAV_RESULT_DENIED)
        msg_id, interval_us = int(p[0]), p[1]
        if msg_id not in self._builders or msg_id == 148:
            return int(R.MAV_RESULT_UNSUPPORTED)
        if interval_us == 0:  # back to the default: the stream's rate
            if msg_id in _STREAM_OF_MSG:
                self._apply_stream(_STREAM_OF_MSG[msg_id])
            elif msg_id in FIXED_INTERVALS_S:
                self.intervals_s[msg_id] = FIXED_INTERVALS_S[msg_id]
            else:
                self.intervals_s.pop(msg_id, None)
        else:
            self._overridden.add(msg_id)
            if interval_us < 0:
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

    def mission_current_now(self) -> None:
        self._requested.append(42)

    def due(self, t_s: float) -> list[Any]:
        self._update_power(t_s)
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

    def _capacity_mah(self) -> float | None:
        model = self.ap.model
        wh = getattr(model, "capacity_wh", None)
        if wh is None:
            wh = getattr(getattr(model, "airframe", None), "battery_wh", None)
        if not isinstance(wh, (int, float)) or not wh > 0.0:
            return None
        return float(wh) / (_CELLS * 3.7) * 1000.0

    def _update_power(self, t_s: float) -> None:
        """Electrical power (W) from the model's energy counter, smoothed over ~1 s."""
        energy = float(self.ap.model.energy_used_wh)
        if self._energy_at is None:
            self._energy_at = (t_s, energy)
            return
        t0, e0 = self._energy_at
        if t_s - t0 >= 0.2:
            power = max((energy - e0) * 3600.0 / (t_s - t0), 0.0)
            self._power_w += (power - self._power_w) * min((t_s - t0) / 1.0, 1.0)
            self._energy_at = (t_s, energy)

    def battery_v(self) -> float:
        pct = float(np.clip(self.ap.model.battery_pct, 0.0, 100.0))
        return _CELLS * (_CELL_EMPTY_V + (_CELL_FULL_V - _CELL_EMPTY_V) * pct / 100.0)

    def battery_a(self) -> float:
        return self._power_w / max(self.battery_v(), 1.0)

    def _consumed_mah(self) -> int:
        return int(float(self.ap.model.energy_used_wh) / (_CELLS * 3.7) * 1000.0)

    def _param(self, name: str, default: float) -> float:
        if self._params is None or name not in self._params:
            return default
        return float(self._params.get(name))

    # -- builders -----------------------------------------------------------------------------
    def heartbeat(self) -> Any:
        """ArduCopter's: STABILIZE_ENABLED and MANUAL_INPUT_ENABLED always, GUIDED_ENABLED in
        the modes that navigate (AUTO, GUIDED, LOITER, RTL, BRAKE; never AUTO_ENABLED), STANDBY
        on the ground and ACTIVE in the air (Copter::send_heartbeat / GCS_MAVLINK::send_heartbeat).
        """
        ap = self.ap
        base = (
            R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | R.MAV_MODE_FLAG_STABILIZE_ENABLED
            | R.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )  # fmt: skip
        if ap.model.armed:
            base |= R.MAV_MODE_FLAG_SAFETY_ARMED
        if ap.mode in (3, 4, 5, 6, 17):  # + LOITER, BRAKE (GCS_MAVLINK_Copter::base_mode)
            base |= R.MAV_MODE_FLAG_GUIDED_ENABLED
        state = R.MAV_STATE_STANDBY if ap.model.landed else R.MAV_STATE_ACTIVE
        if self.booting:
            state = R.MAV_STATE_BOOT
        if ap.failure is not None:
            state = R.MAV_STATE_EMERGENCY
        return ap.mav.heartbeat_encode(
            R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_ARDUPILOTMEGA, base, ap.mode, state
        )

    def sensor_flags(self) -> tuple[int, int, int]:
        """SYS_STATUS (present, enabled, healthy) bits."""
        ap = self.ap
        enabled = _SENSORS
        if self._param("FENCE_ENABLE", 0.0) == 0.0:
            enabled &= ~R.MAV_SYS_STATUS_GEOFENCE
        if not ap.model.armed:
            enabled &= ~R.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
        health = _SENSORS
        if ap.failure is not None:
            health &= ~(R.MAV_SYS_STATUS_AHRS | R.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
        if float(ap.model.battery_pct) < ap.config.min_battery_pct:
            health &= ~R.MAV_SYS_STATUS_SENSOR_BATTERY
        if not ap.model.armed and self._prearm_failing():
            health &= ~R.MAV_SYS_STATUS_PREARM_CHECK
        if geofence_unhealthy(ap):  # AC_Fence::sys_status_failed: breached
            health &= ~R.MAV_SYS_STATUS_GEOFENCE
        return int(_SENSORS), int(enabled), int(health)

    def _prearm_failing(self) -> bool:
        check = getattr(self.ap, "prearm_failure", None)
        if check is None:
            return False
        problem = check()
        if problem is None or problem == "already armed":
            return False
        # the mode and the mission are checked at arming, not by the pre-arm checks
        return "mode" not in problem.lower()

    def sys_status(self) -> Any:
        present, enabled, health = self.sensor_flags()
        pct = int(np.clip(self.ap.model.battery_pct, 0, 100))
        return self.ap.mav.sys_status_encode(
            present, enabled, health, 200, int(self.battery_v() * 1000),
            int(round(self.battery_a() * 100)), pct, 0, 0, 0, 0, 0, 0,
        )  # fmt: skip

    def system_time(self) -> Any:
        return self.ap.mav.system_time_encode(int(time.time() * 1e6), self._boot_ms)

    def battery_status(self) -> Any:
        pct = int(np.clip(self.ap.model.battery_pct, 0, 100))
        cell_mv = int(self.battery_v() * 1000 / _CELLS)
        cells = [cell_mv] * _CELLS + [65535] * (10 - _CELLS)
        consumed_hj = int(self.ap.model.energy_used_wh * 36.0)  # hJ = 100 J
        return self.ap.mav.battery_status_encode(
            0, R.MAV_BATTERY_FUNCTION_UNKNOWN, R.MAV_BATTERY_TYPE_UNKNOWN, 32767, cells,
            int(round(self.battery_a() * 100)), self._consumed_mah(), consumed_hj, pct,
        )  # fmt: skip

    def ekf_status_report(self) -> Any:
        flags = EKF_FLAGS_OK
        if self.ap.failure is not None:
            flags = R.EKF_UNINITIALIZED
        return self.ap.mav.ekf_status_report_encode(flags, 0.02, 0.01, 0.01, 0.01, 0.0, 0.0)

    def _lat_lon_alt(self) -> tuple[int, int, float]:
        lat, lon, alt = self.ap.position_geodetic()
        return round(lat * 1e7), round(lon * 1e7), alt

    def gps_raw_int(self) -> Any:
        """A 3-D fix with 14 satellites, HDOP 0.8 / VDOP 1.2 (an RTK-less GNSS in open sky)."""
        lat, lon, alt = self._lat_lon_alt()
        vel = self.ap.model.vel_enu
        ground_cm_s = int(math.hypot(vel[0], vel[1]) * 100)
        cog = int((math.degrees(math.atan2(vel[0], vel[1])) % 360.0) * 100) if ground_cm_s else 0
        return self.ap.mav.gps_raw_int_encode(
            self._usec, R.GPS_FIX_TYPE_3D_FIX, lat, lon, int(alt * 1000), 80, 120,
            ground_cm_s, cog, 14, int(alt * 1000), 300, 500, 30, 2000, 0,
        )  # fmt: skip

    def global_position_int(self) -> Any:
        lat, lon, alt = self._lat_lon_alt()
        vel = self.ap.model.vel_enu
        heading = int((math.degrees(float(self.ap.model.euler_rad[2])) % 360.0) * 100)
        return self.ap.mav.global_position_int_encode(
            self._boot_ms, lat, lon, int(alt * 1000), int(self.ap.relative_alt_m * 1000),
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
        """ArduCopter 4.5.7 official (GCS_MAVLINK::send_autopilot_version): flight_sw_version
        packed, the git hash's first 8 characters as flight_custom_version, a fixed uid."""
        custom = list(GIT_HASH.encode()[:8])
        sysid = self.ap.config.system_id
        return self.ap.mav.autopilot_version_encode(
            CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, custom, [0] * 8, [0] * 8, 0, 0,
            0x5350_5241_5900_0000 | sysid,  # "SPRAY" + the system id
        )  # fmt: skip
