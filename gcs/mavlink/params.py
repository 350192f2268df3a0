"""The MAVLink parameter protocol, client side: state machines with no I/O, and functions on a link.

`ParamRead` (PARAM_REQUEST_READ by name or index), `ParamWrite` (PARAM_SET, confirmed by the
PARAM_VALUE the vehicle answers with) and `ParamList` (PARAM_REQUEST_LIST, then
PARAM_REQUEST_READ by index for every index that did not arrive) are driven like the mission
transfers: `start(now_s)`, `on_message(msg, now_s)`, `on_tick(now_s)` return the messages to
send; `done`, `error` and `result` tell the outcome. Every one is bounded: retries on a timer,
and an overall deadline for the list. `read_param`, `set_param` and `list_params` run them on an
open link (gcs.mavlink.link.Link, or anything with the same few methods).

Values are typed. ArduPilot sends every value as a float holding the number (AP_Param's
`cast_to_float`, GCS_Param.cpp) and advertises MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST; PX4
advertises PARAM_ENCODE_BYTEWISE: an INT32 parameter travels as the four bytes of the integer
reinterpreted as a float (QGroundControl and MAVSDK decode it that way). `encoding_for` picks the
encoding from the capabilities in AUTOPILOT_VERSION (without them: bytewise for PX4, C cast
otherwise); `encode_value` / `decode_value` convert.

ArduPilot answers nothing for an unknown name (GCS_Param.cpp `param_io_timer` and
`handle_param_set` return), so "no such parameter" and "the link lost every answer" look the same:
ParamNotFoundError says both. A PARAM_SET is confirmed only by a PARAM_VALUE carrying the stored
value; a vehicle that keeps the old value (a read-only parameter) gives ParamError with both.

`check_mission_params` is what `gcs upload` asks before uploading: a mission that lands to
refill and then continues needs ArduCopter's MIS_OPTIONS bit 2 (ContinueAfterLand,
AP_MISSION_MASK_CONTINUE_AFTER_LAND in AP_Mission.h); it is read, and set only when asked.
ArduCopter's ModeAuto::verify_land disarms after a mission landing unless
`continue_after_land_check_for_takeoff()` holds: the bit set and the next NAV command (DO items
and NAV_DELAY skipped) a NAV_TAKEOFF; a landing followed by anything else is refused.
"""

from __future__ import annotations

import fnmatch
import logging
import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import MissionParamsError, ParamError, ParamNotFoundError
from gcs.mission.items import Mission

__all__ = [
    "CONTINUE_AFTER_LAND",
    "Encoding",
    "ParamConfig",
    "ParamList",
    "ParamRead",
    "ParamValue",
    "ParamWrite",
    "check_mission_params",
    "check_name",
    "decode_value",
    "encode_value",
    "encoding_for",
    "list_params",
    "needs_continue_after_land",
    "read_param",
    "set_param",
]

log = logging.getLogger(__name__)

#: MIS_OPTIONS bit 2: the mission continues after a NAV_LAND (AP_Mission.h).
CONTINUE_AFTER_LAND = 1 << 2

REAL32 = int(mavlink.MAV_PARAM_TYPE_REAL32)
_INT_FORMATS: dict[int, tuple[str, int, int]] = {
    int(mavlink.MAV_PARAM_TYPE_UINT8): ("<B", 0, 2**8 - 1),
    int(mavlink.MAV_PARAM_TYPE_INT8): ("<b", -(2**7), 2**7 - 1),
    int(mavlink.MAV_PARAM_TYPE_UINT16): ("<H", 0, 2**16 - 1),
    int(mavlink.MAV_PARAM_TYPE_INT16): ("<h", -(2**15), 2**15 - 1),
    int(mavlink.MAV_PARAM_TYPE_UINT32): ("<I", 0, 2**32 - 1),
    int(mavlink.MAV_PARAM_TYPE_INT32): ("<i", -(2**31), 2**31 - 1),
}
_TYPE_NAMES = {v: k for k, v in {
    "UINT8": 1, "INT8": 2, "UINT16": 3, "INT16": 4, "UINT32": 5, "INT32": 6, "REAL32": 9,
}.items()}  # fmt: skip
_CAP_BYTEWISE = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
_CAP_C_CAST = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)


