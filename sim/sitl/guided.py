"""Guided targets, heading and home for the SITL (a mixin of sim.sitl.autopilot.Autopilot).

As ArduCopter 4.5 answers them (ArduCopter/GCS_MAVLink_Copter.cpp
`handle_command_int_do_reposition`, `handle_MAV_CMD_CONDITION_YAW`, `handle_guided_request`;
libraries/GCS_MAVLink/GCS_Common.cpp `handle_mission_item`; ArduCopter/mode_auto.cpp
`do_guided`; DO_SET_HOME as Copter::set_home): DO_REPOSITION, SET_POSITION_TARGET_GLOBAL_INT and
MISSION_ITEM(_INT) with current = 2 fly to a point in GUIDED (current = 3 is acknowledged and
ignored, as Copter does); CONDITION_YAW turns at a rate in a direction; DO_SET_HOME /
GET_HOME_POSITION move and report home (RTL target, relative-altitude datum, mission seq 0).
`Command` is a COMMAND_LONG / COMMAND_INT as ArduPilot handles it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, geodetic_to_enu
from sim.sitl.mission_exec import MissionExecutor
from sim.sitl.mission_server import MISSION, StoredItem
from sim.sitl.modes import Mode

__all__ = ["ACCEPTED", "DENIED", "FAILED", "UNSUPPORTED", "Command", "GuidedCommands"]

R = mavlink
ACCEPTED = int(R.MAV_RESULT_ACCEPTED)
DENIED = int(R.MAV_RESULT_DENIED)
FAILED = int(R.MAV_RESULT_FAILED)
UNSUPPORTED = int(R.MAV_RESULT_UNSUPPORTED)
_FAR_FROM_ORIGIN_M = 50_000.0  # AP_AHRS: home further than this from the EKF origin is refused
_YAW_SLEW_DEG_S = 60.0  # ATC_SLEW_YAW default (6000 cdeg/s): the default CONDITION_YAW rate


@dataclass(frozen=True, slots=True)
class Command:
    """A COMMAND_LONG or COMMAND_INT as ArduPilot sees it (COMMAND_LONG x/y are degrees)."""

    command: int
    p: tuple[float, float, float, float]
    x: float
    y: float
    z: float
    frame: int
    is_int: bool

    @classmethod
    def from_message(cls, msg: Any) -> Command:
        p = (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4))
        if msg.get_type() == "COMMAND_INT":
            return cls(int(msg.command), p, float(msg.x), float(msg.y), float(msg.z),
                       int(msg.frame), True)  # fmt: skip
        frame = 3 if int(msg.command) == 22 else 0  # mav_frame_for_command_long
        return cls(int(msg.command), p, float(msg.param5), float(msg.param6),
                   float(msg.param7), frame, False)  # fmt: skip

    def lat_lon_e7(self) -> tuple[int, int]:
        if self.is_int:
            return int(self.x), int(self.y)
        return round(self.x * 1e7), round(self.y * 1e7)


def _guided_stored(msg: Any) -> StoredItem:
    """A guided MISSION_ITEM(_INT) as AP_Mission decodes it (float lat/lon rounded to 1e-7)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    else:
        x, y = round(float(msg.x) * 1e7), round(float(msg.y) * 1e7)
    return StoredItem(
        seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command), autocontinue=True,
        param1=float(msg.param1), param2=float(msg.param2), param3=float(msg.param3),
        param4=float(msg.param4), x=x, y=y, z=float(msg.z),
    )  # fmt: skip


def _valid_lat_lon(x: int, y: int) -> bool:
    return -900_000_000 <= x <= 900_000_000 and -1_800_000_000 <= y <= 1_800_000_000


