"""The SITL autopilot logic without sockets: commands, modes, mission execution, telemetry."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, enu_to_geodetic
from sim.sitl.autopilot import Autopilot, AutopilotConfig, Mode
from sim.sitl.model import FlightModel, KinematicModel

R = mavlink
GCS = mavlink.MAVLink(None, 255, 190)
HOME = GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=200.0)


def wire(msg: object) -> object:
    return mavlink.MAVLink(None).parse_char(bytearray(msg.pack(GCS)))  # type: ignore[attr-defined]


class Harness:
    def __init__(self, ground: object = None) -> None:
        model = KinematicModel(ground_m=ground)
        # these tests arm in AUTO: a vehicle with AUTO_OPTIONS bit 0 (AllowArming) set
        config = AutopilotConfig(auto_options=1)
        self.ap = Autopilot(model, HOME, ground_m=ground, config=config)  # type: ignore[arg-type]
        self.out: list[object] = []
        self.wall_s = 0.0

    def send(self, msg: object) -> list[object]:
        replies = self.ap.handle(wire(msg), self.wall_s)
        self.out += replies
        return replies

    def command(self, cmd: int, *params: float) -> int:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        replies = self.send(GCS.command_long_encode(1, 1, cmd, 0, *p))
        acks = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert len(acks) == 1 and acks[0].command == cmd
        return int(acks[0].result)

    def fly(self, seconds: float, until: object = None) -> None:
        for _ in range(round(seconds / 0.02)):
            self.out += self.ap.step(0.02, self.wall_s)
            if until is not None and until(self.ap):  # type: ignore[operator]
                return

    def upload(self, items: list[tuple[int, int, float, float, float, float, float]]) -> None:
        """items: (command, frame, p1, p2, east_m, north_m, alt) with home prepended."""
        rows = [(16, 0, 0.0, 0.0, 0.0, 0.0, HOME.alt_m), *items]
        self.send(GCS.mission_count_encode(1, 1, len(rows), 0))
        for seq, (cmd, frame, p1, p2, e, n, alt) in enumerate(rows):
            if math.isnan(e):
                x = y = 0
            else:
                lat, lon, _ = enu_to_geodetic(HOME, np.array([e, n, 0.0]))
                x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
            self.send(  # param4 0, not NaN: ArduPilot refuses NaN there on DO items
                GCS.mission_item_int_encode(
                    1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, 0.0, x, y, alt, 0
                )
            )
        acks = [m for m in self.out if m.get_type() == "MISSION_ACK"]
        assert acks and acks[-1].type == 0

    def of_type(self, kind: str) -> list[object]:
        return [m for m in self.out if m.get_type() == kind]


NAN = math.nan


def spray_mission() -> list[tuple[int, int, float, float, float, float, float]]:
    return [
        (22, 3, 0.0, 0.0, NAN, NAN, 10.0),
        (178, 2, 1.0, 8.0, NAN, NAN, NAN),
        (16, 3, 0.0, 0.0, 30.0, 0.0, 10.0),
        (216, 2, 1.0, 0.0, NAN, NAN, NAN),
        (16, 3, 4.0, 2.0, 30.0, 20.0, 8.0),
        (216, 2, 0.0, 0.0, NAN, NAN, NAN),
        (19, 3, 3.0, 0.0, 0.0, 20.0, 10.0),
        (20, 2, 0.0, 0.0, NAN, NAN, NAN),
    ]


def test_kinematic_model_is_a_flight_model() -> None:
    assert isinstance(KinematicModel(), FlightModel)


def test_prearm_checks_refuse_arming() -> None:
    h = Harness()
    h.ap.mode = Mode.RTL
    assert h.command(400, 1.0) == R.MAV_RESULT_FAILED  # RTL does not allow arming
    assert any("PreArm" in m.text for m in h.of_type("STATUSTEXT"))
    assert h.command(400, 1.0, 2989.0) == R.MAV_RESULT_FAILED  # not even forced
    h.ap.mode = Mode.AUTO
    assert h.command(400, 1.0) == R.MAV_RESULT_FAILED  # AUTO without a mission
    h.ap.model.energy_used_wh = 0.9 * h.ap.model.capacity_wh  # type: ignore[attr-defined]
    h.ap.mode = Mode.GUIDED
    assert h.command(400, 1.0) == R.MAV_RESULT_FAILED  # low battery
    assert not h.ap.model.armed
    assert h.command(400, 1.0, 2989.0) == R.MAV_RESULT_ACCEPTED  # forced (magic_force_arm_value)
    assert h.ap.model.armed


def test_guided_takeoff_land_and_disarm_rules() -> None:
    h = Harness()
    assert h.command(22, 0, 0, 0, 0, 0, 0, 10.0) == R.MAV_RESULT_FAILED  # not armed
    assert h.command(176, 1.0, 4.0) == R.MAV_RESULT_ACCEPTED
    assert h.command(176, 1.0, 12.0) == R.MAV_RESULT_FAILED  # no such mode here
    assert h.command(176, 0.0, 4.0) == R.MAV_RESULT_DENIED  # base mode without custom flag
    assert h.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    assert h.command(22, 0, 0, 0, 0, 0, 0, 10.0) == R.MAV_RESULT_ACCEPTED
    h.fly(15.0)
    assert h.ap.model.pos_enu[2] == pytest.approx(10.0, abs=0.3)
    assert h.command(400, 0.0) == R.MAV_RESULT_FAILED  # flying
    assert h.command(21) == R.MAV_RESULT_ACCEPTED
    assert h.ap.mode == Mode.LAND
    h.fly(40.0, until=lambda ap: not ap.model.armed)
    assert not h.ap.model.armed and h.ap.model.landed


def test_auto_mission_executes_items_sprays_and_returns() -> None:
    h = Harness()
    h.upload(spray_mission())
    assert h.command(176, 1.0, 3.0) == R.MAV_RESULT_ACCEPTED
    tank0 = h.ap.model.tank_l
    assert h.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    speeds: dict[bool, float] = {False: 0.0, True: 0.0}  # in the RTL item or not: top speed

    def watch(ap: Autopilot) -> bool:
        rtl = ap.current_seq == 8
        speeds[rtl] = max(speeds[rtl], float(np.hypot(*ap.model.vel_enu[:2])))
        return not ap.model.armed

    h.fly(300.0, until=watch)
    assert not h.ap.model.armed
    assert h.ap.reached == list(range(1, 9))
    assert [m.seq for m in h.of_type("MISSION_ITEM_REACHED")] == list(range(1, 9))
    assert h.ap.mission_state == R.MISSION_STATE_COMPLETE
    assert speeds[False] == pytest.approx(8.0, abs=0.05)  # DO_CHANGE_SPEED
    assert speeds[True] == pytest.approx(5.0, abs=0.05)  # RTL flies at WPNAV_SPEED
    assert h.ap.model.tank_l < tank0  # the tank drained while spraying
    assert not h.ap.model.spraying
    assert np.hypot(*h.ap.model.pos_enu[:2]) < 1.5  # landed at home
    texts = [m.text for m in h.of_type("STATUSTEXT")]
    assert "Sprayer on" in texts and "Sprayer off" in texts and "Mission complete" in texts


def test_hold_time_is_respected() -> None:
    h = Harness()
    h.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (16, 3, 6.0, 0.0, 10.0, 0.0, 5.0)])
    h.command(176, 1.0, 3.0)
    h.command(400, 1.0)
    reached: dict[int, float] = {}

    def watch(ap: Autopilot) -> bool:
        for seq in ap.reached:
            reached.setdefault(seq, ap.t_s)
        return 2 in reached

    h.fly(60.0, until=watch)
    arrive = None
    h2 = Harness()
    h2.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (16, 3, 0.0, 0.0, 10.0, 0.0, 5.0)])
    h2.command(176, 1.0, 3.0)
    h2.command(400, 1.0)
    h2.fly(60.0, until=lambda ap: 2 in ap.reached)
    arrive = h2.ap.t_s
    assert reached[2] - arrive == pytest.approx(6.0, abs=0.1)


def test_set_mission_current_and_mission_start() -> None:
    h = Harness()
    h.upload(spray_mission())
    assert h.command(224, 99.0) == R.MAV_RESULT_DENIED
    assert h.command(224, 6.0) == R.MAV_RESULT_ACCEPTED
    assert h.ap.current_seq == 6
    h.ap.mode = Mode.GUIDED
    h.command(400, 1.0)
    assert h.command(300, 1.0, 0.0) == R.MAV_RESULT_DENIED  # first item not supported
    # on the ground AUTO resumes at the current item, and item 6 is not a takeoff
    assert h.command(300) == R.MAV_RESULT_FAILED
    assert any("Missing Takeoff" in m.text for m in h.of_type("STATUSTEXT"))
    assert h.command(224, 1.0) == R.MAV_RESULT_ACCEPTED
    assert h.command(300) == R.MAV_RESULT_ACCEPTED
    assert h.ap.mode == Mode.AUTO and h.ap.current_seq == 1


def test_rtl_command_returns_home_and_disarms() -> None:
    h = Harness()
    h.upload(spray_mission())
    h.command(176, 1.0, 3.0)
    h.command(400, 1.0)
    h.fly(40.0, until=lambda ap: 3 in ap.reached)
    assert h.command(20) == R.MAV_RESULT_ACCEPTED
    h.fly(200.0, until=lambda ap: not ap.model.armed)
    assert not h.ap.model.armed
    assert np.hypot(*h.ap.model.pos_enu[:2]) < 1.5


def test_terrain_frame_follows_the_ground() -> None:
    def slope(x: float, y: float) -> float:
        return 0.2 * x

    h = Harness(ground=slope)
    h.upload([(22, 3, 0, 0, NAN, NAN, 5.0), (16, 10, 0.0, 0.0, 50.0, 0.0, 5.0)])
    target = h.ap.item_enu(h.ap.server.lists[0][2])
    assert target is not None and target[2] == pytest.approx(15.0, abs=0.05)
    amsl = h.ap.server.lists[0][0]
    assert h.ap.item_enu(amsl)[2] == pytest.approx(0.0, abs=1e-6)  # type: ignore[index]


def test_message_intervals_and_consistent_timestamps() -> None:
    h = Harness()
    assert h.command(511, 33.0, 500000.0) == R.MAV_RESULT_ACCEPTED  # GLOBAL_POSITION_INT 2 Hz
    assert h.command(511, 30.0, -1.0) == R.MAV_RESULT_ACCEPTED  # ATTITUDE off
    assert h.command(511, 9999.0, 1000.0) == R.MAV_RESULT_UNSUPPORTED
    h.out.clear()
    h.fly(10.0)
    gpi = h.of_type("GLOBAL_POSITION_INT")
    assert 19 <= len(gpi) <= 21
    assert h.of_type("ATTITUDE") == []
    times = [m.time_boot_ms for m in gpi]
    assert times == sorted(times)
    assert np.allclose(np.diff(times[1:]), 500, atol=21)  # sim-time stamps, 2 Hz
    assert len(h.of_type("HEARTBEAT")) in (10, 11)
    hb = h.of_type("HEARTBEAT")[0]
    assert (hb.type, hb.autopilot, hb.custom_mode) == (2, 3, 0)
    assert h.command(512, 148.0) == R.MAV_RESULT_ACCEPTED
    h.fly(0.02)
    assert h.of_type("AUTOPILOT_VERSION")


def test_every_telemetry_message_is_sent() -> None:
    h = Harness()
    h.fly(3.0)
    kinds = {m.get_type() for m in h.out}
    expected = {
        "HEARTBEAT", "SYS_STATUS", "BATTERY_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT",
        "LOCAL_POSITION_NED", "ATTITUDE", "VFR_HUD", "HOME_POSITION", "EXTENDED_SYS_STATE",
        "MISSION_CURRENT",
    }  # fmt: skip
    assert expected <= kinds
    home = h.of_type("HOME_POSITION")[0]
    assert (home.latitude, home.longitude, home.altitude) == (450000000, 76000000, 200000)


@pytest.mark.parametrize(
    "msg",
    [
        GCS.command_long_encode(1, 1, 400, 0, math.nan, 0, 0, 0, 0, 0, 0),
        GCS.command_long_encode(1, 1, 178, 0, 1, math.inf, 0, 0, 0, 0, 0),
        GCS.command_long_encode(1, 1, 176, 0, 1, 1e30, 0, 0, 0, 0, 0),
        GCS.command_long_encode(1, 1, 224, 0, -5e9, 0, 0, 0, 0, 0, 0),
        GCS.command_long_encode(1, 1, 511, 0, math.nan, math.nan, 0, 0, 0, 0, 0),
        GCS.command_long_encode(1, 1, 65000, 0, 0, 0, 0, 0, 0, 0, 0),
        GCS.command_int_encode(1, 1, 0, 22, 0, 0, 0, 0, 0, 0, 2**31 - 1, -(2**31), math.nan),
        GCS.set_mode_encode(1, 1, 123456),
        GCS.mission_set_current_encode(1, 1, 65535),
        GCS.mission_count_encode(1, 1, 65535, 0),
        GCS.mission_request_int_encode(1, 1, 65535, 0),
        GCS.mission_item_int_encode(1, 1, 0, 255, 65535, 9, 9, 0, 0, 0, 0, 0, 0, math.nan, 0),
        GCS.param_request_list_encode(1, 1),
        GCS.set_position_target_local_ned_encode(0, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0),
    ],
)
def test_out_of_range_and_unexpected_messages_are_survived(msg: object) -> None:
    h = Harness()
    replies = h.send(msg)
    if msg.get_type() in ("COMMAND_LONG", "COMMAND_INT"):  # type: ignore[attr-defined]
        (ack,) = [m for m in replies if m.get_type() == "COMMAND_ACK"]
        assert ack.result != R.MAV_RESULT_ACCEPTED  # answered, and refused
    h.fly(1.0)
    assert not h.ap.model.armed or h.ap.model.landed
    assert h.of_type("HEARTBEAT")  # still alive and talking


@pytest.mark.parametrize(
    ("on", "off"),
    [
        ((183, 2, 9.0, 1900.0), (183, 2, 9.0, 1100.0)),  # DO_SET_SERVO on the spray output
        ((181, 2, 0.0, 1.0), (181, 2, 0.0, 0.0)),  # DO_SET_RELAY on the pump relay
    ],
)
def test_servo_and_relay_switch_the_pump(on: tuple[int, ...], off: tuple[int, ...]) -> None:
    h = Harness()
    h.upload([
        (22, 3, 0, 0, NAN, NAN, 5.0),
        (on[0], on[1], on[2], on[3], NAN, NAN, NAN),
        (16, 3, 5.0, 0.0, 10.0, 0.0, 5.0),
        (off[0], off[1], off[2], off[3], NAN, NAN, NAN),
        (21, 3, 0.0, 0.0, NAN, NAN, 0.0),
    ])  # fmt: skip
    h.command(176, 1.0, 3.0)
    h.command(400, 1.0)
    tank0 = h.ap.model.tank_l
    sprayed: list[bool] = []
    h.fly(120.0, until=lambda ap: sprayed.append(ap.model.spraying) or not ap.model.armed)
    assert any(sprayed) and not sprayed[-1]
    assert tank0 - h.ap.model.tank_l == pytest.approx(
        h.ap.config.spray_rate_l_s * 0.02 * sum(sprayed), rel=0.1
    )
    # ArduCopter's verify_land disarms at touchdown and never completes the last NAV_LAND
    assert h.ap.reached == [1, 2, 3, 4] and not h.ap.model.armed