class Encoding(Enum):
    """How integer parameter values travel in PARAM_VALUE / PARAM_SET's float field."""

    C_CAST = "c_cast"  # ArduPilot: the float holds the number
    BYTEWISE = "bytewise"  # PX4: the float's four bytes are the integer's


def encoding_for(capabilities: int, firmware: str) -> Encoding:
    """The encoding a vehicle uses, from AUTOPILOT_VERSION's capabilities (firmware otherwise)."""
    if capabilities & _CAP_C_CAST:
        return Encoding.C_CAST
    if capabilities & _CAP_BYTEWISE:
        return Encoding.BYTEWISE
    return Encoding.BYTEWISE if firmware == "px4" else Encoding.C_CAST


def _f32(value: float) -> float:
    return float(struct.unpack("<f", struct.pack("<f", value))[0])


def encode_value(value: float, param_type: int, encoding: Encoding) -> float:
    """The float to put in PARAM_SET for `value` of MAV_PARAM_TYPE `param_type`.

    Integer types need an integral value in the type's range (ParamError otherwise).
    """
    if param_type not in _INT_FORMATS:
        if not math.isfinite(value):
            raise ParamError(f"parameter value {value} is not a finite number")
        return _f32(value)
    fmt, lo, hi = _INT_FORMATS[param_type]
    if not math.isfinite(value) or value != math.floor(value):
        raise ParamError(f"{value:g} is not an integer, the parameter is {type_name(param_type)}")
    number = int(value)
    if not lo <= number <= hi:
        raise ParamError(f"{number} is outside {lo}..{hi} ({type_name(param_type)})")
    if encoding is Encoding.C_CAST:
        return float(number)
    raw = struct.pack(fmt, number).ljust(4, b"\x00")
    return float(struct.unpack("<f", raw)[0])


def decode_value(raw: float, param_type: int, encoding: Encoding) -> float:
    """The parameter's value from PARAM_VALUE's float (an integral float for integer types)."""
    if param_type not in _INT_FORMATS:
        return _f32(raw)
    fmt, _lo, _hi = _INT_FORMATS[param_type]
    if encoding is Encoding.C_CAST:
        return float(round(raw)) if math.isfinite(raw) else raw
    data = struct.pack("<f", raw)[: struct.calcsize(fmt)]
    return float(struct.unpack(fmt, data)[0])


def type_name(param_type: int) -> str:
    return _TYPE_NAMES.get(param_type, f"type {param_type}")


def _param_id(raw: object) -> str:
    if isinstance(raw, bytes):
        return raw.split(b"\x00", 1)[0].decode("ascii", "replace")
    return str(raw).split("\x00", 1)[0]


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamValue:
    """One parameter as the vehicle reported it."""

    name: str
    value: float  # integral for the integer types
    param_type: int  # MAV_PARAM_TYPE
    index: int  # -1 when the vehicle did not say
    count: int

    @property
    def type_name(self) -> str:
        return type_name(self.param_type)

    def text(self) -> str:
        """The value as an operator reads it: integers without a fraction."""
        if self.param_type in _INT_FORMATS:
            return str(int(self.value))
        return f"{self.value:.7g}"


@dataclass(frozen=True, slots=True, kw_only=True)
class ParamConfig:
    """Addressing, encoding and timing (s) of parameter requests."""

    target_system: int = 1
    target_component: int = 1
    encoding: Encoding = Encoding.C_CAST
    timeout_s: float = 1.0  # per request
    retries: int = 3
    list_gap_s: float = 0.5  # silence during a list before missing indices are requested
    list_batch: int = 10  # missing indices requested per round
    list_base_s: float = 10.0
    list_per_param_s: float = 0.05
    list_max_s: float = 120.0

    def __post_init__(self) -> None:
        if self.timeout_s <= 0.0 or self.retries < 0 or self.list_gap_s <= 0.0:
            raise ParamError("parameter timeouts must be > 0 and retries >= 0")