class GuidedCommands(MissionExecutor):
    """Guided goto, yaw and home (mixed into Autopilot)."""

    home_locked: bool
    _yaw_hold_deg: float | None

    def position_geodetic(self) -> tuple[float, float, float]:
        raise NotImplementedError

    def set_mode(self, mode: int) -> bool:
        raise NotImplementedError

    @property
    def relative_alt_m(self) -> float:
        """Altitude above home (GLOBAL_POSITION_INT.relative_alt)."""
        return float(self.model.pos_enu[2]) - float(self.home_enu[2])

    def _cmd_reposition(self, c: Command) -> int:
        """handle_command_int_do_reposition: GUIDED, or param2 bit 0 to switch to it."""
        change_mode = int(c.p[1]) & 1 if math.isfinite(c.p[1]) else 0
        if self.mode != Mode.GUIDED and not change_mode:
            return DENIED
        x, y = c.lat_lon_e7()
        frame = c.frame if c.is_int else 6  # a COMMAND_LONG's altitude taken relative to home
        return self._guided_goto(x, y, c.z, frame, change_mode=True, denied=DENIED)

    def _guided_goto(
        self, x: int, y: int, alt_m: float, frame: int, *, change_mode: bool, denied: int
    ) -> int:
        """Fly to lat/lon (x, y: degrees * 1e7) at `alt_m` in MAV_FRAME `frame` in GUIDED.
        Accepted on the ground too, where GUIDED keeps the vehicle landed (pos_control_run)."""
        if not math.isfinite(alt_m) or not _valid_lat_lon(x, y):
            return denied
        kind = {5: 0, 6: 3, 11: 10}.get(frame, frame)
        target = self.item_enu(
            StoredItem(seq=0, frame=kind, command=16, autocontinue=True, param1=0.0,
                       param2=0.0, param3=0.0, param4=0.0, x=x, y=y, z=alt_m)
        )  # fmt: skip
        if target is None:
            return denied
        if self.mode != Mode.GUIDED and not (change_mode and self.set_mode(Mode.GUIDED)):
            return FAILED
        if self._armed and not self.model.landed:
            self._goto(target)
        return ACCEPTED

    def guided_mission_item(self, msg: Any) -> list[Any]:
        """MISSION_ITEM(_INT) with current = 2 (guided goto) or 3 (change altitude), answered
        with MISSION_ACK (GCS_MAVLINK::handle_mission_item, ModeAuto::do_guided)."""
        item = _guided_stored(msg)
        result = int(R.MAV_MISSION_ERROR)
        if int(msg.current) == 3:
            result = self._change_alt(item)
        elif self.mode == Mode.GUIDED and item.command == R.MAV_CMD_NAV_WAYPOINT:
            ok = self._guided_goto(item.x, item.y, item.z, item.frame, change_mode=False,
                                   denied=FAILED)  # fmt: skip
            result = int(R.MAV_MISSION_ACCEPTED) if ok == ACCEPTED else result
        elif self.mode == Mode.GUIDED and item.command == R.MAV_CMD_CONDITION_YAW:
            p = (item.param1, item.param2, item.param3, item.param4)
            if self._cmd_condition_yaw(Command(115, p, 0.0, 0.0, 0.0, 2, False)) == ACCEPTED:
                result = int(R.MAV_MISSION_ACCEPTED)
        ack = self.mav.mission_ack_encode(
            int(msg.get_srcSystem()), int(msg.get_srcComponent()), result, MISSION
        )
        return [ack]

    def _change_alt(self, item: StoredItem) -> int:
        """current = 3: ArduCopter accepts it and changes nothing (its handler is a To-Do)."""
        if not math.isfinite(item.z):
            return int(R.MAV_MISSION_INVALID_PARAM7)
        return int(R.MAV_MISSION_ACCEPTED)

    # -- yaw ----------------------------------------------------------------------------------
    def _cmd_condition_yaw(self, c: Command) -> int:
        """handle_MAV_CMD_CONDITION_YAW: param1 0..360 deg, param2 deg/s (0: default slew),
        param3 direction (-1 ccw, 1 cw, 0 shortest), param4 1 relative / 0 absolute."""
        angle, rate, direction, relative = c.p
        if not (0.0 <= angle <= 360.0) or relative not in (0.0, 1.0):
            return FAILED
        heading = math.degrees(float(self.model.euler_rad[2])) % 360.0
        if relative == 1.0:
            offset = angle if direction >= 0 else -angle
        else:
            offset = (angle - heading + 180.0) % 360.0 - 180.0
            if direction < 0 and offset > 0:
                offset -= 360.0
            elif direction > 0 and offset < 0:
                offset += 360.0
        rate_deg_s = _YAW_SLEW_DEG_S
        if math.isfinite(rate) and rate > 0.0:
            rate_deg_s = min(rate, _YAW_SLEW_DEG_S)
        if self.mode in (Mode.AUTO, Mode.GUIDED) and self._armed and not self.model.landed:
            self._turn(offset, rate_deg_s)
        return ACCEPTED

    def _turn(self, offset_deg: float, rate_deg_s: float) -> None:
        heading = math.degrees(float(self.model.euler_rad[2]))
        self._yaw_hold_deg = (heading + offset_deg) % 360.0
        turn = getattr(self.model, "turn_yaw", None)
        if callable(turn):
            turn(offset_deg, rate_deg_s)
            return
        target = self._target_enu if self._target_enu is not None else self.model.pos_enu
        self.model.set_position_target(
            np.asarray(target, dtype=float), speed_m_s=self.speed_m_s, yaw_deg=self._yaw_hold_deg
        )

    # -- home ---------------------------------------------------------------------------------
    def _cmd_get_home(self, _c: Command) -> int:
        self.telemetry.request([242.0, 0, 0, 0], 0.0)
        return ACCEPTED

    def _cmd_set_home(self, c: Command) -> int:
        """DO_SET_HOME: param1 = 1 the current position, 0 the given lat/lon/alt (AMSL for
        COMMAND_LONG; COMMAND_INT in its frame). Home then stays until set again (locked)."""
        if c.p[0] == 1.0:
            self._set_home_here()
        elif c.p[0] == 0.0:
            x, y = c.lat_lon_e7()
            if not _valid_lat_lon(x, y) or not math.isfinite(c.z):
                return FAILED
            lat, lon = x * 1e-7, y * 1e-7
            enu = geodetic_to_enu(self.origin, lat, lon, self.origin.alt_m)
            if math.hypot(float(enu[0]), float(enu[1])) > _FAR_FROM_ORIGIN_M:
                return FAILED
            amsl = c.z
            if c.frame in (3, 6):
                amsl = c.z + self.home.alt_m
            elif c.frame in (10, 11):
                amsl = c.z + self.origin.alt_m + self.ground_at(float(enu[0]), float(enu[1]))
            self.set_home(GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=amsl))
        else:
            return FAILED
        self.home_locked = True
        return ACCEPTED

    def _set_home_here(self) -> None:
        lat, lon, alt = self.position_geodetic()
        self.set_home(GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=alt))

    def set_home(self, home: GeoOrigin) -> None:
        """Move home (RTL target, relative-altitude datum, mission seq 0) and announce it."""
        self.home = home
        self.home_enu = np.asarray(
            geodetic_to_enu(self.origin, home.lat_deg, home.lon_deg, home.alt_m), dtype=float
        ).reshape(3)
        self.telemetry.request([242.0, 0, 0, 0], 0.0)
