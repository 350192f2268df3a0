"""The SITL's flight logic and command answers against ArduCopter's (no sockets).

Each test drives `Autopilot.handle` / `Autopilot.step` with wire-encoded messages from a ground
station (system 255, component 190) and checks what ArduCopter 4.5 would answer or do (see
/work/notes/C_flight_behaviours.md for the source functions).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, enu_to_geodetic
from sim.sitl.autopilot import Autopilot, AutopilotConfig, Mode
from sim.sitl.model import KinematicModel
from sim.sitl.sitl import build_autopilot

R = mavlink
GCS = mavlink.MAVLink(None, 255, 190)
HOME = GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=200.0)
NAN = math.nan
Row = tuple[int, int, float, float, float, float, float]


def wire(msg: object, sender: mavlink.MAVLink = GCS) -> object:
    return mavlink.MAVLink(None).parse_char(bytearray(msg.pack(sender)))  # type: ignore[attr-defined]


def lat_lon(east_m: float, north_m: float) -> tuple[float, float]:
    lat, lon, _ = enu_to_geodetic(HOME, np.array([east_m, north_m, 0.0]))
    return float(lat), float(lon)


class Vehicle:
    """An Autopilot on the kinematic model (or any Autopilot) and a scripted ground station."""

    def __init__(self, ap: Autopilot | None = None, **config: object) -> None:
        if ap is None:
            config.setdefault("auto_options", 1)  # most tests arm in AUTO (AllowArming)
            ap = Autopilot(KinematicModel(), HOME, config=AutopilotConfig(**config))  # type: ignore[arg-type]
        self.ap = ap
        self.out: list[object] = []

    def send(self, msg: object, sender: mavlink.MAVLink = GCS) -> list[object]:
        replies = self.ap.handle(wire(msg, sender), 0.0)
        self.out += replies
        return replies

    def answer(self, msg: object, sender: mavlink.MAVLink = GCS) -> object:
        """The one COMMAND_ACK or MISSION_ACK `msg` gets (STATUSTEXT aside)."""
        acks = [m for m in self.send(msg, sender)
                if m.get_type() in ("COMMAND_ACK", "MISSION_ACK")]  # type: ignore[attr-defined]  # fmt: skip
        assert len(acks) == 1
        return acks[0]

    def command(self, cmd: int, *params: float) -> int:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        acks = [m for m in self.send(GCS.command_long_encode(1, 1, cmd, 0, *p))
                if m.get_type() == "COMMAND_ACK"]  # type: ignore[attr-defined]  # fmt: skip
        assert len(acks) == 1 and acks[0].command == cmd  # type: ignore[attr-defined]
        return int(acks[0].result)  # type: ignore[attr-defined]

    def set_param(self, name: str, value: float) -> None:
        self.send(GCS.param_set_encode(1, 1, name.encode(), value, R.MAV_PARAM_TYPE_REAL32))
        assert self.ap.params.get(name) == value

    def fly(self, seconds: float, until: Callable[[Autopilot], bool] | None = None) -> float:
        """Step up to `seconds`; return the simulated time spent."""
        t0 = self.ap.t_s
        for _ in range(round(seconds / 0.02)):
            self.out += self.ap.step(0.02, 0.0)
            if until is not None and until(self.ap):
                break
        return self.ap.t_s - t0

    def texts(self) -> list[str]:
        return [m.text for m in self.of_type("STATUSTEXT")]  # type: ignore[attr-defined]

    def of_type(self, kind: str) -> list[object]:
        return [m for m in self.out if m.get_type() == kind]  # type: ignore[attr-defined]

    def take_off(self, alt_m: float = 10.0) -> None:
        assert self.command(176, 1.0, Mode.GUIDED) == R.MAV_RESULT_ACCEPTED
        assert self.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
        assert self.command(22, 0, 0, 0, 0, 0, 0, alt_m) == R.MAV_RESULT_ACCEPTED
        self.fly(60.0, until=lambda ap: ap.relative_alt_m > alt_m - 0.2)
        assert self.ap.relative_alt_m == pytest.approx(alt_m, abs=0.3)

    def upload(self, rows: list[Row]) -> None:
        """rows: (command, frame, p1, p2, east_m, north_m, alt) with home prepended."""
        rows = [(16, 0, 0.0, 0.0, 0.0, 0.0, HOME.alt_m), *rows]
        self.send(GCS.mission_count_encode(1, 1, len(rows), 0))
        for seq, (cmd, frame, p1, p2, e, n, alt) in enumerate(rows):
            x = y = 0
            if not math.isnan(e):
                lat, lon = lat_lon(e, n)
                x, y = round(lat * 1e7), round(lon * 1e7)
            z = 0.0 if math.isnan(alt) else alt
            self.send(GCS.mission_item_int_encode(
                1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, 0.0, x, y, z, 0
            ))  # fmt: skip
        acks = self.of_type("MISSION_ACK")
        assert acks and acks[-1].type == 0  # type: ignore[attr-defined]


# -- 1. re-arm after a landing; auto-disarm --------------------------------------------------
def _six_dof() -> Autopilot:
    return build_autopilot(home_lat_lon=(HOME.lat_deg, HOME.lon_deg), model="6dof")


def _kinematic() -> Autopilot:
    return build_autopilot(home_lat_lon=(HOME.lat_deg, HOME.lon_deg), model="kinematic")


@pytest.mark.parametrize("make", [_kinematic, _six_dof], ids=["kinematic", "6dof"])
def test_arms_and_flies_again_after_a_landing(make: Callable[[], Autopilot]) -> None:
    v = Vehicle(make())
    for flight in range(2):
        v.take_off(8.0)
        assert v.command(20) == R.MAV_RESULT_ACCEPTED  # RTL
        v.fly(120.0, until=lambda ap: not ap.model.armed)
        assert not v.ap.model.armed and v.ap.model.landed, f"flight {flight} did not land"
        v.fly(2.0)  # the landing is over: the model must not hold on to it
    assert v.command(176, 1.0, Mode.GUIDED) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    v.fly(3.0)
    assert v.ap.model.armed  # stays armed (the 6-DoF model used to disarm itself again)
    assert v.command(22, 0, 0, 0, 0, 0, 0, 6.0) == R.MAV_RESULT_ACCEPTED
    v.fly(30.0, until=lambda ap: ap.model.pos_enu[2] > 5.8)
    assert v.ap.model.pos_enu[2] > 5.8


def test_auto_disarm_after_disarm_delay_on_the_ground() -> None:
    v = Vehicle()
    v.command(176, 1.0, Mode.GUIDED)
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    spent = v.fly(30.0, until=lambda ap: not ap.model.armed)
    assert spent == pytest.approx(10.0, abs=0.1)  # DISARM_DELAY default 10 s
    assert any("Disarming motors" in t for t in v.texts())
    v.set_param("DISARM_DELAY", 3.0)
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    assert v.fly(30.0, until=lambda ap: not ap.model.armed) == pytest.approx(3.0, abs=0.1)
    v.set_param("DISARM_DELAY", 0.0)  # 0: never
    v.command(400, 1.0)
    v.fly(30.0)
    assert v.ap.model.armed


def test_land_mode_disarms_at_touchdown_and_takeoff_resets_the_idle_timer() -> None:
    v = Vehicle()
    v.take_off(5.0)
    v.fly(20.0)  # hovering: no auto-disarm in the air
    assert v.ap.model.armed
    assert v.command(21) == R.MAV_RESULT_ACCEPTED
    v.fly(60.0, until=lambda ap: ap.model.landed)
    v.fly(0.1)
    assert not v.ap.model.armed


# -- 2. takeoffs -------------------------------------------------------------------------------
def test_mission_takeoff_in_the_air_completes_at_the_current_altitude() -> None:
    v = Vehicle()
    v.upload([
        (22, 3, 0, 0, NAN, NAN, 20.0),
        (16, 3, 0, 0, 20.0, 0.0, 20.0),
        (22, 3, 0, 0, NAN, NAN, 5.0),  # below the vehicle: must not descend
        (16, 3, 0, 0, 20.0, 20.0, 20.0),
    ])  # fmt: skip
    v.command(176, 1.0, Mode.AUTO)
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    v.fly(120.0, until=lambda ap: 2 in ap.reached)
    lowest = [math.inf]

    def watch(ap: Autopilot) -> bool:
        lowest[0] = min(lowest[0], float(ap.model.pos_enu[2]))
        return 4 in ap.reached

    reached_3 = v.fly(1.0, until=lambda ap: 3 in ap.reached)
    assert reached_3 <= 0.1  # at once
    v.fly(120.0, until=watch)
    assert 4 in v.ap.reached and lowest[0] > 19.3


def test_guided_takeoff_only_from_the_ground_upwards() -> None:
    v = Vehicle()
    v.command(176, 1.0, Mode.GUIDED)
    assert v.command(22, 0, 0, 0, 0, 0, 0, 10.0) == R.MAV_RESULT_FAILED  # disarmed
    v.command(400, 1.0)
    bad_frame = GCS.command_int_encode(1, 1, 0, 22, 0, 0, 0, 0, 0, 0, 0, 0, 10.0)
    ack = v.answer(bad_frame)
    assert ack.result == R.MAV_RESULT_DENIED  # type: ignore[attr-defined]  # frame must be 3
    assert v.command(22, 0, 0, 0, 0, 0, 0, -1.0) == R.MAV_RESULT_FAILED  # downwards
    assert v.command(22, 0, 0, 0, 0, 0, 0, 10.0) == R.MAV_RESULT_ACCEPTED
    v.fly(20.0)
    assert v.command(22, 0, 0, 0, 0, 0, 0, 30.0) == R.MAV_RESULT_FAILED  # already flying
    assert v.ap.model.pos_enu[2] == pytest.approx(10.0, abs=0.3)


def test_loiter_and_alt_hold_take_off_and_brake_cannot_arm() -> None:
    v = Vehicle()
    assert v.command(176, 1.0, Mode.BRAKE) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_FAILED
    assert v.command(176, 1.0, Mode.ALT_HOLD) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    assert v.command(22, 0, 0, 0, 0, 0, 0, 5.0) == R.MAV_RESULT_FAILED  # must navigate
    assert v.command(22, 0, 0, 1, 0, 0, 0, 5.0) == R.MAV_RESULT_ACCEPTED  # param3: pilot nav ok
    v.fly(20.0)
    assert v.ap.model.pos_enu[2] == pytest.approx(5.0, abs=0.3)


# -- 3. mission NAV_LAND and MIS_OPTIONS -------------------------------------------------------
def refill_mission() -> list[Row]:
    return [
        (22, 3, 0, 0, NAN, NAN, 10.0),
        (16, 3, 0, 0, 20.0, 0.0, 10.0),
        (21, 3, 0, 0, 20.0, 0.0, 0.0),  # a refill landing inside the mission
        (178, 2, 1, 6.0, NAN, NAN, NAN),  # DO items between are passed over
        (22, 3, 0, 0, NAN, NAN, 10.0),
        (16, 3, 0, 0, 0.0, 20.0, 10.0),
        (20, 2, 0, 0, NAN, NAN, NAN),
    ]


def test_mission_landing_disarms_and_stops_without_continue_after_land() -> None:
    v = Vehicle()
    v.upload(refill_mission())
    v.command(176, 1.0, Mode.AUTO)
    v.command(400, 1.0)
    v.fly(300.0, until=lambda ap: not ap.model.armed)
    v.fly(30.0)
    assert not v.ap.model.armed and v.ap.model.landed
    assert v.ap.reached == [1, 2]  # the NAV_LAND is never completed (verify_land)
    assert v.ap.mission_state == R.MISSION_STATE_ACTIVE and v.ap.current_seq == 0  # reset
    v.fly(1.0)
    assert v.of_type("MISSION_CURRENT")[-1].seq == 0  # type: ignore[attr-defined]
    assert math.hypot(*(v.ap.model.pos_enu[:2] - [20.0, 0.0])) < 1.5
    assert "Landed for refill" not in v.texts()


@pytest.mark.parametrize("how", ["param", "config"])
def test_continue_after_land_goes_on_with_the_next_takeoff(how: str) -> None:
    v = Vehicle(mission_options=4) if how == "config" else Vehicle()
    if how == "param":
        v.set_param("MIS_OPTIONS", 4.0)  # ContinueAfterLand, over the PARAM protocol
    assert v.ap.params.get("MIS_OPTIONS") == 4.0
    v.upload(refill_mission())
    v.command(176, 1.0, Mode.AUTO)
    v.command(400, 1.0)
    armed: list[bool] = []
    v.fly(600.0, until=lambda ap: armed.append(ap.model.armed) or (
        ap.mission_state == R.MISSION_STATE_COMPLETE and not ap.model.armed))  # fmt: skip
    assert all(armed[: len(armed) - 1])  # armed on the ground through the refill
    assert v.ap.reached == [1, 2, 3, 4, 5, 6, 7]
    assert v.texts().count("Landed for refill") == 1
    assert np.hypot(*v.ap.model.pos_enu[:2]) < 1.5  # RTL home at the end


def test_continue_after_land_needs_a_takeoff_next() -> None:
    v = Vehicle(mission_options=4)
    v.upload([(22, 3, 0, 0, NAN, NAN, 10.0), (21, 3, 0, 0, NAN, NAN, 0.0),
              (16, 3, 0, 0, 10.0, 0.0, 10.0)])  # fmt: skip
    v.command(176, 1.0, Mode.AUTO)
    v.command(400, 1.0)
    v.fly(120.0, until=lambda ap: not ap.model.armed)
    assert not v.ap.model.armed and v.ap.reached == [1]


def test_nav_delay_on_the_ground_counts_towards_auto_disarm() -> None:
    v = Vehicle(mission_options=4, refill_wait_s=0.0)
    v.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (21, 3, 0, 0, NAN, NAN, 0.0),
              (93, 2, 30.0, 0, NAN, NAN, NAN), (22, 3, 0, 0, NAN, NAN, 5.0)])  # fmt: skip
    v.command(176, 1.0, Mode.AUTO)
    v.command(400, 1.0)
    v.fly(120.0, until=lambda ap: 2 in ap.reached)
    spent = v.fly(60.0, until=lambda ap: not ap.model.armed)
    assert spent == pytest.approx(10.0, abs=0.5)  # DISARM_DELAY < the 30 s delay


# -- 4. guided MISSION_ITEM (current = 2 / 3) --------------------------------------------------
def test_mission_item_current_2_is_a_guided_goto_acked_to_the_sender() -> None:
    v = Vehicle()
    v.take_off(10.0)
    lat, lon = lat_lon(30.0, 10.0)
    goto = GCS.mission_item_encode(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, lat, lon, 12.0)
    ack = v.answer(goto)
    assert ack.get_type() == "MISSION_ACK"  # type: ignore[attr-defined]
    assert (ack.type, ack.target_system, ack.target_component) == (0, 255, 190)  # type: ignore[attr-defined]
    assert len(v.ap.server.lists[0]) <= 1  # not part of the mission
    v.fly(60.0, until=lambda ap: float(np.linalg.norm(ap.model.pos_enu - [30, 10, 12])) < 0.3)
    assert v.ap.model.pos_enu == pytest.approx([30.0, 10.0, 12.0], abs=0.3)
    assert v.command(176, 1.0, Mode.LOITER) == R.MAV_RESULT_ACCEPTED
    x, y = round(lat * 1e7), round(lon * 1e7)
    ack = v.answer(GCS.mission_item_int_encode(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, x, y, 5.0))
    assert ack.type == R.MAV_MISSION_ERROR  # type: ignore[attr-defined]  # GUIDED only (do_guided)
    ack = v.answer(GCS.mission_item_encode(1, 1, 0, 3, 16, 3, 1, 0, 0, 0, 0, lat, lon, 20.0))
    assert ack.type == R.MAV_MISSION_ACCEPTED  # type: ignore[attr-defined]  # change-alt: acked


# -- 5. commands -------------------------------------------------------------------------------
def test_set_mode_message_and_acks_go_to_the_sender() -> None:
    v = Vehicle()
    other = mavlink.MAVLink(None, 42, 7)
    ack = v.answer(GCS.set_mode_encode(1, 1, Mode.GUIDED), sender=other)
    assert (ack.command, ack.result) == (11, R.MAV_RESULT_ACCEPTED)  # type: ignore[attr-defined]
    assert (ack.target_system, ack.target_component) == (42, 7)  # type: ignore[attr-defined]
    assert v.ap.mode == Mode.GUIDED
    ack = v.answer(GCS.set_mode_encode(1, 1, 99))
    assert ack.result == R.MAV_RESULT_FAILED  # type: ignore[attr-defined]
    ack = v.answer(GCS.set_mode_encode(1, 0, Mode.LOITER))  # no custom-mode flag
    assert ack.result == R.MAV_RESULT_DENIED and v.ap.mode == Mode.GUIDED  # type: ignore[attr-defined]
    ack = v.answer(GCS.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0), sender=other)
    assert ack.result == R.MAV_RESULT_UNSUPPORTED and ack.target_system == 42  # type: ignore[attr-defined]


def test_condition_yaw_turns_at_the_rate_in_the_direction() -> None:
    v = Vehicle()
    v.take_off(5.0)

    def heading() -> float:
        return math.degrees(float(v.ap.model.euler_rad[2])) % 360.0

    start = heading()
    assert v.command(115, (start + 90.0) % 360.0, 30.0, 1.0, 0.0) == R.MAV_RESULT_ACCEPTED
    v.fly(1.0)
    assert (heading() - start) % 360.0 == pytest.approx(30.0, abs=1.5)
    v.fly(4.0)
    assert (heading() - start) % 360.0 == pytest.approx(90.0, abs=0.5)
    assert v.command(115, 45.0, 0.0, -1.0, 1.0) == R.MAV_RESULT_ACCEPTED  # 45 ccw, relative
    v.fly(3.0)
    assert (heading() - start) % 360.0 == pytest.approx(45.0, abs=0.5)
    assert v.command(115, 400.0, 0.0, 0.0, 0.0) == R.MAV_RESULT_FAILED
    assert v.command(115, 10.0, 0.0, 0.0, 2.0) == R.MAV_RESULT_FAILED


def test_home_set_read_and_flown_to() -> None:
    v = Vehicle()
    lat, lon = lat_lon(15.0, -10.0)
    assert v.command(179, 0.0, 0, 0, 0, lat, lon, 205.0) == R.MAV_RESULT_ACCEPTED
    v.out.clear()
    assert v.command(410) == R.MAV_RESULT_ACCEPTED  # GET_HOME_POSITION
    v.fly(0.02)
    home = v.of_type("HOME_POSITION")[0]
    # COMMAND_LONG carries lat/lon as float32: what ArduPilot receives
    lat32, lon32 = float(np.float32(lat)), float(np.float32(lon))
    assert (home.latitude, home.longitude, home.altitude) == (  # type: ignore[attr-defined]
        round(lat32 * 1e7), round(lon32 * 1e7), 205000)
    v.send(GCS.mission_request_int_encode(1, 1, 0, 0))  # mission seq 0 is home
    assert v.of_type("MISSION_ITEM_INT")[-1].x == round(lat32 * 1e7)  # type: ignore[attr-defined]
    v.take_off(10.0)  # home is locked: arming does not move it
    assert v.ap.home.lat_deg == pytest.approx(round(lat32 * 1e7) * 1e-7, abs=1e-9)
    assert v.command(20) == R.MAV_RESULT_ACCEPTED
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert v.ap.model.pos_enu[:2] == pytest.approx([15.0, -10.0], abs=1.0)
    assert v.command(179, 2.0) == R.MAV_RESULT_FAILED
    far_lat, far_lon = lat_lon(0.0, 80_000.0)
    assert v.command(179, 0.0, 0, 0, 0, far_lat, far_lon, 200.0) == R.MAV_RESULT_FAILED
    assert v.command(179, 1.0) == R.MAV_RESULT_ACCEPTED  # here
    assert v.ap.home.lat_deg == pytest.approx(v.ap.position_geodetic()[0], abs=1e-9)


def test_arming_moves_an_unlocked_home_to_where_the_vehicle_is() -> None:
    v = Vehicle()
    v.take_off(6.0)
    lat, lon = lat_lon(25.0, 0.0)
    v.send(GCS.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0,
                                  round(lat * 1e7), round(lon * 1e7), 6.0))  # fmt: skip
    v.fly(60.0, until=lambda ap: abs(ap.model.pos_enu[0] - 25.0) < 0.2)
    v.command(21)
    v.fly(60.0, until=lambda ap: not ap.model.armed)
    v.command(176, 1.0, Mode.GUIDED)
    v.command(400, 1.0)
    assert v.ap.home.lat_deg == pytest.approx(lat, abs=1e-6)
    assert v.ap.home.lon_deg == pytest.approx(lon, abs=1e-6)


def test_brake_and_loiter_stop_and_hold() -> None:
    v = Vehicle()
    v.take_off(10.0)
    lat, lon = lat_lon(200.0, 0.0)
    v.send(GCS.set_position_target_global_int_encode(0, 1, 1, 6, 0b110111111000,
                                                     round(lat * 1e7), round(lon * 1e7), 10.0,
                                                     0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    v.fly(15.0)
    assert np.hypot(*v.ap.model.vel_enu[:2]) > 4.0
    for mode in (Mode.BRAKE, Mode.LOITER):
        at = v.ap.model.pos_enu.copy()
        assert v.command(176, 1.0, mode) == R.MAV_RESULT_ACCEPTED
        v.fly(10.0)
        held = v.ap.model.pos_enu.copy()
        assert np.hypot(*v.ap.model.vel_enu[:2]) < 0.1
        assert 0.0 < held[0] - at[0] < 12.0  # stopped a little beyond where it was told
        v.fly(10.0)
        assert v.ap.model.pos_enu == pytest.approx(held, abs=0.05)
        v.command(176, 1.0, Mode.GUIDED)
        v.send(GCS.set_position_target_global_int_encode(0, 1, 1, 6, 0b110111111000,
                                                         round(lat * 1e7), round(lon * 1e7),
                                                         10.0, 0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
        v.fly(10.0)


def test_change_speed_and_reposition_rules() -> None:
    v = Vehicle()
    v.take_off(10.0)
    assert v.command(178, 1.0, 0.0) == R.MAV_RESULT_DENIED  # speed must be > 0
    assert v.command(178, 4.0, 3.0) == R.MAV_RESULT_DENIED  # SPEED_TYPE_ENUM_END
    assert v.command(178, 1.0, 2.0) == R.MAV_RESULT_ACCEPTED
    lat, lon = lat_lon(100.0, 0.0)
    v.send(GCS.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0,
                                  round(lat * 1e7), round(lon * 1e7), 10.0))  # fmt: skip
    v.fly(15.0)
    assert np.hypot(*v.ap.model.vel_enu[:2]) == pytest.approx(2.0, abs=0.05)
    v.command(176, 1.0, Mode.LOITER)
    assert v.command(178, 1.0, 3.0) == R.MAV_RESULT_FAILED  # LOITER takes no speed change
    ack = v.answer(GCS.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0,
                                           round(lat * 1e7), round(lon * 1e7), 10.0))  # fmt: skip
    assert ack.result == R.MAV_RESULT_DENIED  # type: ignore[attr-defined]  # not GUIDED, no flag
    ack = v.answer(GCS.command_int_encode(1, 1, 6, 192, 0, 0, -1, 1, 0, 0,
                                           round(lat * 1e7), round(lon * 1e7), 10.0))  # fmt: skip
    assert ack.result == R.MAV_RESULT_ACCEPTED and v.ap.mode == Mode.GUIDED  # type: ignore[attr-defined]


def test_wpnav_and_rtl_parameters_change_the_flight() -> None:
    v = Vehicle()
    v.set_param("WPNAV_SPEED", 300.0)  # cm/s
    v.set_param("RTL_ALT", 2500.0)  # cm
    v.take_off(10.0)
    lat, lon = lat_lon(80.0, 0.0)
    v.send(GCS.set_position_target_global_int_encode(0, 1, 1, 6, 0b110111111000,
                                                     round(lat * 1e7), round(lon * 1e7), 10.0,
                                                     0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
    v.fly(15.0)
    assert np.hypot(*v.ap.model.vel_enu[:2]) == pytest.approx(3.0, abs=0.05)
    v.command(20)
    top = [0.0]
    v.fly(200.0, until=lambda ap: top.__setitem__(0, max(top[0], ap.model.pos_enu[2]))
          or not ap.model.armed)  # fmt: skip
    assert top[0] == pytest.approx(25.0, abs=0.8)  # RTL_ALT, not the config's 15 m


def test_arming_in_auto_follows_auto_options() -> None:
    v = Vehicle(auto_options=0)  # ArduCopter's default
    v.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (16, 3, 0, 0, 10.0, 0.0, 5.0)])
    assert v.command(176, 1.0, Mode.AUTO) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_FAILED
    assert any("not armable" in t for t in v.texts())
    # what a ground station does on a real ArduCopter: arm in GUIDED, then start AUTO
    v.command(176, 1.0, Mode.GUIDED)
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    assert v.command(300) == R.MAV_RESULT_ACCEPTED
    v.fly(60.0, until=lambda ap: 2 in ap.reached)
    assert v.ap.reached == [1, 2]


def test_relative_altitudes_follow_home_after_re_homing_on_a_hill() -> None:
    def slope(x_m: float, _y_m: float) -> float:
        return 0.2 * x_m  # 10 m higher 50 m east

    v = Vehicle(Autopilot(KinematicModel(ground_m=slope), HOME, ground_m=slope))
    v.take_off(15.0)
    lat, lon = lat_lon(50.0, 0.0)
    v.send(GCS.command_int_encode(1, 1, 6, 192, 0, 0, -1, 0, 0, 0,
                                  round(lat * 1e7), round(lon * 1e7), 15.0))  # fmt: skip
    v.fly(60.0, until=lambda ap: abs(ap.model.pos_enu[0] - 50.0) < 0.1)
    v.command(21)
    v.fly(120.0, until=lambda ap: not ap.model.armed)
    v.take_off(5.0)  # re-homed at arming: 5 m above the hill, not above the first home
    assert v.ap.home.alt_m == pytest.approx(HOME.alt_m + 10.0, abs=0.1)
    assert v.ap.model.pos_enu[2] == pytest.approx(15.0, abs=0.3)
    v.out.clear()
    v.fly(1.0)
    gpi = v.of_type("GLOBAL_POSITION_INT")[-1]
    assert gpi.relative_alt == pytest.approx(5000, abs=300)  # type: ignore[attr-defined]
    assert gpi.alt == pytest.approx((HOME.alt_m + 15.0) * 1000, abs=300)  # type: ignore[attr-defined]


def test_vertical_speeds_follow_change_speed_and_land_parameters() -> None:
    v = Vehicle()
    v.command(176, 1.0, Mode.GUIDED)
    assert v.command(178, 2.0, 1.0) == R.MAV_RESULT_ACCEPTED  # climb speed 1 m/s
    v.command(400, 1.0)
    v.command(22, 0, 0, 0, 0, 0, 0, 15.0)
    v.fly(5.0)
    assert v.ap.model.vel_enu[2] == pytest.approx(1.0, abs=0.02)
    v.fly(60.0, until=lambda ap: ap.model.pos_enu[2] > 14.8)
    assert v.command(17) == R.MAV_RESULT_ACCEPTED and v.ap.mode == Mode.LOITER  # LOITER_UNLIM
    v.fly(3.0)
    v.command(21)  # LAND: WPNAV_SPEED_DN down to LAND_ALT_LOW (10 m), then LAND_SPEED
    v.fly(30.0, until=lambda ap: ap.model.pos_enu[2] < 12.0)
    assert v.ap.model.vel_enu[2] == pytest.approx(-1.5, abs=0.05)
    v.fly(30.0, until=lambda ap: ap.model.pos_enu[2] < 5.0)
    assert v.ap.model.vel_enu[2] == pytest.approx(-0.5, abs=0.05)


def test_a_completed_mission_starts_over_from_the_first_item() -> None:
    v = Vehicle()
    v.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (16, 3, 0, 0, 10.0, 0.0, 5.0),
              (20, 2, 0, 0, NAN, NAN, NAN)])  # fmt: skip
    v.command(176, 1.0, Mode.GUIDED)
    v.command(400, 1.0)
    assert v.command(300) == R.MAV_RESULT_ACCEPTED
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert v.ap.mission_state == R.MISSION_STATE_COMPLETE and v.ap.reached == [1, 2, 3]
    v.command(176, 1.0, Mode.GUIDED)
    v.command(400, 1.0)
    assert v.command(300) == R.MAV_RESULT_ACCEPTED
    assert v.ap.mission_state == R.MISSION_STATE_ACTIVE and v.ap.current_seq == 1
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert v.ap.reached == [1, 2, 3, 1, 2, 3]
