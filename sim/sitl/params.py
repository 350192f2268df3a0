"""The SITL's parameters: an ArduCopter-like table and the MAVLink parameter protocol, no I/O.

`ParamStore` holds typed values (ArduPilot's AP_Int8 / AP_Int16 / AP_Int32 / AP_Float, sent
as MAV_PARAM_TYPE_INT8 / INT16 / INT32 / REAL32 with the value cast to a float, as
AP_Param::cast_to_float does) and answers the protocol as GCS_Param.cpp does:

- PARAM_REQUEST_LIST queues every parameter with `param_count` and `param_index`; the queue
  drains a few messages at a time (`due`), as `GCS_MAVLINK::queued_param_send` paces it. Each
  requester has its own queue; a new request restarts that requester's queue.
- PARAM_REQUEST_READ by index (`param_index` >= 0, the reply carries that index) or by name
  (`param_index` = -1, the reply carries -1, as `param_io_timer` does). An unknown name or an
  index out of range gets no answer.
- PARAM_SET of an unknown name, or with NaN / inf, gets no answer (`handle_param_set` returns);
  a read-only one (MIS_TOTAL is AP_PARAM_FLAG_INTERNAL_USE_ONLY in AP_Mission; FENCE_TOTAL and
  RALLY_TOTAL, which ArduPilot lets the legacy FENCE_POINT / RALLY_POINT protocols set, are
  read-only here because this SITL has no such protocol) gets STATUSTEXT "Param write denied
  (NAME)" and PARAM_VALUE with the old value; otherwise the value is stored with
  AP_Param::set_float's conversion (integers: add 0.01 away from zero, truncate, clamp to the
  type's range; REAL32 rounded to float32) and PARAM_VALUE with the stored value (index -1)
  goes to every ground station.

Callbacks registered with `on_change(name, callback)` run after a stored change, so parameters
that mean something in the simulation change it.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.errors import SimulationError
from sim.sitl.version import BANNER

__all__ = [
    "COPTER_PARAMS",
    "INT8",
    "INT16",
    "INT32",
    "REAL32",
    "ParamError",
    "ParamSpec",
    "ParamStore",
    "config_params",
]

log = logging.getLogger(__name__)

INT8 = int(mavlink.MAV_PARAM_TYPE_INT8)  # 2
INT16 = int(mavlink.MAV_PARAM_TYPE_INT16)  # 4
INT32 = int(mavlink.MAV_PARAM_TYPE_INT32)  # 6
REAL32 = int(mavlink.MAV_PARAM_TYPE_REAL32)  # 9
_INT_RANGE: dict[int, tuple[int, int]] = {
    INT8: (-(2**7), 2**7 - 1),
    INT16: (-(2**15), 2**15 - 1),
    INT32: (-(2**31), 2**31 - 1),
}


class ParamError(SimulationError):
    """A parameter that does not exist, is read-only, or a value that cannot be stored."""


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamSpec:
    """One parameter: name (<= 16 characters), default, MAV_PARAM_TYPE, read-only flag."""

    name: str
    default: float
    type: int
    read_only: bool = False

    def __post_init__(self) -> None:
        if not 1 <= len(self.name) <= 16 or not self.name.isascii():
            raise ValueError(f"parameter name {self.name!r} must be 1..16 ASCII characters")
        if self.type not in (*_INT_RANGE, REAL32):
            raise ValueError(f"{self.name}: unsupported MAV_PARAM_TYPE {self.type}")
        if self.type != REAL32 and convert(self.default, self.type) != self.default:
            raise ValueError(f"{self.name}: default {self.default} does not fit its type")


def convert(value: float, param_type: int) -> float:
    """`value` as the parameter type stores it (AP_Param::set_float): integers add 0.01 away
    from zero, truncate and clamp to the type's range; REAL32 rounds to float32."""
    if param_type == REAL32:
        return float(struct.unpack("<f", struct.pack("<f", value))[0])
    lo, hi = _INT_RANGE[param_type]
    nudged = value + (0.01 if value >= 0.0 else -0.01)
    return float(min(max(math.trunc(nudged), lo), hi))


def _p(name: str, default: float, kind: int, *, read_only: bool = False) -> ParamSpec:
    return ParamSpec(name=name, default=default, type=kind, read_only=read_only)


def _streams(prefix: str, rates: Sequence[int]) -> list[ParamSpec]:
    names = ("RAW_SENS", "EXT_STAT", "RC_CHAN", "RAW_CTRL", "POSITION", "EXTRA1", "EXTRA2",
             "EXTRA3", "PARAMS", "ADSB")  # fmt: skip
    return [_p(f"{prefix}{n}", float(r), INT16) for n, r in zip(names, rates, strict=True)]