class _ParamTransfer:
    def __init__(self, config: ParamConfig, mav: Any | None) -> None:
        self.config = config
        self.mav = mav if mav is not None else mavlink.MAVLink(None, 255, 190)
        self.done = False
        self.error: ParamError | None = None
        self._deadline_s = 0.0
        self._retries_left = config.retries

    @property
    def deadline_s(self) -> float:
        return self._deadline_s

    def _finish(self, error: ParamError | None) -> None:
        self.done = True
        self.error = error

    def _from_target(self, msg: Any) -> bool:
        cfg = self.config
        if cfg.target_system and msg.get_srcSystem() != cfg.target_system:
            return False
        return not cfg.target_component or msg.get_srcComponent() == cfg.target_component

    def _value(self, msg: Any) -> ParamValue:
        ptype = int(msg.param_type)
        index = int(msg.param_index)
        return ParamValue(
            name=_param_id(msg.param_id),
            value=decode_value(float(msg.param_value), ptype, self.config.encoding),
            param_type=ptype,
            index=-1 if index in (-1, 65535) else index,
            count=int(msg.param_count),
        )

    def _read_request(self, name: str, index: int = -1) -> Any:
        cfg = self.config
        return self.mav.param_request_read_encode(
            cfg.target_system, cfg.target_component, name.encode("ascii"), index
        )


class ParamRead(_ParamTransfer):
    """PARAM_REQUEST_READ one parameter by `name` (or by `index` when name is empty)."""

    def __init__(
        self, name: str, config: ParamConfig, *, index: int = -1, mav: Any | None = None
    ) -> None:
        super().__init__(config, mav)
        self.name = name
        self.index = index
        self.result: ParamValue | None = None

    def start(self, now_s: float) -> list[Any]:
        self._deadline_s = now_s + self.config.timeout_s
        return [self._read_request(self.name, self.index if not self.name else -1)]

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        del now_s
        if self.done or msg.get_type() != "PARAM_VALUE" or not self._from_target(msg):
            return []
        value = self._value(msg)
        if (self.name and value.name == self.name) or (not self.name and value.index == self.index):
            self.result = value
            self._finish(None)
        return []

    def on_tick(self, now_s: float) -> list[Any]:
        if self.done or now_s < self._deadline_s:
            return []
        if self._retries_left <= 0:
            what = self.name or f"index {self.index}"
            self._finish(
                ParamNotFoundError(
                    f"no answer for parameter {what} after {self.config.retries + 1} requests: "
                    "the vehicle has no such parameter, or the link loses its answers"
                )
            )
            return []
        self._retries_left -= 1
        return self.start(now_s)


class ParamWrite(_ParamTransfer):
    """PARAM_SET `name` to `value` of `param_type`; done when PARAM_VALUE shows the stored value."""

    def __init__(
        self,
        name: str,
        value: float,
        param_type: int,
        config: ParamConfig,
        *,
        mav: Any | None = None,
    ) -> None:
        super().__init__(config, mav)
        self.name = name
        self.value = value
        self.param_type = param_type
        self.wire_value = encode_value(value, param_type, config.encoding)
        self.expected = decode_value(self.wire_value, param_type, config.encoding)
        self.result: ParamValue | None = None
        self._kept: ParamValue | None = None

    def start(self, now_s: float) -> list[Any]:
        cfg = self.config
        self._deadline_s = now_s + cfg.timeout_s
        return [
            self.mav.param_set_encode(
                cfg.target_system,
                cfg.target_component,
                self.name.encode("ascii"),
                self.wire_value,
                self.param_type,
            )
        ]

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        del now_s
        if self.done or msg.get_type() != "PARAM_VALUE" or not self._from_target(msg):
            return []
        value = self._value(msg)
        if value.name != self.name:
            return []
        if value.value == self.expected:
            self.result = value
            self._finish(None)
        else:  # an old value (refused, or a PARAM_VALUE sent before ours was handled)
            self._kept = value
        return []

    def on_tick(self, now_s: float) -> list[Any]:
        if self.done or now_s < self._deadline_s:
            return []
        if self._retries_left <= 0:
            kept = self._kept
            if kept is not None:
                self._finish(
                    ParamError(
                        f"the vehicle kept {self.name} = {kept.text()} (asked for "
                        f"{_plain(self.expected)}): it refused the value (read-only? out of range?)"
                    )
                )
            else:
                self._finish(
                    ParamNotFoundError(
                        f"no answer to setting {self.name} after {self.config.retries + 1} tries"
                    )
                )
            return []
        self._retries_left -= 1
        return self.start(now_s)


def _plain(value: float) -> str:
    return str(int(value)) if value == math.floor(value) and abs(value) < 2**53 else f"{value:.7g}"


