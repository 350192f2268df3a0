"""Flying a spraying mission over a link: pre-flight checks, arm, start, watch, stop or pause.

`preflight(link, mission)` checks what an operator checks before a spraying flight (a GPS 3-D
fix, a healthy EKF, the battery, the autopilot's own pre-arm health bit, the vehicle's mission
being the file's, the fence when the file has one, the parameters the mission needs) and
raises PreflightError with every failed check in one line. mavlink.vehicle_commands.start_mission
arms and starts the mission as QGroundControl does on ArduCopter with AUTO_OPTIONS 0 (GUIDED,
arm, MISSION_START, which switches to AUTO and starts or resumes the mission). `fly(...)` then
follows the telemetry until the mission completes, the vehicle lands and stays disarmed, or the
link goes silent, and returns a `FlightOutcome` (the flight report's content).

`FlightMonitor` is the pure part: it turns telemetry messages into a `FlightStatus` snapshot
(mode, armed, item k/N, plants sprayed m/N, litres still to spray, battery, height above home,
distance to home, link quality) that the CLI prints and a TUI can render. A plant counts as
sprayed when the vehicle reports the hover waypoint after its spray-on item reached
(MISSION_ITEM_REACHED, sent by ArduCopter's ModeAuto::verify_command when a command completes,
i.e. after the hold time), or when MISSION_CURRENT has moved past it in AUTO (a lost
MISSION_ITEM_REACHED is not resent).

Operator actions during the flight ("rtl", "pause", "continue") come from `on_interrupt`
(Ctrl-C in the CLI) or from a `hook` that sees every status (tests, a TUI): pause is BRAKE on
ArduCopter (LOITER when BRAKE is refused), continue switches back to AUTO, which resumes the
mission at its current item (ArduCopter ModeAuto::init -> mission.start_or_resume).
"""

from __future__ import annotations

import logging
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.errors import GcsError, LinkError, MissionParamsError, ParamError, VerifyError
from gcs.mavlink.link import Link, download_mission
from gcs.mavlink.params import check_mission_params, read_param
from gcs.mavlink.vehicle_commands import command_long, start_mission
from gcs.mavlink.verify import verify_mission
from gcs.mission.items import Mission, SprayTarget, spray_on_indices

__all__ = [
    "FlightMonitor",
    "FlightOutcome",
    "FlightStatus",
    "Plant",
    "PreflightError",
    "SprayRecord",
    "TlogLink",
    "fly",
    "plants_of",
    "preflight",
]

log = logging.getLogger(__name__)

#: ArduCopter custom modes (ArduCopter/mode.h Mode::Number)
COPTER_MODES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 21: "SMART_RTL",
}  # fmt: skip
AUTO, GUIDED, LOITER, RTL, BRAKE = 3, 4, 5, 6, 17
_NAV_LAST = 95  # MAV_CMD_NAV_LAST: commands up to it are navigation commands
_MISSION_COMPLETE = 5  # MISSION_STATE_COMPLETE (MISSION_CURRENT.mission_state)
_NAV_LAND = 21  # MAV_CMD_NAV_LAND
_DISARM_END_S = 3.0  # vehicle seconds disarmed before a flight counts as ended (refill blips)
_ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED
_PREARM_BIT = 0x10000000  # MAV_SYS_STATUS_PREARM_CHECK
_EKF_NEEDED = {1: "attitude", 2: "horizontal velocity", 16: "absolute horizontal position",
               32: "vertical position"}  # fmt: skip
_EKF_UNINITIALIZED = 1024
#: telemetry fly needs (message id -> Hz): SYS_STATUS, GPS_RAW_INT, GLOBAL_POSITION_INT,
#: MISSION_CURRENT, BATTERY_STATUS, EKF_STATUS_REPORT, HOME_POSITION
_STREAMS_HZ = {1: 1.0, 24: 1.0, 33: 4.0, 42: 2.0, 147: 1.0, 193: 1.0, 242: 0.5}