#: ArduCopter 4.5 parameters (names, types and defaults from ArduCopter/Parameters.cpp and the
#: libraries' var_info tables), set up as the simulated sprayer: a quad X with SPRAY_ENABLE = 1
#: and the battery monitor on. Units are ArduPilot's (cm, cm/s, centidegrees, ms, mAh, V).
COPTER_PARAMS: tuple[ParamSpec, ...] = (
    _p("FORMAT_VERSION", 120, INT16),
    _p("SYSID_THISMAV", 1, INT16),
    _p("SYSID_MYGCS", 255, INT16),
    _p("SYSID_ENFORCE", 0, INT8),
    _p("FRAME_CLASS", 1, INT8),
    _p("FRAME_TYPE", 1, INT8),
    _p("PILOT_THR_FILT", 0, REAL32),
    _p("PILOT_TKOFF_ALT", 0, REAL32),
    _p("PILOT_THR_BHV", 0, INT16),
    _p("PILOT_SPEED_UP", 250, INT16),
    _p("PILOT_SPEED_DN", 0, INT16),
    _p("PILOT_ACCEL_Z", 250, INT16),
    _p("PILOT_Y_RATE", 202.5, REAL32),
    _p("ANGLE_MAX", 3000, INT16),
    _p("THR_DZ", 100, INT16),
    _p("FLTMODE_CH", 5, INT8),
    _p("FLTMODE1", 0, INT8),
    _p("FLTMODE2", 0, INT8),
    _p("FLTMODE3", 0, INT8),
    _p("FLTMODE4", 0, INT8),
    _p("FLTMODE5", 0, INT8),
    _p("FLTMODE6", 0, INT8),
    _p("INITIAL_MODE", 0, INT8),
    _p("DISARM_DELAY", 10, INT8),
    _p("LAND_SPEED", 50, INT16),
    _p("LAND_SPEED_HIGH", 0, INT16),
    _p("LAND_ALT_LOW", 1000, INT16),
    _p("LAND_REPOSITION", 1, INT8),
    _p("RTL_ALT", 1500, INT32),
    _p("RTL_ALT_FINAL", 0, INT16),
    _p("RTL_CLIMB_MIN", 0, INT16),
    _p("RTL_SPEED", 0, INT16),
    _p("RTL_LOIT_TIME", 5000, INT32),
    _p("RTL_CONE_SLOPE", 3, REAL32),
    _p("RTL_ALT_TYPE", 0, INT8),
    _p("RTL_OPTIONS", 0, INT32),
    _p("WPNAV_SPEED", 1000, REAL32),
    _p("WPNAV_RADIUS", 200, REAL32),
    _p("WPNAV_SPEED_UP", 250, REAL32),
    _p("WPNAV_SPEED_DN", 150, REAL32),
    _p("WPNAV_ACCEL", 250, REAL32),
    _p("WPNAV_ACCEL_Z", 100, REAL32),
    _p("WPNAV_JERK", 1, REAL32),
    _p("WPNAV_RFND_USE", 1, INT8),
    _p("WPNAV_TER_MARGIN", 10, REAL32),
    _p("WP_YAW_BEHAVIOR", 2, INT8),
    _p("WP_NAVALT_MIN", 0, REAL32),
    _p("LOIT_SPEED", 1250, REAL32),
    _p("LOIT_ACC_MAX", 500, REAL32),
    _p("LOIT_BRK_ACCEL", 250, REAL32),
    _p("GUID_TIMEOUT", 3, REAL32),
    _p("GUID_OPTIONS", 0, INT32),
    _p("MIS_TOTAL", 0, INT16, read_only=True),
    _p("MIS_RESTART", 0, INT8),
    _p("MIS_OPTIONS", 0, INT16),
    _p("FENCE_ENABLE", 0, INT8),
    _p("FENCE_TYPE", 7, INT8),
    _p("FENCE_ACTION", 1, INT8),
    _p("FENCE_ALT_MAX", 100, REAL32),
    _p("FENCE_ALT_MIN", -10, REAL32),
    _p("FENCE_RADIUS", 300, REAL32),
    _p("FENCE_MARGIN", 2, REAL32),
    _p("FENCE_TOTAL", 0, INT8, read_only=True),
    _p("FENCE_RET_RALLY", 0, INT8),
    _p("FENCE_RET_ALT", 0, INT16),
    _p("FENCE_AUTOENABLE", 0, INT8),
    _p("FENCE_OPTIONS", 0, INT16),
    _p("RALLY_TOTAL", 0, INT8, read_only=True),
    _p("RALLY_LIMIT_KM", 0.3, REAL32),
    _p("RALLY_INCL_HOME", 1, INT8),
    _p("BATT_MONITOR", 4, INT8),
    _p("BATT_CAPACITY", 10000, INT32),
    _p("BATT_SERIAL_NUM", -1, INT32),
    _p("BATT_LOW_TIMER", 10, INT8),
    _p("BATT_FS_VOLTSRC", 0, INT8),
    _p("BATT_LOW_VOLT", 14.0, REAL32),
    _p("BATT_LOW_MAH", 0, REAL32),
    _p("BATT_CRT_VOLT", 13.2, REAL32),
    _p("BATT_CRT_MAH", 0, REAL32),
    _p("BATT_FS_LOW_ACT", 2, INT8),
    _p("BATT_FS_CRT_ACT", 1, INT8),
    _p("BATT_ARM_VOLT", 0, REAL32),
    _p("BATT_ARM_MAH", 0, INT32),
    _p("BATT_VOLT_MULT", 10.1, REAL32),
    _p("BATT_AMP_PERVLT", 17, REAL32),
    _p("FS_THR_ENABLE", 1, INT8),
    _p("FS_THR_VALUE", 975, INT16),
    _p("FS_GCS_ENABLE", 0, INT8),
    _p("FS_GCS_TIMEOUT", 5, REAL32),
    _p("FS_EKF_ACTION", 1, INT8),
    _p("FS_EKF_THRESH", 0.8, REAL32),
    _p("FS_CRASH_CHECK", 1, INT8),
    _p("FS_VIBE_ENABLE", 1, INT8),
    _p("FS_DR_ENABLE", 2, INT8),
    _p("FS_OPTIONS", 0, INT32),
    _p("SPRAY_ENABLE", 1, INT8),
    _p("SPRAY_PUMP_RATE", 10, REAL32),
    _p("SPRAY_SPINNER", 1500, INT16),
    # a spot sprayer: AC_Sprayer::update pumps only at or above SPRAY_SPEED_MIN (default 100
    # cm/s) and at SPRAY_PUMP_MIN % when slow, so hovering over a plant needs 0 and > 0
    _p("SPRAY_SPEED_MIN", 0, REAL32),
    _p("SPRAY_PUMP_MIN", 50, INT8),
    _p("ARMING_CHECK", 1, INT32),
    _p("ARMING_RUDDER", 2, INT8),
    _p("ARMING_ACCTHRESH", 0.75, REAL32),
    _p("ARMING_MIS_ITEMS", 0, INT32),
    _p("ARMING_OPTIONS", 0, INT32),
    _p("AHRS_EKF_TYPE", 3, INT8),
    _p("AHRS_GPS_USE", 1, INT8),
    _p("AHRS_ORIENTATION", 0, INT8),
    _p("AHRS_WIND_MAX", 0, INT8),
    _p("EK2_ENABLE", 0, INT8),
    _p("EK3_ENABLE", 1, INT8),
    _p("EK3_SRC1_POSXY", 3, INT8),
    _p("EK3_SRC1_VELXY", 3, INT8),
    _p("EK3_SRC1_POSZ", 1, INT8),
    _p("EK3_SRC1_VELZ", 3, INT8),
    _p("EK3_SRC1_YAW", 1, INT8),
    _p("GPS_TYPE", 1, INT8),
    _p("GPS_TYPE2", 0, INT8),
    _p("GPS_AUTO_SWITCH", 1, INT8),
    _p("GPS_MIN_ELEV", -100, INT8),
    _p("GPS_GNSS_MODE", 0, INT8),
    _p("GPS_RATE_MS", 200, INT16),
    _p("GPS_HDOP_GOOD", 140, INT16),
    _p("COMPASS_ENABLE", 1, INT8),
    _p("COMPASS_USE", 1, INT8),
    _p("INS_ACCEL_FILTER", 20, INT16),
    _p("INS_GYRO_FILTER", 20, INT16),
    _p("SCHED_LOOP_RATE", 400, INT16),
    _p("LOG_BITMASK", 176126, INT32),
    _p("LOG_DISARMED", 0, INT8),
    _p("SERIAL0_BAUD", 115, INT32),
    _p("SERIAL0_PROTOCOL", 2, INT8),
    _p("SERIAL1_BAUD", 57, INT32),
    _p("SERIAL1_PROTOCOL", 2, INT8),
    _p("TERRAIN_ENABLE", 1, INT8),
    _p("TERRAIN_SPACING", 100, INT16),
    _p("MOT_SPIN_ARM", 0.1, REAL32),
    _p("MOT_SPIN_MIN", 0.15, REAL32),
    _p("MOT_THST_HOVER", 0.35, REAL32),
    _p("MOT_BAT_VOLT_MAX", 0, REAL32),
    _p("MOT_BAT_VOLT_MIN", 0, REAL32),
    _p("SERVO9_FUNCTION", 22, INT16),
    _p("SERVO10_FUNCTION", 23, INT16),
    _p("RELAY1_FUNCTION", 0, INT8),
    *_streams("SR0_", (0, 2, 0, 0, 10, 10, 4, 2, 10, 0)),
    *_streams("SR1_", (1, 1, 1, 1, 1, 1, 1, 1, 10, 0)),
)


