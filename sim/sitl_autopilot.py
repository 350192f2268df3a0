"""The SITL autopilot logic: an ArduCopter-like MAVLink 2 vehicle with no I/O inside.

`Autopilot.handle(msg, wall_s)` answers one received message (commands, modes, the mission
protocol via sim.mission_server); `Autopilot.step(dt_s, wall_s)` advances the flight model by
`dt_s` of simulated time, runs the mode / mission executor and returns the telemetry that fell
due. Timestamps (`time_boot_ms`, `time_usec`) are simulated time, so they stay consistent at
any speed-up; the mission protocol's retry timers run on the wall clock the ground station uses.

Modes are ArduCopter's custom modes (STABILIZE 0, AUTO 3, GUIDED 4, RTL 6, LAND 9). The mission
list follows ArduPilot: seq 0 is home and the mission starts at seq 1. Positions use the ENU
frame of planner.geo anchored at home (origin altitude = ground AMSL at home).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin
from sim.mission_server import MISSION, MissionServer, StoredItem
from sim.sitl_flight import FlightExecutor
from sim.sitl_model import FlightModel
from sim.sitl_params import ParamStore, config_params
from sim.sitl_telemetry import Telemetry

__all__ = ["Autopilot", "AutopilotConfig", "Mode"]

log = logging.getLogger(__name__)


class Mode:
    STABILIZE = 0
    AUTO = 3
    GUIDED = 4
    RTL = 6
    LAND = 9
    ALL = frozenset({0, 3, 4, 6, 9})
    NAMES: ClassVar[dict[int, str]] = {0: "STABILIZE", 3: "AUTO", 4: "GUIDED", 6: "RTL", 9: "LAND"}


R = mavlink  # short alias for enum constants
# pymavlink's enums are untyped (Any): the MAV_RESULT values the command handlers return, as int.
_ACCEPTED = int(R.MAV_RESULT_ACCEPTED)
_DENIED = int(R.MAV_RESULT_DENIED)
_UNSUPPORTED = int(R.MAV_RESULT_UNSUPPORTED)
_FORCE = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2: force (ArduPilot)


@dataclass(frozen=True, slots=True, kw_only=True)
class AutopilotConfig:
    """Vehicle parameters the autopilot uses (metres, seconds, m/s)."""

    system_id: int = 1
    component_id: int = 1
    cruise_speed_m_s: float = 5.0
    acceptance_m: float = 1.0  # WPNAV_RADIUS-like default when an item's param2 is 0
    takeoff_tolerance_m: float = 0.5
    rtl_alt_m: float = 15.0
    min_battery_pct: float = 20.0
    spray_servo: int = 9
    spray_relay: int = 0
    spray_rate_l_s: float = 0.05
    refill_wait_s: float = 20.0  # on the ground at a mid-mission NAV_LAND: refill, swap battery
    mission_capacity: int = 1000
    mission_item_timeout_s: float = 0.25  # re-request a lost item after this (wall clock)
    mission_retries: int = 20

    def __post_init__(self) -> None:
        if not (1 <= self.system_id <= 255 and 0 <= self.component_id <= 255):
            raise ValueError("system/component id out of range")
        if self.cruise_speed_m_s <= 0.0 or self.acceptance_m <= 0.0:
            raise ValueError("cruise speed and acceptance radius must be > 0")


class Autopilot(FlightExecutor):
    """The vehicle: flight model + modes + mission executor + telemetry, fed with messages.

    `ground_m(x, y)` is the terrain height (ENU up) for frame-10 items and AGL; `home` is the
    home's geodetic position, its `alt_m` the ground AMSL there.
    """

    def __init__(
        self,
        model: FlightModel,
        home: GeoOrigin,
        *,
        config: AutopilotConfig | None = None,
        ground_m: Callable[[float, float], float] | None = None,
        mav: Any | None = None,
    ) -> None:
        self.model = model
        self.home = home
        self.config = config or AutopilotConfig()
        self.ground_m = ground_m
        self.mav = mav or mavlink.MAVLink(None, self.config.system_id, self.config.component_id)
        self.mode = Mode.STABILIZE
        self.speed_m_s = self.config.cruise_speed_m_s
        self.server = MissionServer(
            mav=self.mav,
            capacity=self.config.mission_capacity,
            item_timeout_s=self.config.mission_item_timeout_s,
            retries=self.config.mission_retries,
            home=lambda: (self.home.lat_deg, self.home.lon_deg, self.home.alt_m),
            on_change=self._mission_changed,
        )
        self.params = ParamStore(overrides=config_params(self.config), mav=self.mav)
        self.telemetry = Telemetry(self)
        self.current_seq = 1
        self.mission_state = R.MISSION_STATE_NO_MISSION
        self.reached: list[int] = []
        self.events: list[str] = []
        self._outbox: list[Any] = []
        self._item_phase = "idle"  # "goto", "hold", "landing", "climb"
        self._hold_until_s = 0.0
        self._target_enu: np.ndarray | None = None
        self._rtl_phase = ""
        self._clock_s = float(model.t_s)
        self.failure: str | None = None  # why the flight model stopped (crash, flyaway, nan)

    # -- time and frames ---------------------------------------------------------------------
    def position_geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of the vehicle.

        Local-radii approximation at home (meridional and normal WGS84 radii, with the Earth's
        curvature drop in altitude): within 1.5 cm of planner.geo's exact pipeline at 300 m from
        home and 8 cm at 1 km, and ~10x cheaper, which matters at 200x real time.
        """
        e, n, u = (float(v) for v in self.model.pos_enu)
        m_r, n_r, lat0, lon0 = self._radii
        lat = lat0 + n / m_r
        lon = lon0 + e / (n_r * math.cos(lat0 + 0.5 * n / m_r))
        alt = self.home.alt_m + u + (e * e / (2.0 * n_r) + n * n / (2.0 * m_r))
        return math.degrees(lat), math.degrees(lon), alt

    @property
    def _radii(self) -> tuple[float, float, float, float]:
        cached = self.__dict__.get("_radii_cache")
        if cached is None:
            a, f = 6378137.0, 1.0 / 298.257223563
            e2 = f * (2.0 - f)
            lat0 = math.radians(self.home.lat_deg)
            w = math.sqrt(1.0 - e2 * math.sin(lat0) ** 2)
            cached = (a * (1.0 - e2) / w**3, a / w, lat0, math.radians(self.home.lon_deg))
            self.__dict__["_radii_cache"] = cached
        return cached

    # -- messages -----------------------------------------------------------------------------
    def statustext(self, text: str, severity: int = R.MAV_SEVERITY_INFO) -> None:
        log.info("vehicle: %s", text)
        self.events.append(text)
        self._outbox.append(self.mav.statustext_encode(severity, text[:50].encode()))

    def handle(self, msg: Any, wall_s: float) -> list[Any]:
        """Answer one message from a ground station (any malformed field is refused, not fatal)."""
        kind = msg.get_type()
        target = getattr(msg, "target_system", None)
        if target not in (None, 0, self.config.system_id):
            return []
        try:
            if kind.startswith("MISSION_") and kind != "MISSION_SET_CURRENT":
                out = self.server.handle(msg, wall_s)
            elif kind.startswith("PARAM_"):
                out = self.params.handle(msg, wall_s)
            elif kind == "REQUEST_DATA_STREAM":
                out = self.telemetry.request_data_stream(msg)
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                out = self._command(msg)
            elif kind == "SET_MODE":
                self._set_mode(int(msg.custom_mode))
                out = []
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
                if int(msg.type_mask) & 0b111 != 0b111:  # position not ignored
                    self._guided_goto(int(msg.lat_int), int(msg.lon_int), float(msg.alt),
                                      int(msg.coordinate_frame), change_mode=False)  # fmt: skip
                out = []
            elif kind == "MISSION_SET_CURRENT":
                self._set_current(int(msg.seq))
                out = []
            else:
                out = []
        except (ValueError, OverflowError, TypeError) as exc:
            log.warning("refused malformed %s: %s", kind, exc)
            out = []
        out, self._outbox = self._outbox + out, []
        return out

    def step(self, dt_s: float, wall_s: float) -> list[Any]:
        """Fly `dt_s` seconds of simulated time; return the telemetry due and pending events."""
        self._clock_s = self.t_s + dt_s
        self.model.advance(dt_s)
        self._check_model()
        self._run_mode()
        out = self.server.tick(wall_s)
        out += self.telemetry.due(self.t_s)
        out, self._outbox = self._outbox + out, []
        return out

    def _check_model(self) -> None:
        status = getattr(self.model, "exit_status", None)
        value = getattr(status, "value", status)
        if value is None or value == "complete" or self.failure is not None:
            return
        self.failure = str(value)
        self.statustext(f"Vehicle lost: {self.failure}", R.MAV_SEVERITY_EMERGENCY)
        self.telemetry.mission_current_now()

    # -- commands -----------------------------------------------------------------------------
    def _ack(self, command: int, result: int) -> Any:
        return self.mav.command_ack_encode(command, result, 0, 0, 0, 0)

    def _command(self, msg: Any) -> list[Any]:
        cmd = int(msg.command)
        p = [float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)]
        p7 = float(msg.z) if msg.get_type() == "COMMAND_INT" else float(msg.param7)
        handlers: dict[int, Callable[[list[float], float], int]] = {
            R.MAV_CMD_COMPONENT_ARM_DISARM: self._cmd_arm,
            R.MAV_CMD_DO_SET_MODE: lambda p, _z: self._set_mode(int(p[1])),
            R.MAV_CMD_NAV_TAKEOFF: self._cmd_takeoff,
            R.MAV_CMD_MISSION_START: self._cmd_mission_start,
            R.MAV_CMD_DO_SET_MISSION_CURRENT: lambda p, _z: self._set_current(int(p[0])),
            R.MAV_CMD_NAV_RETURN_TO_LAUNCH: lambda p, _z: self._set_mode(Mode.RTL),
            R.MAV_CMD_NAV_LAND: lambda p, _z: self._set_mode(Mode.LAND),
            R.MAV_CMD_DO_CHANGE_SPEED: self._cmd_change_speed,
            R.MAV_CMD_DO_REPOSITION: lambda p, z: self._cmd_reposition(msg, p, z),
            R.MAV_CMD_SET_MESSAGE_INTERVAL: self.telemetry.set_interval,
            R.MAV_CMD_REQUEST_MESSAGE: self.telemetry.request,
            R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: lambda p, _z: self.telemetry.request(
                [148.0, 0, 0, 0], 0.0
            ),
        }
        handler = handlers.get(cmd)
        if handler is None:
            return [self._ack(cmd, _UNSUPPORTED)]
        if any(math.isinf(v) for v in (*p, p7)):
            return [self._ack(cmd, _DENIED)]
        try:
            result = handler(p, p7)
        except (ValueError, OverflowError) as exc:  # e.g. NaN where a number is needed
            log.info("command %d refused: %s", cmd, exc)
            result = _DENIED
        return [self._ack(cmd, result)]

    def _cmd_arm(self, p: list[float], _z: float) -> int:
        if p[0] == 1.0:
            return self._arm(force=p[1] == _FORCE)
        if p[0] == 0.0:
            if not self.model.armed:
                return _ACCEPTED
            if not self.model.landed and p[1] != _FORCE:
                self.statustext("Disarm refused: vehicle is flying", R.MAV_SEVERITY_WARNING)
                return _DENIED
            self._disarm("disarmed by command")
            return _ACCEPTED
        return _DENIED

    def prearm_failure(self) -> str | None:
        """Why the vehicle may not arm now (None when it may)."""
        if self.model.armed:
            return "already armed"
        if self.failure is not None:
            return f"vehicle lost ({self.failure}): restart the simulator"
        if self.mode not in (Mode.STABILIZE, Mode.GUIDED, Mode.AUTO):
            return f"mode {Mode.NAMES[self.mode]} not armable"
        if self.model.battery_pct < self.config.min_battery_pct:
            return f"battery {self.model.battery_pct:.0f}% below {self.config.min_battery_pct:.0f}%"
        if not self.model.landed:
            return "not on the ground"
        if self.mode == Mode.AUTO and len(self.server.lists[MISSION]) <= 1:
            return "AUTO mode without a mission"
        return None

    def _arm(self, *, force: bool = False) -> int:
        """Arm after the pre-arm checks (`force`, param2 = 21196 as in ArduPilot, skips the
        battery and mission checks but never arms a lost vehicle or one in the air)."""
        problem = self.prearm_failure()
        if force and problem is not None and (problem.startswith("battery") or "AUTO" in problem):
            problem = None
        if problem is not None:
            self.statustext(f"PreArm: {problem}", R.MAV_SEVERITY_CRITICAL)
            return _DENIED if problem != "already armed" else _ACCEPTED
        self.model.arm()
        self.statustext("Arming motors")
        if self.mode == Mode.AUTO:
            self._start_item()
        else:
            self._hold_here()
        return _ACCEPTED

    def _disarm(self, why: str) -> None:
        self.model.disarm()
        self.statustext(f"Disarming motors ({why})")

    def _cmd_takeoff(self, _p: list[float], alt_m: float) -> int:
        if self.mode != Mode.GUIDED or not self.model.armed or not math.isfinite(alt_m):
            return _DENIED
        if alt_m <= 0.0:
            return _DENIED
        pos = np.asarray(self.model.pos_enu, dtype=float)
        self._goto(np.array([pos[0], pos[1], alt_m]))
        self.statustext(f"Takeoff to {alt_m:.1f} m")
        return _ACCEPTED

    def _cmd_mission_start(self, p: list[float], _z: float) -> int:
        items = self.server.lists[MISSION]
        if len(items) <= 1:
            self.statustext("Mission start refused: no mission", R.MAV_SEVERITY_WARNING)
            return _DENIED
        first = int(p[0]) if math.isfinite(p[0]) and p[0] >= 1 else 1
        if first >= len(items):
            return _DENIED
        self.current_seq = first
        self.mode = Mode.AUTO
        if self.model.armed:
            self._start_item()
        return _ACCEPTED

    def _cmd_reposition(self, msg: Any, p: list[float], alt: float) -> int:
        """DO_REPOSITION: fly to a point in GUIDED (param1 speed, x/y or param5/6 lat/lon)."""
        if msg.get_type() == "COMMAND_INT":
            x, y, frame = int(msg.x), int(msg.y), int(msg.frame)
        else:
            x, y, frame = round(msg.param5 * 1e7), round(msg.param6 * 1e7), 6
        if math.isfinite(p[0]) and p[0] > 0.0:
            self.speed_m_s = p[0]
        return self._guided_goto(x, y, alt, frame, change_mode=True)

    def _guided_goto(self, x: int, y: int, alt_m: float, frame: int, *, change_mode: bool) -> int:
        """Fly to lat/lon (x, y: degrees * 1e7) at `alt_m` in MAV_FRAME `frame` in GUIDED."""
        if not self.model.armed or self.model.landed or not math.isfinite(alt_m):
            return _DENIED
        if not (-900_000_000 <= x <= 900_000_000 and -1_800_000_000 <= y <= 1_800_000_000):
            return _DENIED
        kind = {5: 0, 6: 3, 11: 10}.get(frame, frame)
        target = self.item_enu(
            StoredItem(seq=0, frame=kind, command=16, autocontinue=True, param1=0.0,
                       param2=0.0, param3=0.0, param4=0.0, x=x, y=y, z=alt_m)
        )  # fmt: skip
        if target is None:
            return _DENIED
        if self.mode != Mode.GUIDED:
            if not change_mode:
                return _DENIED
            self._set_mode(Mode.GUIDED)
        self._goto(target)
        return _ACCEPTED

    def _cmd_change_speed(self, p: list[float], _z: float) -> int:
        if not math.isfinite(p[1]) or p[1] <= 0.0:
            return _DENIED
        self.speed_m_s = p[1]
        if self._target_enu is not None and self.model.armed:
            self._goto(self._target_enu)
        return _ACCEPTED

    def _set_mode(self, custom_mode: int) -> int:
        if custom_mode not in Mode.ALL:
            return _UNSUPPORTED
        if custom_mode == self.mode:
            return _ACCEPTED
        self.mode = custom_mode
        self.statustext(f"Mode {Mode.NAMES[custom_mode]}")
        if not self.model.armed:
            return _ACCEPTED
        if custom_mode == Mode.AUTO:
            self._start_item()
        elif custom_mode == Mode.RTL:
            self._rtl_phase = "climb"
            self._item_phase = "idle"
        elif custom_mode == Mode.LAND:
            self.model.land()
        else:
            self._hold_here()
        return _ACCEPTED

    def _set_current(self, seq: int) -> int:
        items = self.server.lists[MISSION]
        if not 1 <= seq < len(items):
            return _DENIED
        self.current_seq = seq
        self.telemetry.mission_current_now()
        if self.mode == Mode.AUTO and self.model.armed:
            self._start_item()
        return _ACCEPTED

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type != MISSION:
            return
        n = len(self.server.lists[MISSION])
        self.current_seq = 1
        self.mission_state = R.MISSION_STATE_NOT_STARTED if n > 1 else R.MISSION_STATE_NO_MISSION
        self.reached.clear()
        self._item_phase = "idle"
        self.telemetry.mission_current_now()
