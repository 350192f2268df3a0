"""The SITL autopilot logic: an ArduCopter-like MAVLink 2 vehicle with no I/O inside.

`Autopilot.handle(msg, wall_s)` answers one received message (commands and modes via
sitl.commands, parameters via sitl.params, the mission protocol via sitl.mission_server);
`Autopilot.step(dt_s, wall_s)` advances the flight model by `dt_s` of simulated time, runs the
mode / mission executor (sim.sitl.flight) and returns the telemetry that fell due. Timestamps
(`time_boot_ms`, `time_usec`) are simulated time, so they stay consistent at any speed-up; the
mission protocol's retry timers run on the wall clock the ground station uses.

Modes are ArduCopter's custom modes (sim.sitl.modes). The mission list follows ArduPilot: seq 0
is home and the mission starts at seq 1. Positions use the ENU frame of planner.geo anchored at
`origin` (the EKF origin: where the vehicle booted, altitude = ground AMSL there); `home` starts
there, moves to where the vehicle arms (unless a DO_SET_HOME locked it) and is the RTL target
and the datum of relative altitudes, as in ArduCopter.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin
from sim.sitl.commands import SET_MODE_MSG_ID as SET_MODE_ACK
from sim.sitl.commands import CommandHandler
from sim.sitl.mission_server import MISSION, MissionServer
from sim.sitl.model import FlightModel
from sim.sitl.modes import Mode
from sim.sitl.params import ParamStore, config_params
from sim.sitl.sprayer import SprayEvent
from sim.sitl.telemetry import Telemetry

__all__ = ["Autopilot", "AutopilotConfig", "Mode"]

log = logging.getLogger(__name__)

R = mavlink  # short alias for enum constants
_GUIDED_ITEM_FLAGS = (2, 3)  # MISSION_ITEM.current: guided goto, change altitude


@dataclass(frozen=True, slots=True, kw_only=True)
class AutopilotConfig:
    """Vehicle parameters the autopilot uses (metres, seconds, m/s).

    Where ArduCopter has a parameter for a value (WPNAV_SPEED, WPNAV_RADIUS, RTL_ALT,
    MIS_OPTIONS, AUTO_OPTIONS) the value here is its default and the parameter, once set over
    the PARAM protocol, wins. `mission_options` is MIS_OPTIONS: 0 as on ArduCopter (a mission
    NAV_LAND disarms); 4 (ContinueAfterLand) lets refill landings go on with the next takeoff.
    `auto_options` is AUTO_OPTIONS; bit 0 lets the vehicle arm in AUTO (0 as on ArduCopter:
    a ground station arms in GUIDED, then MISSION_START switches to AUTO).
    """

    system_id: int = 1
    component_id: int = 1
    cruise_speed_m_s: float = 5.0
    acceptance_m: float = 1.0  # WPNAV_RADIUS
    takeoff_tolerance_m: float = 0.5
    rtl_alt_m: float = 15.0
    min_battery_pct: float = 20.0
    spray_servo: int = 9
    spray_relay: int = 0
    spray_rate_l_s: float = 0.05
    refill_wait_s: float = 20.0  # on the ground at a ContinueAfterLand NAV_LAND: refill
    mission_options: int = 0  # MIS_OPTIONS
    auto_options: int = 0  # AUTO_OPTIONS (ArduCopter's default: no arming in AUTO)
    mission_capacity: int = 1000
    # re-request a lost upload item after this (wall clock); None: the firmware's own timing
    # (ArduPilot 1 s, PX4 250 ms), as sim.sitl.mission_server reproduces it
    mission_item_timeout_s: float | None = None
    mission_retries: int = 20

    def __post_init__(self) -> None:
        if not (1 <= self.system_id <= 255 and 0 <= self.component_id <= 255):
            raise ValueError("system/component id out of range")
        if self.cruise_speed_m_s <= 0.0 or self.acceptance_m <= 0.0:
            raise ValueError("cruise speed and acceptance radius must be > 0")
        if not (0 <= self.mission_options < 2**15 and 0 <= self.auto_options < 2**31):
            raise ValueError("mission/auto options out of range")


class Autopilot(CommandHandler):
    """The vehicle: flight model + modes + mission executor + telemetry, fed with messages.

    `ground_m(x, y)` is the terrain height (ENU up) for frame-10 items and AGL; `home` is the
    geodetic position the vehicle boots at (the EKF origin and first home), its `alt_m` the
    ground AMSL there.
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
        self.origin = home
        self.home = home
        self.home_enu = np.zeros(3)
        self.home_locked = False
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
        if self.config.mission_options:
            self.params.set_internal("MIS_OPTIONS", float(self.config.mission_options))
        self.telemetry = Telemetry(self)
        self.current_seq = 1
        self.mission_state = R.MISSION_STATE_NO_MISSION
        self.reached: list[int] = []
        self.spray_log: list[SprayEvent] = []  # the sprayer's own record (sim.sitl.sprayer)
        self.events: list[str] = []
        self._outbox: list[Any] = []
        self._item_phase = "idle"  # "goto", "hold", "landing", "climb"
        self._hold_until_s = 0.0
        self._target_enu: np.ndarray | None = None
        self._rtl_phase = ""
        self._clock_s = float(model.t_s)
        self._armed = bool(model.armed)
        self._idle_since_s: float | None = None
        self._yaw_hold_deg: float | None = None
        self.failure: str | None = None  # why the flight model stopped (crash, flyaway, nan)

    def param(self, name: str, default: float) -> float:
        """Parameter `name` in ArduPilot units (`default` when the store does not have it)."""
        if name in self.params:
            return float(self.params.get(name))
        return default

    # -- time and frames ---------------------------------------------------------------------
    def position_geodetic(self) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_m AMSL) of the vehicle.

        Local-radii approximation at the origin (meridional and normal WGS84 radii, with the Earth's
        curvature drop in altitude): within 1.5 cm of planner.geo's exact pipeline at 300 m from
        home and 8 cm at 1 km, and ~10x cheaper, which matters at 200x real time.
        """
        e, n, u = (float(v) for v in self.model.pos_enu)
        m_r, n_r, lat0, lon0 = self._radii
        lat = lat0 + n / m_r
        lon = lon0 + e / (n_r * math.cos(lat0 + 0.5 * n / m_r))
        alt = self.origin.alt_m + u + (e * e / (2.0 * n_r) + n * n / (2.0 * m_r))
        return math.degrees(lat), math.degrees(lon), alt

    @property
    def _radii(self) -> tuple[float, float, float, float]:
        cached = self.__dict__.get("_radii_cache")
        if cached is None:
            a, f = 6378137.0, 1.0 / 298.257223563
            e2 = f * (2.0 - f)
            lat0 = math.radians(self.origin.lat_deg)
            w = math.sqrt(1.0 - e2 * math.sin(lat0) ** 2)
            cached = (a * (1.0 - e2) / w**3, a / w, lat0, math.radians(self.origin.lon_deg))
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
            if kind in ("MISSION_ITEM", "MISSION_ITEM_INT") and _guided_item(msg):
                out = self.guided_mission_item(msg)
            elif kind.startswith("MISSION_") and kind != "MISSION_SET_CURRENT":
                out = self.server.handle(msg, wall_s)
            elif kind.startswith("PARAM_"):
                out = self.params.handle(msg, wall_s)
            elif kind == "REQUEST_DATA_STREAM":
                out = self.telemetry.request_data_stream(msg)
            elif kind in ("COMMAND_LONG", "COMMAND_INT"):
                out = self._command(msg)
            elif kind == "SET_MODE":
                result = self._set_mode_common(int(msg.base_mode), float(msg.custom_mode))
                out = [self.ack(msg, SET_MODE_ACK, result)]
            elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
                if int(msg.type_mask) & 0b111 != 0b111 and self.mode == Mode.GUIDED:
                    self._guided_goto(int(msg.lat_int), int(msg.lon_int), float(msg.alt),
                                      int(msg.coordinate_frame), change_mode=False,
                                      denied=0)  # fmt: skip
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

    def _mission_changed(self, mission_type: int) -> None:
        if mission_type != MISSION:
            return
        n = len(self.server.lists[MISSION])
        self.current_seq = 1
        self.mission_state = R.MISSION_STATE_NOT_STARTED if n > 1 else R.MISSION_STATE_NO_MISSION
        self.reached.clear()
        self._item_phase = "idle"
        self.telemetry.mission_current_now()


def _guided_item(msg: Any) -> bool:
    """A MISSION_ITEM(_INT) that is a guided command, not part of an upload."""
    return int(msg.current) in _GUIDED_ITEM_FLAGS and int(getattr(msg, "mission_type", 0)) == 0