class _Config(Protocol):
    """What `config_params` reads (sim.sitl.autopilot.AutopilotConfig has it)."""

    @property
    def system_id(self) -> int: ...
    @property
    def cruise_speed_m_s(self) -> float: ...
    @property
    def acceptance_m(self) -> float: ...
    @property
    def rtl_alt_m(self) -> float: ...
    @property
    def spray_servo(self) -> int: ...


def config_params(config: _Config) -> dict[str, float]:
    """The parameter values an AutopilotConfig stands for (ArduPilot units: cm, cm/s)."""
    values = {
        "SYSID_THISMAV": float(config.system_id),
        "WPNAV_SPEED": round(config.cruise_speed_m_s * 100.0, 3),
        "WPNAV_RADIUS": round(config.acceptance_m * 100.0, 3),
        "RTL_ALT": round(config.rtl_alt_m * 100.0),
    }
    if 9 <= config.spray_servo <= 10:  # SERVOn_FUNCTION 22 = SprayerPump
        values["SERVO9_FUNCTION"] = 22.0 if config.spray_servo == 9 else 0.0
        values["SERVO10_FUNCTION"] = 22.0 if config.spray_servo == 10 else 23.0
    return values


def _names(specs: Iterable[ParamSpec]) -> list[str]:
    return [s.name for s in specs]