class ParamList(_ParamTransfer):
    """PARAM_REQUEST_LIST; every index that did not arrive is asked for again by index."""

    def __init__(self, config: ParamConfig, *, mav: Any | None = None) -> None:
        super().__init__(config, mav)
        self.count: int | None = None
        self.received: dict[int, ParamValue] = {}
        self.progress: Callable[[int, int], None] | None = None
        self._overall_s = math.inf
        self._started_s = 0.0
        self._last_s = 0.0

    @property
    def deadline_s(self) -> float:
        return min(self._deadline_s, self._overall_s)

    @property
    def result(self) -> list[ParamValue]:
        return [self.received[i] for i in sorted(self.received)]

    def start(self, now_s: float) -> list[Any]:
        cfg = self.config
        self._started_s = self._last_s = now_s
        self._overall_s = now_s + cfg.list_base_s
        self._deadline_s = now_s + cfg.timeout_s
        return [self.mav.param_request_list_encode(cfg.target_system, cfg.target_component)]

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or msg.get_type() != "PARAM_VALUE" or not self._from_target(msg):
            return []
        value = self._value(msg)
        if value.count <= 0 or value.index < 0 or value.index >= value.count:
            return []  # an answer to someone's PARAM_SET (index -1)
        if self.count != value.count:
            if self.count is not None:
                self.received.clear()
            self.count = value.count
            cfg = self.config
            budget = min(cfg.list_base_s + cfg.list_per_param_s * value.count, cfg.list_max_s)
            self._overall_s = self._started_s + budget
        progressed = value.index not in self.received
        self.received[value.index] = value
        self._last_s = now_s
        self._deadline_s = now_s + self.config.list_gap_s
        if progressed:
            self._retries_left = self.config.retries
            if self.progress is not None:
                self.progress(len(self.received), self.count)
        if len(self.received) == self.count:
            self._finish(None)
        return []

    def _missing(self) -> list[int]:
        return [i for i in range(self.count or 0) if i not in self.received]

    def on_tick(self, now_s: float) -> list[Any]:
        if self.done:
            return []
        if now_s >= self._overall_s:
            got = f"{len(self.received)} of {self.count}" if self.count else "none"
            self._finish(
                ParamError(
                    f"the parameter list did not complete within "
                    f"{self._overall_s - self._started_s:.0f} s ({got} received)"
                )
            )
            return []
        if now_s < self._deadline_s:
            return []
        if self._retries_left <= 0:
            self._finish(
                ParamError(
                    "the vehicle stopped sending parameters "
                    f"({len(self.received)} of {self.count or '?'} received)"
                )
            )
            return []
        self._retries_left -= 1
        self._deadline_s = now_s + self.config.timeout_s
        if self.count is None:
            cfg = self.config
            return [self.mav.param_request_list_encode(cfg.target_system, cfg.target_component)]
        batch = self._missing()[: self.config.list_batch]
        return [self._read_request("", index) for index in batch]


# -- on a link -------------------------------------------------------------------------------


class LinkLike(Protocol):
    """What the functions below need of gcs.mavlink.link.Link."""

    @property
    def mav(self) -> Any: ...

    def send(self, msg: Any) -> None: ...

    def recv(self, timeout_s: float) -> Any | None: ...

    def heartbeat(self, now_s: float | None = None) -> None: ...

    def run(self, transfer: Any) -> None: ...

    def param_config(self) -> ParamConfig: ...


_Transfer = ParamRead | ParamWrite | ParamList


def run(link: LinkLike, transfer: _Transfer) -> None:
    """Drive a parameter transfer on `link` to its end (the link's own loop, as for missions);
    raises its ParamError."""
    link.run(transfer)


def check_name(name: str) -> str:
    """The parameter name in upper case; ParamError unless 1..16 ASCII characters."""
    text = name.strip().upper()
    if not text or len(text) > 16 or not text.isascii():
        raise ParamError(f"parameter name {name!r} must be 1 to 16 ASCII characters")
    return text


def read_param(link: LinkLike, name: str) -> ParamValue:
    """The parameter `name` (ParamNotFoundError when the vehicle never answers for it)."""
    transfer = ParamRead(check_name(name), link.param_config(), mav=link.mav)
    run(link, transfer)
    assert transfer.result is not None
    return transfer.result


def set_param(link: LinkLike, name: str, value: float) -> tuple[ParamValue, ParamValue]:
    """Set `name` to `value` (typed as the vehicle reports it); (before, stored after)."""
    before = read_param(link, name)
    transfer = ParamWrite(before.name, value, before.param_type, link.param_config(), mav=link.mav)
    run(link, transfer)
    assert transfer.result is not None
    return before, transfer.result