class PreflightError(GcsError):
    """A pre-flight check failed: the message lists every failed check."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Plant:
    """One plant of the mission: `number` 1..N in mission order, its id and dose, the index of
    its spray-on item, the wire seq of the hover waypoint after it (reached = sprayed) and
    where that waypoint is."""

    number: int
    target_id: str
    litres: float
    on_index: int
    hold_seq: int
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True, slots=True, kw_only=True)
class SprayRecord:
    """A plant the vehicle reported sprayed: vehicle time (s since boot), where it was."""

    target_id: str
    seq: int
    t_s: float
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightStatus:
    """A snapshot of the flight for a status line or a TUI panel (None: not reported yet)."""

    mode: str
    armed: bool
    item: int  # current mission item, 1..items_total (the mission's own numbering, no home)
    items_total: int
    sprayed: int
    plants_total: int
    litres_to_spray_l: float | None  # the dose of the plants not sprayed yet (None: unknown)
    battery_pct: float | None
    height_m: float | None  # above home (GLOBAL_POSITION_INT.relative_alt)
    distance_home_m: float | None
    link_quality_pct: float | None  # received / (received + lost), from MAVLink sequence gaps
    heartbeat_age_s: float
    flight_time_s: float
    last_text: str = ""

    def line(self) -> str:
        """The status as one plain line."""

        def num(value: float | None, fmt: str, unit: str) -> str:
            return "?" if value is None else f"{value:{fmt}}{unit}"

        to_go = self.litres_to_spray_l
        litres = "" if to_go is None else f" ({to_go:.2f} L to go)"
        return (
            f"{self.mode:<8} {'ARMED' if self.armed else 'disarmed':<8} "
            f"item {self.item}/{self.items_total}  sprayed {self.sprayed}/{self.plants_total}"
            f"{litres}  batt {num(self.battery_pct, '.0f', '%')}  "
            f"alt {num(self.height_m, '.1f', ' m')}  "
            f"home {num(self.distance_home_m, '.0f', ' m')}  "
            f"link {num(self.link_quality_pct, '.0f', '%')}  t {self.flight_time_s:.0f} s"
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightOutcome:
    """How the flight ended (the flight report's content; gcs.mavlink.flight_report writes it)."""

    completed: bool
    end: str  # "complete", "landed", "link_lost", "emergency", "timeout"
    sprayed: tuple[SprayRecord, ...]
    plants: tuple[Plant, ...]
    items_reached: tuple[int, ...]  # wire seqs, in the order reported
    flight_time_s: float
    battery_start_pct: float | None
    battery_end_pct: float | None
    landed_at: tuple[float, float] | None  # lat, lon where it stood disarmed at the end
    stopped_at_item: int | None  # wire seq of the current item when not completed
    partly_sprayed: tuple[str, ...] = ()  # hover begun (pump on) but not finished
    actions: tuple[str, ...] = ()  # operator actions in order ("rtl", "pause", "continue")
    statustext: tuple[str, ...] = ()

    @property
    def battery_used_pct(self) -> float | None:
        if self.battery_start_pct is None or self.battery_end_pct is None:
            return None
        return self.battery_start_pct - self.battery_end_pct


def _seq_offset(firmware: str) -> int:
    return 1 if firmware == "ardupilot" else 0  # ArduPilot keeps home at seq 0


def plants_of(mission: Mission, *, firmware: str | None = None) -> tuple[Plant, ...]:
    """The plants of `mission` in order: one per spray-on item, named by the mission's
    spray_targets (or "plant-K" when the file does not name them)."""
    items = mission.items
    ons = spray_on_indices(items)
    named = len(mission.spray_targets) == len(ons)
    offset = _seq_offset(firmware or mission.firmware)
    out = []
    for k, on in enumerate(ons):
        target = mission.spray_targets[k] if named else SprayTarget(target_id=f"plant-{k + 1}")
        hold = next((j for j in range(on + 1, len(items)) if items[j].command <= _NAV_LAST), None)
        if hold is None:
            continue  # a spray-on after the last navigation item sprays nothing it can reach
        where = next((items[j] for j in range(hold, -1, -1) if items[j].has_position), items[hold])
        out.append(
            Plant(
                number=k + 1, target_id=target.target_id, litres=target.litres, on_index=on,
                hold_seq=hold + offset, lat_deg=where.lat_deg, lon_deg=where.lon_deg,
            )
        )  # fmt: skip
    return tuple(out)


def _distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Ground distance (equirectangular; good to a few mm over a field)."""
    r = 6371008.8
    x = math.radians(lon2 - lon1) * math.cos(math.radians(0.5 * (lat1 + lat2)))
    y = math.radians(lat2 - lat1)
    return r * math.hypot(x, y)


class FlightMonitor:
    """Telemetry -> flight state (no I/O: feed it messages)."""

    def __init__(self, mission: Mission, *, firmware: str, system_id: int | None = None) -> None:
        self.mission = mission
        self.firmware = firmware
        self.system_id = system_id
        self.plants = plants_of(mission, firmware=firmware)
        self.jumps = any(i.command == 177 for i in mission.items)  # DO_JUMP: seqs go back
        self._by_hold = {p.hold_seq: p for p in self.plants}
        self.offset = _seq_offset(firmware)
        self.last_nav_seq = max(
            (k + self.offset for k, i in enumerate(mission.items) if i.command <= _NAV_LAST),
            default=-1,
        )
        self.mode = -1
        self.armed = False
        self.was_armed = False
        self.emergency = False
        self.mission_seq = self.offset
        self.auto_seq = self.offset  # the current item when last seen in AUTO
        self.on_last_item = False  # the last navigation item became current while armed
        self.mission_state = 0
        self.reached: list[int] = []
        self.sprayed: list[SprayRecord] = []
        # the same as sets, and the plants (in hold-seq order) not yet passed in AUTO: each
        # message costs O(1) whatever the number of plants (a farm mission has 1000)
        self._reached_seqs: set[int] = set()
        self._sprayed_seqs: set[int] = set()
        self._by_seq = sorted(self.plants, key=lambda p: p.hold_seq)
        self._passed = 0  # plants of _by_seq whose hover is behind the current item
        self._litres_left = sum(p.litres for p in self.plants)
        self._litres_known = any(p.litres > 0 for p in self.plants)
        self.pump_on: set[int] = set()  # hold seqs whose hover began (the pump switched on)
        self.texts: list[str] = []
        self.t_s = 0.0  # vehicle time (time_boot_ms)
        self.lat_deg: float | None = None
        self.lon_deg: float | None = None
        self.height_m: float | None = None
        self.home: tuple[float, float] = (mission.home_lat_deg, mission.home_lon_deg)
        self.battery_pct: float | None = None
        self.battery_start_pct: float | None = None
        self.armed_at_s: float | None = None
        self.disarmed_at_s: float | None = None
        self.flight_time_s = 0.0
        self.heartbeat_s: float | None = None  # monotonic time of the last vehicle heartbeat
        self.gps_fix: int | None = None
        self.ekf_flags: int | None = None
        self.sensors: tuple[int, int, int] | None = None  # SYS_STATUS present, enabled, health

    # -- input --------------------------------------------------------------------------------
    def feed(self, msg: Any, now_s: float) -> None:
        if self.system_id is not None and msg.get_srcSystem() != self.system_id:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.type == 6:
                return
            self.heartbeat_s = now_s
            self.mode = int(msg.custom_mode)
            armed = bool(msg.base_mode & _ARMED)
            if armed and not self.armed and self.armed_at_s is None:
                self.armed_at_s = self.t_s
            self.armed = armed
            self.was_armed |= armed
            self.emergency |= int(msg.system_status) == 6  # MAV_STATE_EMERGENCY
            if armed:
                self.disarmed_at_s = None
            elif self.was_armed and self.disarmed_at_s is None:
                self.disarmed_at_s = self.t_s
        elif kind == "GLOBAL_POSITION_INT":
            self.t_s = msg.time_boot_ms * 1e-3
            self.lat_deg, self.lon_deg = msg.lat * 1e-7, msg.lon * 1e-7
            self.height_m = msg.relative_alt * 1e-3
            if self.armed and self.armed_at_s is not None:
                self.flight_time_s = self.t_s - self.armed_at_s
        elif kind == "MISSION_CURRENT":
            self.mission_seq = int(msg.seq)
            self.mission_state = int(getattr(msg, "mission_state", 0) or 0)
            if self.mode == AUTO:  # QGC too keeps the last current item seen in mission mode
                self.auto_seq = self.mission_seq  # (a disarm resets the vehicle's seq to 0)
                if self.armed and self.mission_seq == self.last_nav_seq:
                    self.on_last_item = True  # the vehicle flies (or lands at) the last item
                hovering = self._by_hold.get(self.mission_seq)
                if hovering is not None and self.armed:
                    self.pump_on.add(hovering.hold_seq)  # its spray-on item has run
                if not self.jumps:  # the plants before the current item are done
                    by_seq = self._by_seq
                    while self._passed < len(by_seq) and (
                        by_seq[self._passed].hold_seq < self.mission_seq
                    ):
                        self._spray_done(by_seq[self._passed])
                        self._passed += 1
        elif kind == "MISSION_ITEM_REACHED":
            seq = int(msg.seq)
            if seq not in self._reached_seqs:
                self._reached_seqs.add(seq)
                self.reached.append(seq)
            reached = self._by_hold.get(seq)
            if reached is not None:
                self._spray_done(reached)
        elif kind == "BATTERY_STATUS" and msg.battery_remaining >= 0:
            self._battery(float(msg.battery_remaining))
        elif kind == "SYS_STATUS":
            self.sensors = (
                int(msg.onboard_control_sensors_present),
                int(msg.onboard_control_sensors_enabled),
                int(msg.onboard_control_sensors_health),
            )
            if msg.battery_remaining >= 0 and self.battery_pct is None:
                self._battery(float(msg.battery_remaining))
        elif kind == "GPS_RAW_INT":
            self.gps_fix = int(msg.fix_type)
        elif kind == "EKF_STATUS_REPORT":
            self.ekf_flags = int(msg.flags)
        elif kind == "HOME_POSITION":
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7)
        elif kind == "STATUSTEXT":
            self.texts.append(str(msg.text))
            self.emergency |= int(msg.severity) == 0

    def _battery(self, pct: float) -> None:
        self.battery_pct = pct
        if not self.was_armed or self.battery_start_pct is None:
            self.battery_start_pct = pct

    def is_sprayed(self, plant: Plant) -> bool:
        return plant.hold_seq in self._sprayed_seqs

    def _spray_done(self, plant: Plant) -> None:
        if plant.hold_seq in self._sprayed_seqs:
            return
        self._sprayed_seqs.add(plant.hold_seq)
        self._litres_left -= plant.litres
        self.sprayed.append(
            SprayRecord(
                target_id=plant.target_id, seq=plant.hold_seq, t_s=self.t_s,
                lat_deg=self.lat_deg if self.lat_deg is not None else plant.lat_deg,
                lon_deg=self.lon_deg if self.lon_deg is not None else plant.lon_deg,
            )
        )  # fmt: skip

    # -- state --------------------------------------------------------------------------------
    @property
    def mission_done(self) -> bool:
        """The vehicle says the mission is complete (or, without mission_state, the last
        navigation item was reached), or it landed on a last NAV_LAND: ArduCopter's
        ModeAuto::verify_land disarms there and leaves the mission at that item, with no
        MISSION_ITEM_REACHED (a mission split for the vehicle's storage ends so)."""
        if self.mission_state == _MISSION_COMPLETE or self.last_nav_seq in self._reached_seqs:
            return True
        items = self.mission.items
        lands_last = bool(items) and items[-1].command == _NAV_LAND
        return lands_last and self.on_last_item and not self.armed

    def ended(self, *, hovering_end: bool) -> str | None:
        """Why the flight is over, or None while it goes on."""
        if self.emergency:
            return "emergency"
        if self.was_armed and not self.armed and self.disarmed_at_s is not None:
            if self.mission_done:
                return "complete"
            if self.t_s - self.disarmed_at_s > _DISARM_END_S:
                return "landed"
        if hovering_end and self.armed and self.mission_done:
            return "complete"
        return None

    def status(self, now_s: float, link_quality_pct: float | None = None) -> FlightStatus:
        known = self._litres_known
        distance = None
        if self.lat_deg is not None and self.lon_deg is not None:
            distance = _distance_m(self.lat_deg, self.lon_deg, *self.home)
        return FlightStatus(
            mode=COPTER_MODES.get(self.mode, "?" if self.mode < 0 else f"mode {self.mode}"),
            armed=self.armed,
            item=max(self.mission_seq - self.offset + 1, 0),
            items_total=len(self.mission.items),
            sprayed=len(self.sprayed),
            plants_total=len(self.plants),
            litres_to_spray_l=round(max(self._litres_left, 0.0), 3) if known else None,
            battery_pct=self.battery_pct,
            height_m=self.height_m,
            distance_home_m=distance,
            link_quality_pct=link_quality_pct,
            heartbeat_age_s=math.inf if self.heartbeat_s is None else now_s - self.heartbeat_s,
            flight_time_s=self.flight_time_s,
            last_text=self.texts[-1] if self.texts else "",
        )


# -- pre-flight -------------------------------------------------------------------------------
def _request_streams(link: Link) -> None:
    for msg_id, hz in _STREAMS_HZ.items():
        try:
            command_long(link, 511, float(msg_id), 1e6 / hz, timeout_s=1.5)
        except LinkError:
            log.info("no answer to SET_MESSAGE_INTERVAL %d; using the vehicle's own rates", msg_id)


def _collect(link: Link, monitor: FlightMonitor, wait_s: float) -> None:
    """Feed telemetry until GPS, EKF, SYS_STATUS and a battery figure arrived (or `wait_s`)."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        link.heartbeat()
        msg = link.recv(0.1)
        if msg is not None:
            monitor.feed(msg, time.monotonic())
        if None not in (monitor.gps_fix, monitor.ekf_flags, monitor.sensors,
                        monitor.battery_pct, monitor.heartbeat_s):  # fmt: skip
            return


def preflight(
    link: Link,
    mission: Mission,
    *,
    min_battery_pct: float = 40.0,
    telemetry_wait_s: float = 5.0,
) -> FlightMonitor:
    """Run the pre-flight checks (module docstring) on an open link whose vehicle is known;
    returns the monitor already fed with the telemetry seen. PreflightError lists what failed."""
    vehicle = link.vehicle or link.wait_vehicle()
    monitor = FlightMonitor(mission, firmware=vehicle.firmware, system_id=vehicle.system_id)
    _request_streams(link)
    _collect(link, monitor, telemetry_wait_s)
    failed: list[str] = []
    if monitor.armed:
        failed.append("the vehicle is already armed")
    if monitor.gps_fix is None:
        failed.append("no GPS_RAW_INT from the vehicle")
    elif monitor.gps_fix < 3:
        failed.append(f"GPS has no 3-D fix (fix type {monitor.gps_fix})")
    if monitor.ekf_flags is None:
        failed.append("no EKF_STATUS_REPORT from the vehicle")
    else:
        bad = [name for bit, name in _EKF_NEEDED.items() if not monitor.ekf_flags & bit]
        if bad or monitor.ekf_flags & _EKF_UNINITIALIZED:
            failed.append(f"EKF not ready ({', '.join(bad) or 'uninitialised'})")
    if monitor.battery_pct is None:
        failed.append("no battery level from the vehicle")
    elif monitor.battery_pct < min_battery_pct:
        failed.append(f"battery {monitor.battery_pct:.0f}% < {min_battery_pct:g}%")
    failed += _launch_point_check(monitor, mission)
    if monitor.sensors is not None:
        present, enabled, health = monitor.sensors
        if present & enabled & _PREARM_BIT and not health & _PREARM_BIT:
            failed.append("the autopilot's pre-arm checks fail (see its messages)")
    failed += _mission_checks(link, mission, vehicle.firmware, legacy=not vehicle.mission_int)
    if failed:
        raise PreflightError("pre-flight checks failed: " + "; ".join(failed))
    return monitor


LAUNCH_TOLERANCE_M = 3.0  # GNSS error without RTK, and less than two pads' spacing


def _launch_point_check(monitor: FlightMonitor, mission: Mission) -> list[str]:
    """The vehicle must stand where the mission was planned to take off (its planned home):
    the take-off, the first path and the landings were planned clear of obstacles from there,
    and with several drones a drone on another's pad would fly its neighbour's climb-out."""
    if monitor.lat_deg is None or monitor.lon_deg is None:
        return ["no position from the vehicle (GLOBAL_POSITION_INT)"]
    off_m = _distance_m(monitor.lat_deg, monitor.lon_deg, mission.home_lat_deg,
                        mission.home_lon_deg)  # fmt: skip
    if off_m <= LAUNCH_TOLERANCE_M:
        return []
    return [
        f"the vehicle stands {off_m:.1f} m from the mission's launch point (its planned home "
        f"{mission.home_lat_deg:.7f},{mission.home_lon_deg:.7f}): put it there, or plan "
        "from where it stands (gcs plan --home)"
    ]


def _mission_checks(link: Link, mission: Mission, firmware: str, *, legacy: bool) -> list[str]:
    failed: list[str] = []
    try:
        held = download_mission(link, fence_and_rally=bool(mission.fence or mission.rally))
        verify_mission(mission, held, firmware=firmware, legacy=legacy)
    except VerifyError as exc:
        failed.append(f"the vehicle's mission is not this file's ({exc}): upload it first")
    except GcsError as exc:
        failed.append(f"cannot read the vehicle's mission ({exc})")
    if mission.fence:
        try:
            enabled = read_param(link, "FENCE_ENABLE").value
        except ParamError as exc:
            failed.append(f"the file has a fence but FENCE_ENABLE cannot be read ({exc})")
        else:
            if not enabled:
                failed.append("the fence is uploaded but not enabled (FENCE_ENABLE 0)")
    if firmware == "ardupilot":
        failed += _sprayer_checks(link, mission)
    try:
        check_mission_params(link, mission, firmware=firmware, set_params=False)
    except MissionParamsError as exc:
        failed.append(str(exc).replace("rerun with --set-params", "gcs upload --set-params"))
    return failed


def _sprayer_checks(link: Link, mission: Mission) -> list[str]:
    """DO_SPRAYER on ArduCopter goes through AC_Sprayer: nothing happens with SPRAY_ENABLE 0,
    and AC_Sprayer::update runs the pump only at or above SPRAY_SPEED_MIN (cm/s), at
    SPRAY_PUMP_MIN % when slow: a mission that sprays while hovering needs SPRAY_SPEED_MIN 0
    and SPRAY_PUMP_MIN > 0, or the plants get nothing."""
    sprayer = [i for i in mission.items if i.command == 216]
    if not sprayer:
        return []
    values: dict[str, float] = {}
    for name in ("SPRAY_ENABLE", "SPRAY_SPEED_MIN", "SPRAY_PUMP_MIN"):
        try:
            values[name] = read_param(link, name).value
        except ParamError as exc:
            return [f"the mission uses DO_SPRAYER but the vehicle has no {name} ({exc})"]
    if not values["SPRAY_ENABLE"]:
        return ["the mission uses DO_SPRAYER but SPRAY_ENABLE is 0 (the sprayer ignores it)"]
    items = mission.items
    hovers = any(items[p.hold_seq - 1].param1 > 0 for p in plants_of(mission, firmware="ardupilot"))
    if hovers and (values["SPRAY_SPEED_MIN"] > 0 or values["SPRAY_PUMP_MIN"] <= 0):
        return [
            f"the mission sprays while hovering but SPRAY_SPEED_MIN is "
            f"{values['SPRAY_SPEED_MIN']:g} cm/s and SPRAY_PUMP_MIN {values['SPRAY_PUMP_MIN']:g}"
            " %: ArduCopter's sprayer would not pump; set SPRAY_SPEED_MIN 0 and SPRAY_PUMP_MIN "
            "to the pump's hover rate"
        ]
    return []


# -- arm, start, follow -----------------------------------------------------------------------
def set_mode(link: Link, mode: int) -> bool:
    """MAV_CMD_DO_SET_MODE with an ArduCopter custom mode; True when accepted."""
    return command_long(link, 176, 1.0, float(mode)) == 0


def act(link: Link, action: str) -> str:
    """Do an operator action; returns what was done, in words."""
    if action == "rtl":
        return "RTL" if set_mode(link, RTL) else "RTL refused"
    if action == "pause":
        if set_mode(link, BRAKE):
            return "paused (BRAKE)"
        return "paused (LOITER)" if set_mode(link, LOITER) else "pause refused"
    if action == "continue":
        return "continuing (AUTO)" if set_mode(link, AUTO) else "AUTO refused"
    raise GcsError(f"unknown flight action {action!r}")


def _link_quality(link: Link) -> float | None:
    return link.link_quality_pct()  # per vehicle on a link several share


@dataclass(slots=True)
class _Clock:
    every_s: float
    last_s: float = field(default=-math.inf)

    def due(self, now_s: float) -> bool:
        if now_s - self.last_s >= self.every_s:
            self.last_s = now_s
            return True
        return False


def fly(
    link: Link,
    monitor: FlightMonitor,
    *,
    on_status: Callable[[FlightStatus], None] | None = None,
    hook: Callable[[FlightStatus], str | None] | None = None,
    on_interrupt: Callable[[FlightStatus], str | None] | None = None,
    on_action: Callable[[str], None] | None = None,
    status_every_s: float = 1.0,
    link_lost_s: float = 15.0,
    max_wall_s: float | None = None,
) -> FlightOutcome:
    """Arm, start and follow the flight to its end (see the module docstring).

    `on_status` gets a snapshot every `status_every_s`; `hook(status)` may return an action;
    Ctrl-C (KeyboardInterrupt) calls `on_interrupt(status)` for one (None: keep flying;
    without `on_interrupt` the interrupt propagates). The flight ends when the vehicle has
    been silent for `link_lost_s` (it flies on by itself: the outcome says "link_lost").
    """
    mission = monitor.mission
    last_nav = [i for i in mission.items if i.command <= _NAV_LAST]
    hovering_end = bool(last_nav) and last_nav[-1].command not in (20, 21)
    start_mission(link)
    actions: list[str] = []
    wall0 = time.monotonic()
    clock = _Clock(status_every_s)
    end = "timeout"
    while True:
        try:
            now = time.monotonic()
            link.heartbeat(now)
            msg = link.recv(0.2)
            now = time.monotonic()
            if msg is not None:
                monitor.feed(msg, now)
            reason = monitor.ended(hovering_end=hovering_end)
            if reason is not None:
                end = reason
                break
            if monitor.heartbeat_s is not None and now - monitor.heartbeat_s > link_lost_s:
                end = "link_lost"
                break
            if max_wall_s is not None and now - wall0 > max_wall_s:
                break
            if clock.due(now):
                status = monitor.status(now, _link_quality(link))
                if on_status is not None:
                    on_status(status)
                wanted = hook(status) if hook is not None else None
                if wanted:
                    _do(link, wanted, actions, on_action)
        except KeyboardInterrupt:
            if on_interrupt is None:
                raise
            wanted = on_interrupt(monitor.status(time.monotonic(), _link_quality(link)))
            if wanted:
                _do(link, wanted, actions, on_action)
    # the last telemetry in flight (final position, battery)
    drain = time.monotonic() + 0.2
    while time.monotonic() < drain and (msg := link.recv(0.05)) is not None:
        monitor.feed(msg, time.monotonic())
    completed = end == "complete" and len(monitor.sprayed) == len(monitor.plants)
    landed = not monitor.armed and monitor.lat_deg is not None and monitor.lon_deg is not None
    return FlightOutcome(
        completed=completed,
        end=end,
        sprayed=tuple(sorted(monitor.sprayed, key=lambda r: r.t_s)),
        plants=monitor.plants,
        items_reached=tuple(monitor.reached),
        flight_time_s=round(monitor.flight_time_s, 2),
        battery_start_pct=monitor.battery_start_pct,
        battery_end_pct=monitor.battery_pct,
        landed_at=(monitor.lat_deg, monitor.lon_deg) if landed else None,  # type: ignore[arg-type]
        stopped_at_item=None if completed else monitor.auto_seq,
        partly_sprayed=tuple(
            p.target_id for p in monitor.plants
            if p.hold_seq in monitor.pump_on and not monitor.is_sprayed(p)
        ),
        actions=tuple(actions),
        statustext=tuple(monitor.texts),
    )


def _do(
    link: Link, action: str, actions: list[str], on_action: Callable[[str], None] | None
) -> None:
    done = act(link, action)
    actions.append(action)
    log.info("operator: %s -> %s", action, done)
    if on_action is not None:
        on_action(done)


class TlogLink(Link):
    """A Link that writes every message it receives and sends to a telemetry log (.tlog:
    a big-endian 64-bit microsecond UNIX time before each MAVLink frame, as QGroundControl and
    MAVProxy write it; pymavlink's mavutil.mavlink_connection(path) reads it back)."""

    def __init__(
        self, url: str, *, tlog: Path | None, signing_key: bytes | None = None
    ) -> None:
        super().__init__(url, signing_key=signing_key)
        self._tlog: Any = None
        self.tlog_path = tlog
        if tlog is None:  # several vehicles: each `for_system` view keeps its own log
            return
        try:
            self._tlog = open(tlog, "wb")  # noqa: SIM115 (closed in close())
        except OSError:
            super().close()
            raise

    def for_system(self, system_id: int, *, tlog: Path | None = None) -> TlogLink:
        """A view on vehicle `system_id` (Link.for_system) writing its own telemetry log."""
        base = Link.for_system(self, system_id)
        view = object.__new__(TlogLink)
        view.__dict__.update(base.__dict__)
        view._tlog = None
        view.tlog_path = tlog
        if tlog is not None:
            view._tlog = open(tlog, "wb")  # noqa: SIM115 (closed in close())
        return view

    def _write(self, msg: Any) -> None:
        if self._tlog is None:
            return
        buf = msg.get_msgbuf()
        if buf:
            usec = int(time.time() * 1e6) & ~3
            self._tlog.write(struct.pack(">Q", usec) + bytes(buf))

    def recv(self, timeout_s: float) -> Any | None:
        msg = super().recv(timeout_s)
        if msg is not None:
            self._write(msg)
        return msg

    def send(self, msg: Any) -> None:
        super().send(msg)
        self._write(msg)

    def close(self) -> None:
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        super().close()


def tlog_path_for(report: Path | None, mission_path: Path) -> Path:
    """Where the telemetry log goes: next to the report (flight.json -> flight.tlog), else
    next to the mission with the UTC time in its name."""
    if report is not None:
        return report.with_suffix(".tlog")
    stamp = time.strftime("%Y%m%d-%H%M%S", time.gmtime())
    return mission_path.with_name(f"{mission_path.stem}-{stamp}.tlog")