class ParamStore:
    """Typed parameter values plus the PARAM_* protocol (`handle`, `due`).

    `overrides` replaces defaults (stored with the type's conversion). `mav` is the pymavlink
    MAVLink object used to encode replies; the I/O layer may replace it. `banner` lines go out
    as STATUSTEXT at each PARAM_REQUEST_LIST (GCS_MAVLINK::send_banner). `requester` is set by
    the I/O layer to the sender of the message it hands to `handle`: a list download goes to
    that requester only (`due` returns (message, requester) pairs; requester None means "every
    ground station").
    """

    #: PARAM_VALUE messages per requester per second while a list download runs.
    LIST_RATE_HZ = 1000.0
    #: at most this many per `due` call (ArduPilot: a few per update of the channel).
    LIST_BURST = 40

    def __init__(
        self,
        specs: Sequence[ParamSpec] = COPTER_PARAMS,
        overrides: Mapping[str, float] | None = None,
        *,
        mav: Any | None = None,
        banner: Sequence[str] = BANNER,
    ) -> None:
        if len(set(_names(specs))) != len(specs):
            raise ValueError("duplicate parameter names")
        self.specs: tuple[ParamSpec, ...] = tuple(specs)
        self._index = {s.name: i for i, s in enumerate(self.specs)}
        self._values = [convert(s.default, s.type) for s in self.specs]
        self._callbacks: dict[str, list[Callable[[str, float], None]]] = {}
        self._bound: dict[str, Callable[[], float]] = {}
        self.mav = mav or mavlink.MAVLink(None, 1, 1)
        self.banner = tuple(banner)
        self.requester: object = None
        self._lists: dict[object, tuple[int, float]] = {}  # requester -> (next index, wall s)
        self._broadcast: list[Any] = []
        for name, value in (overrides or {}).items():
            self._store(name, value, internal=True)

    # -- values -------------------------------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.specs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def names(self) -> list[str]:
        return _names(self.specs)

    def spec(self, name: str) -> ParamSpec:
        try:
            return self.specs[self._index[name]]
        except KeyError:
            raise ParamError(f"no parameter {name!r}") from None

    def get(self, name: str) -> float:
        """The stored value (a float even for integer types, as on the wire)."""
        try:
            i = self._index[name]
        except KeyError:
            raise ParamError(f"no parameter {name!r}") from None
        source = self._bound.get(name)
        if source is not None:
            return convert(float(source()), self.specs[i].type)
        return self._values[i]

    def bind(self, name: str, source: Callable[[], float]) -> None:
        """Make a read-only parameter show a live vehicle value (MIS_TOTAL: the mission's item
        count, as AP_Mission keeps it)."""
        if not self.spec(name).read_only:
            raise ParamError(f"only a read-only parameter can follow the vehicle: {name}")
        self._bound[name] = source

    def set(self, name: str, value: float) -> float:
        """Store `value` as a ground station's PARAM_SET would; return what was stored.

        Raises ParamError for an unknown or read-only name or a NaN / infinite value.
        Change callbacks run when the stored value changed.
        """
        return self._store(name, value, internal=False)

    def set_internal(self, name: str, value: float) -> float:
        """Store a value the vehicle itself keeps (read-only ones such as MIS_TOTAL too)."""
        return self._store(name, value, internal=True)

    def on_change(self, name: str, callback: Callable[[str, float], None]) -> None:
        """Call `callback(name, new_value)` after every change of `name`'s stored value."""
        self.spec(name)
        self._callbacks.setdefault(name, []).append(callback)

    def _store(self, name: str, value: float, *, internal: bool) -> float:
        spec = self.spec(name)
        if spec.read_only and not internal:
            raise ParamError(f"parameter {name} is read-only")
        if not math.isfinite(value):
            raise ParamError(f"parameter {name}: {value} is not a number")
        stored = convert(float(value), spec.type)
        i = self._index[name]
        old, self._values[i] = self._values[i], stored
        if stored != old:
            for callback in self._callbacks.get(name, ()):
                callback(name, stored)
        return stored

    # -- protocol -----------------------------------------------------------------------------
    def param_value(self, name: str, index: int) -> Any:
        spec = self.spec(name)
        return self.mav.param_value_encode(
            name.encode(), self.get(name), spec.type, self.count, index & 0xFFFF
        )

    def handle(self, msg: Any, wall_s: float) -> list[Any]:
        """Answer PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET (others: [])."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self._lists[self.requester] = (0, wall_s)
            return [self.mav.statustext_encode(mavlink.MAV_SEVERITY_INFO, line[:50].encode())
                    for line in self.banner]  # fmt: skip
        if kind == "PARAM_REQUEST_READ":
            return self._read(msg)
        if kind == "PARAM_SET":
            return self._param_set(msg)
        return []

    def _read(self, msg: Any) -> list[Any]:
        index = int(msg.param_index)
        if index >= 0:
            if index >= self.count:
                return []
            return [self.param_value(self.specs[index].name, index)]
        name = _decode_id(msg.param_id)
        if name not in self._index:
            return []
        return [self.param_value(name, -1)]

    def _param_set(self, msg: Any) -> list[Any]:
        name = _decode_id(msg.param_id)
        value = float(msg.param_value)
        if name not in self._index or not math.isfinite(value):
            log.info("PARAM_SET %r = %r ignored (unknown name or not a number)", name, value)
            return []
        if self.spec(name).read_only:
            text = f"Param write denied ({name})"
            return [
                self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, text.encode()),
                self.param_value(name, -1),
            ]
        stored = self.set(name, value)
        log.info("parameter %s set to %g", name, stored)
        self._broadcast.append(self.param_value(name, -1))
        return []

    def due(self, wall_s: float) -> list[tuple[Any, object]]:
        """Messages to send now: PARAM_SET echoes (to everyone: requester None) and the next
        part of each running list download (to its requester)."""
        out: list[tuple[Any, object]] = [(m, None) for m in self._broadcast]
        self._broadcast.clear()
        for requester, (start, since_s) in list(self._lists.items()):
            allowed = max(1, min(self.LIST_BURST, int((wall_s - since_s) * self.LIST_RATE_HZ)))
            stop = min(self.count, start + allowed)
            out += [(self.param_value(self.specs[i].name, i), requester)
                    for i in range(start, stop)]  # fmt: skip
            if stop >= self.count:
                del self._lists[requester]
            else:
                self._lists[requester] = (stop, wall_s)
        return out

    @property
    def sending(self) -> bool:
        """True while a list download is still running."""
        return bool(self._lists)


def _decode_id(raw: object) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.split("\x00", 1)[0]