def list_params(
    link: LinkLike,
    pattern: str = "*",
    *,
    progress: Callable[[int, int], None] | None = None,
) -> list[ParamValue]:
    """Every parameter whose name matches the glob `pattern` (case-insensitive), by name."""
    transfer = ParamList(link.param_config(), mav=link.mav)
    transfer.progress = progress
    run(link, transfer)
    wanted = pattern.upper()
    return sorted(
        (p for p in transfer.result if fnmatch.fnmatchcase(p.name.upper(), wanted)),
        key=lambda p: p.name,
    )


# -- what a mission needs ----------------------------------------------------------------------

_NAV_LAND = 21
_NAV_TAKEOFF = 22
_NAV_DELAY = 93
_NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands up to this id are NAV commands


def _land_not_followed_by_takeoff(items: Sequence[Any]) -> int | None:
    """The index of a NAV_LAND whose next NAV command (DO items and NAV_DELAY skipped, as
    AP_Mission::is_takeoff_next does) exists but is not NAV_TAKEOFF, else None."""
    for i, item in enumerate(items):
        if int(item.command) != _NAV_LAND:
            continue
        for later in items[i + 1 :]:
            command = int(later.command)
            if command > _NAV_LAST or command == _NAV_DELAY:
                continue
            if command != _NAV_TAKEOFF:
                return i
            break
    return None


def needs_continue_after_land(items: Sequence[Any]) -> bool:
    """True when a NAV_LAND is followed by another NAV command (a refill landing)."""
    landed = False
    for item in items:
        if landed and int(item.command) <= _NAV_LAST:
            return True
        landed = landed or int(item.command) == _NAV_LAND
    return False


def check_mission_params(
    link: LinkLike, mission: Mission, *, firmware: str, set_params: bool = False
) -> tuple[str, ...]:
    """Check (and with `set_params`, set) the parameters `mission` needs on this firmware.

    ArduCopter stops (disarms) after a mission NAV_LAND unless MIS_OPTIONS bit 2
    (ContinueAfterLand) is set, so a mission that lands to refill and continues needs it
    (MissionParamsError when it is missing and not set). A mission with a geofence needs the
    FENCE_ parameters to enforce it (fence_params: set, or a "note:" line, never refused).
    Returns one line per parameter changed or noted.
    """
    lines = _check_mis_options(link, mission, firmware=firmware, set_params=set_params)
    if firmware == "ardupilot" and mission.fence:
        from gcs.mavlink.fence_params import fence_param_lines

        lines += fence_param_lines(link, mission, set_params=set_params)
    return lines


def _check_mis_options(
    link: LinkLike, mission: Mission, *, firmware: str, set_params: bool
) -> tuple[str, ...]:
    if firmware != "ardupilot" or not needs_continue_after_land(mission.items):
        return ()
    need = (
        "the mission lands to refill and continues: ArduCopter needs MIS_OPTIONS bit 2 "
        "(ContinueAfterLand)"
    )
    bad = _land_not_followed_by_takeoff(mission.items)
    if bad is not None:  # ArduCopter ModeAuto::verify_land disarms unless a takeoff is next
        raise MissionParamsError(
            f"mission item {bad + 1} (NAV_LAND) is followed by a navigation command that is not "
            "NAV_TAKEOFF: ArduCopter disarms at that landing even with MIS_OPTIONS "
            "ContinueAfterLand"
        )
    try:
        current = read_param(link, "MIS_OPTIONS")
    except ParamNotFoundError as exc:
        raise MissionParamsError(
            f"{need}, and the vehicle did not answer for MIS_OPTIONS ({exc}); ArduCopter 4.1 "
            "or later has it"
        ) from exc
    options = int(current.value)
    if options & CONTINUE_AFTER_LAND:
        return ()
    if not set_params:
        raise MissionParamsError(f"{need}; rerun with --set-params to set it")
    _, stored = set_param(link, "MIS_OPTIONS", float(options | CONTINUE_AFTER_LAND))
    if not int(stored.value) & CONTINUE_AFTER_LAND:
        raise MissionParamsError(f"{need}; the vehicle kept MIS_OPTIONS = {stored.text()}")
    return (
        f"set MIS_OPTIONS {options} -> {stored.text()} (bit 2 ContinueAfterLand: the mission "
        "continues after its refill landings)",
    )
