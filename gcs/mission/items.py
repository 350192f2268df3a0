"""Mission items and missions: the domain form of MAVLink mission items, next to their wire form.

A `MissionItem` is one MAV_CMD with its frame, four parameters and a position (latitude and
longitude in degrees, altitude in metres in the item's frame). Commands without a position
carry NaN there; NaN parameters mean "unchanged / default", as in MAVLink. `to_mavlink` builds
the MISSION_ITEM_INT message (latitude/longitude as 1e7 integers, NaN positions sent as 0) and
`from_mavlink` reads it (or the legacy float MISSION_ITEM) back. `matches` compares two items
as the wire sees them.

A `Mission` is the mission proper, without the home item, plus its planned home (AMSL) and
firmware. ArduPilot keeps home at seq 0 on the wire, PX4 does not: `wire_items` and
`mission_from_wire` handle that difference in one place.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import IntEnum
from typing import Any, Literal

import numpy as np

from gcs.errors import MissionError

__all__ = [
    "FIRMWARES",
    "NEEDS_POSITION",
    "MavCmd",
    "MavFrame",
    "Mission",
    "MissionItem",
    "SprayAction",
    "SprayTarget",
    "command_name",
    "is_spray_on",
    "mission_from_wire",
    "spray_items",
    "spray_on_indices",
]


class MavCmd(IntEnum):
    """The MAV_CMD ids this tool writes or commonly reads."""

    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_SPLINE_WAYPOINT = 82
    CONDITION_YAW = 115
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_SET_HOME = 179
    DO_SET_RELAY = 181
    DO_SET_SERVO = 183
    DO_LAND_START = 189
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI = 201
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_SPRAYER = 216
    SET_CAMERA_MODE = 530
    IMAGE_START_CAPTURE = 2000
    NAV_FENCE_POLYGON_VERTEX_INCLUSION = 5001
    NAV_FENCE_POLYGON_VERTEX_EXCLUSION = 5002
    NAV_FENCE_CIRCLE_INCLUSION = 5003
    NAV_FENCE_CIRCLE_EXCLUSION = 5004
    NAV_RALLY_POINT = 5100


class MavFrame(IntEnum):
    """MAV_FRAME values used by mission items."""

    GLOBAL = 0  # altitude AMSL
    MISSION = 2  # no position (DO_/CONDITION_ commands)
    GLOBAL_RELATIVE_ALT = 3  # altitude above home
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10  # altitude above terrain
    GLOBAL_TERRAIN_ALT_INT = 11


FIRMWARES = ("ardupilot", "px4", "generic")

#: commands that fly to (or mark) a place: without latitude, longitude and altitude they mean
#: "the equator" on the wire, never what the operator wanted
NEEDS_POSITION = frozenset({16, 17, 18, 19, 31, 82, 5001, 5002, 5003, 5004, 5100})


def command_name(command: int) -> str:
    """ "NAV_WAYPOINT" for 16, "MAV_CMD 31000" for a command this tool has no name for."""
    try:
        return MavCmd(command).name
    except ValueError:
        return f"MAV_CMD {command}"


SprayAction = Literal["sprayer", "servo", "relay"]

#: MAV_MISSION_TYPE values.
MISSION_TYPE_MISSION = 0
MISSION_TYPE_FENCE = 1
MISSION_TYPE_RALLY = 2

_FLOAT32 = np.float32


def _f32_equal(a: float, b: float) -> bool:
    x, y = _FLOAT32(a), _FLOAT32(b)
    if math.isnan(x) and math.isnan(y):
        return True
    return bool(x == y)


def _to_e7(deg: float) -> int:
    """Degrees -> the MAVLink 1e7 integer (NaN -> 0, as QGC and MAVSDK send it)."""
    if math.isnan(deg):
        return 0
    return round(deg * 1e7)


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionItem:
    """One mission item: a MAV_CMD, its frame, param1..param4 and a position.

    `lat_deg`/`lon_deg` are WGS84 degrees, `alt_m` metres in `frame` (0 AMSL, 3 above home,
    10 above terrain); all three NaN when the command has no position. Parameters may be NaN.
    """

    command: int
    frame: int = int(MavFrame.GLOBAL_RELATIVE_ALT)
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = math.nan
    lon_deg: float = math.nan
    alt_m: float = math.nan
    autocontinue: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.command, bool) or not isinstance(self.command, int | np.integer):
            raise MissionError(f"mission item command must be an integer, got {self.command!r}")
        if not 0 <= int(self.command) <= 65535:
            raise MissionError(f"mission item command {self.command} is outside 0..65535")
        if isinstance(self.frame, bool) or not isinstance(self.frame, int | np.integer):
            raise MissionError(f"mission item frame must be an integer, got {self.frame!r}")
        if not 0 <= int(self.frame) <= 255:
            raise MissionError(f"mission item frame {self.frame} is outside 0..255")
        object.__setattr__(self, "command", int(self.command))
        object.__setattr__(self, "frame", int(self.frame))
        for name in ("param1", "param2", "param3", "param4", "lat_deg", "lon_deg", "alt_m"):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                raise MissionError(f"mission item {name} is not a number: {value!r}") from None
            if math.isinf(number):
                raise MissionError(f"mission item {name} is infinite (command {self.command})")
            object.__setattr__(self, name, number)
        if not math.isnan(self.lat_deg) and not -90.0 <= self.lat_deg <= 90.0:
            raise MissionError(
                f"latitude {self.lat_deg} of command {self.command} is outside [-90, 90]"
            )
        if not math.isnan(self.lon_deg) and not -180.0 <= self.lon_deg <= 180.0:
            raise MissionError(
                f"longitude {self.lon_deg} of command {self.command} is outside [-180, 180]"
            )
        object.__setattr__(self, "autocontinue", bool(self.autocontinue))

    # -- properties ---------------------------------------------------------------------------
    @property
    def has_position(self) -> bool:
        """True when latitude and longitude are both set (not NaN)."""
        return not (math.isnan(self.lat_deg) or math.isnan(self.lon_deg))

    @property
    def params(self) -> tuple[float, float, float, float]:
        """(param1, param2, param3, param4)."""
        return (self.param1, self.param2, self.param3, self.param4)

    # -- named constructors -------------------------------------------------------------------
    @classmethod
    def waypoint(
        cls,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        *,
        hold_s: float = 0.0,
        acceptance_m: float = 0.0,
        pass_radius_m: float = 0.0,
        yaw_deg: float = math.nan,
        frame: int = MavFrame.GLOBAL_RELATIVE_ALT,
    ) -> MissionItem:
        """NAV_WAYPOINT: fly to the point and hold `hold_s` seconds there."""
        if hold_s < 0.0 or acceptance_m < 0.0:
            raise MissionError(f"waypoint hold {hold_s} s / acceptance {acceptance_m} m < 0")
        return cls(
            command=MavCmd.NAV_WAYPOINT,
            frame=frame,
            param1=hold_s,
            param2=acceptance_m,
            param3=pass_radius_m,
            param4=yaw_deg,
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_m=alt_m,
        )

    @classmethod
    def takeoff(
        cls,
        alt_m: float,
        *,
        lat_deg: float = math.nan,
        lon_deg: float = math.nan,
        pitch_deg: float = 0.0,
        yaw_deg: float = math.nan,
        frame: int = MavFrame.GLOBAL_RELATIVE_ALT,
    ) -> MissionItem:
        """NAV_TAKEOFF to `alt_m` (over the current position when lat/lon are NaN)."""
        return cls(
            command=MavCmd.NAV_TAKEOFF,
            frame=frame,
            param1=pitch_deg,
            param4=yaw_deg,
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_m=alt_m,
        )

    @classmethod
    def loiter_time(
        cls,
        time_s: float,
        lat_deg: float,
        lon_deg: float,
        alt_m: float,
        *,
        radius_m: float = 0.0,
        frame: int = MavFrame.GLOBAL_RELATIVE_ALT,
    ) -> MissionItem:
        """NAV_LOITER_TIME: loiter `time_s` seconds at the point."""
        if time_s < 0.0:
            raise MissionError(f"loiter time {time_s} s is negative")
        return cls(
            command=MavCmd.NAV_LOITER_TIME,
            frame=frame,
            param1=time_s,
            param3=radius_m,
            param4=0.0,  # exit at the centre; ArduPilot refuses NaN here (INVALID_PARAM4)
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_m=alt_m,
        )

    @classmethod
    def return_to_launch(cls) -> MissionItem:
        """NAV_RETURN_TO_LAUNCH (no position)."""
        return cls(command=MavCmd.NAV_RETURN_TO_LAUNCH, frame=MavFrame.MISSION)

    @classmethod
    def land(
        cls,
        lat_deg: float = math.nan,
        lon_deg: float = math.nan,
        alt_m: float = 0.0,
        *,
        yaw_deg: float = math.nan,
        frame: int = MavFrame.GLOBAL_RELATIVE_ALT,
    ) -> MissionItem:
        """NAV_LAND at the point (at the current position when lat/lon are NaN)."""
        return cls(
            command=MavCmd.NAV_LAND,
            frame=frame,
            param4=yaw_deg,
            lat_deg=lat_deg,
            lon_deg=lon_deg,
            alt_m=alt_m,
        )

    @classmethod
    def change_speed(
        cls, speed_m_s: float, *, speed_type: int = 1, throttle_pct: float = -1.0
    ) -> MissionItem:
        """DO_CHANGE_SPEED: param1 speed type (0 air, 1 ground), param2 m/s, param3 throttle."""
        if not speed_m_s > 0.0:
            raise MissionError(f"speed {speed_m_s} m/s must be positive")
        return cls(
            command=MavCmd.DO_CHANGE_SPEED,
            frame=MavFrame.MISSION,
            param1=float(speed_type),
            param2=speed_m_s,
            param3=throttle_pct,
        )

    @classmethod
    def sprayer(cls, on: bool) -> MissionItem:
        """DO_SPRAYER (ArduPilot): param1 1 = pump on, 0 = off."""
        return cls(command=MavCmd.DO_SPRAYER, frame=MavFrame.MISSION, param1=1.0 if on else 0.0)

    @classmethod
    def set_servo(cls, servo: int, pwm: int) -> MissionItem:
        """DO_SET_SERVO: param1 servo output number, param2 PWM in microseconds."""
        if servo < 1 or not 500 <= pwm <= 2500:
            raise MissionError(f"servo {servo} / PWM {pwm} us out of range (servo >= 1, 500..2500)")
        return cls(
            command=MavCmd.DO_SET_SERVO,
            frame=MavFrame.MISSION,
            param1=float(servo),
            param2=float(pwm),
        )

    @classmethod
    def set_relay(cls, relay: int, on: bool) -> MissionItem:
        """DO_SET_RELAY: param1 relay number, param2 1 = on, 0 = off."""
        if relay < 0:
            raise MissionError(f"relay number {relay} is negative")
        return cls(
            command=MavCmd.DO_SET_RELAY,
            frame=MavFrame.MISSION,
            param1=float(relay),
            param2=1.0 if on else 0.0,
        )

    # -- wire form ----------------------------------------------------------------------------
    def to_mavlink(
        self,
        mav: Any,
        *,
        seq: int,
        target_system: int,
        target_component: int,
        mission_type: int = MISSION_TYPE_MISSION,
        current: int = 0,
    ) -> Any:
        """The MISSION_ITEM_INT message (pymavlink) for this item at `seq`; NaN params kept."""
        return mav.mission_item_int_encode(
            target_system,
            target_component,
            seq,
            self.frame,
            self.command,
            current,
            1 if self.autocontinue else 0,
            self.param1,
            self.param2,
            self.param3,
            self.param4,
            _to_e7(self.lat_deg),
            _to_e7(self.lon_deg),
            self.alt_m,
            mission_type,
        )

    @classmethod
    def from_mavlink(cls, msg: Any) -> MissionItem:
        """Read a MISSION_ITEM_INT (or legacy float MISSION_ITEM) message."""
        try:
            kind = msg.get_type()
        except AttributeError:
            kind = type(msg).__name__
        if kind == "MISSION_ITEM_INT":
            lat, lon = msg.x * 1e-7, msg.y * 1e-7
        elif kind == "MISSION_ITEM":
            lat, lon = float(msg.x), float(msg.y)
        else:
            raise MissionError(f"not a mission item message: {kind}")
        return cls(
            command=int(msg.command),
            frame=int(msg.frame),
            param1=float(msg.param1),
            param2=float(msg.param2),
            param3=float(msg.param3),
            param4=float(msg.param4),
            lat_deg=lat,
            lon_deg=lon,
            alt_m=float(msg.z),
            autocontinue=bool(msg.autocontinue),
        )

    def wire_key(self) -> tuple[object, ...]:
        """(command, frame, autocontinue, p1..p4 as float32, x, y as 1e7 ints, z as float32)."""
        return (
            self.command,
            self.frame,
            self.autocontinue,
            *(_FLOAT32(p) for p in self.params),
            _to_e7(self.lat_deg),
            _to_e7(self.lon_deg),
            _FLOAT32(self.alt_m),
        )

    def matches(self, other: MissionItem) -> bool:
        """Equal after the wire quantisation (1e7 ints, float32 params, NaN == NaN)."""
        if (self.command, self.frame, self.autocontinue) != (
            other.command,
            other.frame,
            other.autocontinue,
        ):
            return False
        if _to_e7(self.lat_deg) != _to_e7(other.lat_deg):
            return False
        if _to_e7(self.lon_deg) != _to_e7(other.lon_deg):
            return False
        pairs = zip((*self.params, self.alt_m), (*other.params, other.alt_m), strict=True)
        return all(_f32_equal(a, b) for a, b in pairs)


def spray_items(
    action: SprayAction,
    on: bool,
    *,
    servo: int = 9,
    pwm_on: int = 1900,
    pwm_off: int = 1100,
    relay: int = 0,
) -> tuple[MissionItem, ...]:
    """The item(s) switching the spray pump on or off.

    "sprayer": DO_SPRAYER (ArduPilot's sprayer library); "servo": DO_SET_SERVO on output
    `servo` with `pwm_on`/`pwm_off`; "relay": DO_SET_RELAY on relay `relay`.
    """
    if action == "sprayer":
        return (MissionItem.sprayer(on),)
    if action == "servo":
        return (MissionItem.set_servo(servo, pwm_on if on else pwm_off),)
    if action == "relay":
        return (MissionItem.set_relay(relay, on),)
    raise MissionError(f"unknown spray action {action!r}: use 'sprayer', 'servo' or 'relay'")


def is_spray_on(item: MissionItem) -> bool:
    """True for an item that switches the pump on: DO_SPRAYER 1, DO_SET_SERVO above 1500 us
    (the servo/pwm_on convention of spray_items) or DO_SET_RELAY 1."""
    if item.command == MavCmd.DO_SPRAYER:
        return item.param1 >= 0.5
    if item.command == MavCmd.DO_SET_SERVO:
        return item.param2 > 1500.0
    if item.command == MavCmd.DO_SET_RELAY:
        return item.param2 >= 0.5
    return False


def spray_on_indices(items: Sequence[MissionItem]) -> list[int]:
    """0-based indices into `items` of the items that switch the pump on, in order."""
    return [k for k, item in enumerate(items) if is_spray_on(item)]


@dataclass(frozen=True, slots=True, kw_only=True)
class SprayTarget:
    """The plant a spray-on item belongs to: its id and the dose planned there (litres)."""

    target_id: str
    litres: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "target_id", str(self.target_id))
        litres = float(self.litres)
        if not math.isfinite(litres) or litres < 0.0:
            raise MissionError(f"target {self.target_id}: dose {self.litres} L is invalid")
        object.__setattr__(self, "litres", litres)


def _check_finite(name: str, value: float) -> float:
    number = float(value)
    if not math.isfinite(number):
        raise MissionError(f"mission {name} is not a finite number: {value!r}")
    return number


@dataclass(frozen=True, slots=True, kw_only=True)
class Mission:
    """A mission: items WITHOUT the home item, the planned home (AMSL), fence and rally points.

    `fence` holds geofence items (MAV_CMD 5001..5004, MISSION_TYPE_FENCE) and `rally` rally
    points (5100), both in their wire form, so they can be uploaded as they are.
    `spray_targets` names the plant of each spray-on item (spray_on_indices), in order, when
    the mission was planned by this tool (empty otherwise: the vehicle never stores them).
    `start_delay_s`: for one drone of several, how long after the first it starts so that they
    keep their separation (the .plan's "sprayStartDelay"; neither is sent to the vehicle).
    """

    items: tuple[MissionItem, ...]
    home_lat_deg: float
    home_lon_deg: float
    home_alt_m: float
    firmware: str = "ardupilot"
    vehicle_type: int = 2
    cruise_speed_m_s: float = 5.0
    hover_speed_m_s: float = 5.0
    fence: tuple[MissionItem, ...] = field(default=())
    rally: tuple[MissionItem, ...] = field(default=())
    spray_targets: tuple[SprayTarget, ...] = field(default=(), compare=False)
    # seconds after the first drone of a team that this one starts (planner.separation)
    start_delay_s: float = field(default=0.0, compare=False)

    def __post_init__(self) -> None:
        delay = _check_finite("start delay", self.start_delay_s)
        if delay < 0.0:
            raise MissionError(f"start delay {delay} s is negative")
        object.__setattr__(self, "start_delay_s", delay)
        for name in ("items", "fence", "rally"):
            value = tuple(getattr(self, name))
            for item in value:
                if not isinstance(item, MissionItem):
                    raise MissionError(f"mission {name} must hold MissionItem, got {item!r}")
            object.__setattr__(self, name, value)
        object.__setattr__(self, "spray_targets", tuple(self.spray_targets))
        lat = _check_finite("home latitude", self.home_lat_deg)
        lon = _check_finite("home longitude", self.home_lon_deg)
        alt = _check_finite("home altitude", self.home_alt_m)
        if not -90.0 <= lat <= 90.0 or not -180.0 <= lon <= 180.0:
            raise MissionError(f"home position {lat}, {lon} is not a valid latitude/longitude")
        object.__setattr__(self, "home_lat_deg", lat)
        object.__setattr__(self, "home_lon_deg", lon)
        object.__setattr__(self, "home_alt_m", alt)
        if self.firmware not in FIRMWARES:
            raise MissionError(f"unknown firmware {self.firmware!r}: use one of {FIRMWARES}")
        object.__setattr__(self, "vehicle_type", int(self.vehicle_type))
        for name in ("cruise_speed_m_s", "hover_speed_m_s"):
            speed = _check_finite(name, getattr(self, name))
            if speed < 0.0:
                raise MissionError(f"mission {name} {speed} is negative")
            object.__setattr__(self, name, speed)
        self._check_positions()

    def _check_positions(self) -> None:
        for name, items in (("item", self.items), ("fence item", self.fence),
                            ("rally point", self.rally)):  # fmt: skip
            for k, item in enumerate(items, start=1):
                if item.command in NEEDS_POSITION and not item.has_position:
                    raise MissionError(
                        f"{name} {k} ({command_name(item.command)}) has no position (latitude or"
                        " longitude missing): a vehicle would fly it to 0, 0"
                    )

    def check_flyable(self) -> None:
        """MissionError when an item could only be sent with a made-up value (an altitude QGC
        never computed is NaN on the wire: ArduPilot refuses it, others may fly to 0 m)."""
        missing = self.missing_altitudes()
        if missing:
            shown = ", ".join(map(str, missing[:5])) + (" ..." if len(missing) > 5 else "")
            raise MissionError(
                f"item(s) {shown} have no altitude (QGroundControl's terrain-calculated mode "
                "before it computed them): open the plan in QGroundControl with terrain data and "
                "save it again"
            )

    def missing_altitudes(self) -> list[int]:
        """1-based numbers of positioned items whose altitude is unknown (NaN: QGC's
        terrain-calculated mode before QGC computed it); such a mission cannot be flown."""
        return [
            k
            for k, item in enumerate(self.items, start=1)
            if item.command in NEEDS_POSITION and not math.isfinite(item.alt_m)
        ]

    def home_item(self) -> MissionItem:
        """The home as a NAV_WAYPOINT in frame 0 (AMSL), as ArduPilot stores it at seq 0."""
        return MissionItem(
            command=MavCmd.NAV_WAYPOINT,
            frame=MavFrame.GLOBAL,
            lat_deg=self.home_lat_deg,
            lon_deg=self.home_lon_deg,
            alt_m=self.home_alt_m,
        )

    def wire_items(self) -> tuple[MissionItem, ...]:
        """The items as sent on the wire: [home] + items for ArduPilot, items otherwise."""
        if self.firmware == "ardupilot":
            return (self.home_item(), *self.items)
        return self.items

    def matches(self, other: Mission) -> bool:
        """Same items (wire-equal), fence and rally; home and metadata are not compared."""
        return all(
            len(a) == len(b) and all(x.matches(y) for x, y in zip(a, b, strict=True))
            for a, b in (
                (self.items, other.items),
                (self.fence, other.fence),
                (self.rally, other.rally),
            )
        )

    def positions(self) -> list[tuple[float, float, float, int]]:
        """(lat_deg, lon_deg, alt_m, frame) of every item that has a position, in order."""
        return [(i.lat_deg, i.lon_deg, i.alt_m, i.frame) for i in self.items if i.has_position]


def mission_from_wire(
    items: Iterable[MissionItem] | Sequence[MissionItem],
    *,
    firmware: str = "ardupilot",
    home: tuple[float, float, float] | None = None,
    fence: Sequence[MissionItem] = (),
    rally: Sequence[MissionItem] = (),
    vehicle_type: int = 2,
) -> Mission:
    """A Mission from items as downloaded: for ArduPilot seq 0 is the home and is split off.

    `home` (lat_deg, lon_deg, alt_m AMSL) is needed when the wire items carry no home
    (PX4/generic); without it the first positioned item stands in for it.
    """
    wire = tuple(items)
    if firmware == "ardupilot" and wire:
        first, wire = wire[0], wire[1:]
        home_lat, home_lon, home_alt = home or (first.lat_deg, first.lon_deg, first.alt_m)
    elif home is not None:
        home_lat, home_lon, home_alt = home
    else:
        positioned = [i for i in wire if i.has_position]
        if not positioned:
            raise MissionError("the mission has no positioned item and no home was given")
        home_lat, home_lon, home_alt = positioned[0].lat_deg, positioned[0].lon_deg, 0.0
    if not all(math.isfinite(v) for v in (home_lat, home_lon, home_alt)):
        raise MissionError("the vehicle's home item (seq 0) has no valid position")
    return Mission(
        items=wire,
        home_lat_deg=home_lat,
        home_lon_deg=home_lon,
        home_alt_m=home_alt,
        firmware=firmware,
        vehicle_type=vehicle_type,
        fence=tuple(fence),
        rally=tuple(rally),
    )
