"""MissionItem / Mission: constructors, validation, MAVLink wire form through real pymavlink."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import MissionError
from gcs.mission.items import (
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    mission_from_wire,
    spray_items,
)


def _mav() -> mavlink2.MAVLink:
    return mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)


def _through_wire(item: MissionItem, *, seq: int = 3) -> mavlink2.MAVLink_message:
    """Encode, pack to bytes and parse back with an independent MAVLink instance."""
    sender = _mav()
    data = item.to_mavlink(sender, seq=seq, target_system=1, target_component=1).pack(sender)
    receiver = mavlink2.MAVLink(None)
    messages = receiver.parse_buffer(data)
    assert messages is not None and len(messages) == 1
    return messages[0]


# -- strategies -------------------------------------------------------------------------------
param = st.one_of(
    st.just(math.nan),
    st.floats(-1e6, 1e6, allow_nan=False, width=32),
    st.integers(-1000, 3000).map(float),
)
items = st.builds(
    MissionItem,
    command=st.sampled_from([int(c) for c in MavCmd] + [31000]),
    frame=st.sampled_from([0, 2, 3, 10]),
    param1=param,
    param2=param,
    param3=param,
    param4=param,
    lat_deg=st.one_of(st.just(math.nan), st.floats(-90, 90)),
    lon_deg=st.one_of(st.just(math.nan), st.floats(-180, 180)),
    alt_m=st.one_of(st.just(math.nan), st.floats(-500, 9000, width=32)),
    autocontinue=st.booleans(),
)


# -- constructors -----------------------------------------------------------------------------
def test_waypoint_fields() -> None:
    wp = MissionItem.waypoint(44.6, 7.9, 12.5, hold_s=3.0, acceptance_m=0.7)
    assert (wp.command, wp.frame) == (16, 3)
    assert (wp.param1, wp.param2) == (3.0, 0.7)
    assert math.isnan(wp.param4)  # yaw unchanged, as QGC writes it
    assert (wp.lat_deg, wp.lon_deg, wp.alt_m) == (44.6, 7.9, 12.5)
    assert wp.has_position
    amsl = MissionItem.waypoint(1.0, 2.0, 300.0, frame=MavFrame.GLOBAL)
    assert amsl.frame == 0 and type(amsl.frame) is int


def test_named_constructors_commands() -> None:
    assert MissionItem.takeoff(10.0).command == MavCmd.NAV_TAKEOFF
    assert not MissionItem.takeoff(10.0).has_position
    loiter = MissionItem.loiter_time(30.0, 1.0, 2.0, 5.0)
    assert (loiter.command, loiter.param1) == (19, 30.0)
    rtl = MissionItem.return_to_launch()
    assert (rtl.command, rtl.frame, rtl.has_position) == (20, 2, False)
    assert MissionItem.land(1.0, 2.0).command == 21
    speed = MissionItem.change_speed(4.5)
    assert (speed.command, speed.param1, speed.param2, speed.param3) == (178, 1.0, 4.5, -1.0)
    assert MissionItem.sprayer(True).param1 == 1.0
    assert MissionItem.sprayer(False).param1 == 0.0
    servo = MissionItem.set_servo(9, 1900)
    assert (servo.command, servo.param1, servo.param2) == (183, 9.0, 1900.0)
    relay = MissionItem.set_relay(2, True)
    assert (relay.command, relay.param1, relay.param2) == (181, 2.0, 1.0)


@pytest.mark.parametrize(
    ("action", "command", "on_values", "off_values"),
    [
        ("sprayer", 216, (1.0, 0.0), (0.0, 0.0)),
        ("servo", 183, (10.0, 2000.0), (10.0, 1000.0)),
        ("relay", 181, (3.0, 1.0), (3.0, 0.0)),
    ],
)
def test_spray_items(action, command, on_values, off_values) -> None:
    kw = {"servo": 10, "pwm_on": 2000, "pwm_off": 1000, "relay": 3}
    (on,) = spray_items(action, True, **kw)
    (off,) = spray_items(action, False, **kw)
    assert on.command == off.command == command
    assert on.frame == MavFrame.MISSION
    assert (on.param1, on.param2) == on_values
    assert (off.param1, off.param2) == off_values


def test_spray_items_unknown_action() -> None:
    with pytest.raises(MissionError, match="unknown spray action"):
        spray_items("pump", True)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kwargs",
    [
        {"command": 16, "lat_deg": 91.0, "lon_deg": 0.0},
        {"command": 16, "lat_deg": 0.0, "lon_deg": -181.0},
        {"command": 16, "param1": math.inf},
        {"command": -1},
        {"command": 70000},
        {"command": True},
        {"command": 16.0},
        {"command": 16, "frame": 300},
        {"command": 16, "param2": "fast"},
    ],
)
def test_invalid_items_refused(kwargs) -> None:
    with pytest.raises(MissionError):
        MissionItem(**kwargs)


def test_bad_constructor_values() -> None:
    with pytest.raises(MissionError):
        MissionItem.waypoint(1.0, 2.0, 3.0, hold_s=-1.0)
    with pytest.raises(MissionError):
        MissionItem.change_speed(0.0)
    with pytest.raises(MissionError):
        MissionItem.set_servo(0, 1500)
    with pytest.raises(MissionError):
        MissionItem.set_servo(9, 3000)


def test_items_are_frozen() -> None:
    wp = MissionItem.waypoint(1.0, 2.0, 3.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        wp.alt_m = 4.0  # type: ignore[misc]


# -- wire form --------------------------------------------------------------------------------
def test_to_mavlink_fields() -> None:
    wp = MissionItem.waypoint(47.3977419, 8.5455938, 20.25, hold_s=2.0)
    msg = _through_wire(wp, seq=7)
    assert msg.get_type() == "MISSION_ITEM_INT"
    assert (msg.seq, msg.target_system, msg.target_component) == (7, 1, 1)
    assert (msg.command, msg.frame, msg.autocontinue, msg.current) == (16, 3, 1, 0)
    assert (msg.x, msg.y) == (473977419, 85455938)
    assert msg.z == pytest.approx(20.25)
    assert msg.param1 == 2.0
    assert math.isnan(msg.param4)  # NaN kept on the wire


def test_no_position_goes_as_zero() -> None:
    msg = _through_wire(MissionItem.change_speed(5.0))
    assert (msg.x, msg.y) == (0, 0)
    assert math.isnan(msg.z)


def test_from_legacy_mission_item() -> None:
    mav = _mav()
    msg = mav.mission_item_encode(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 40.5, -105.25, 1543.0)
    item = MissionItem.from_mavlink(msg)
    assert (item.lat_deg, item.lon_deg, item.alt_m, item.frame) == (40.5, -105.25, 1543.0, 0)


def test_from_mavlink_rejects_other_messages() -> None:
    with pytest.raises(MissionError):
        MissionItem.from_mavlink(_mav().mission_count_encode(1, 1, 3))


@settings(max_examples=200, deadline=None)
@given(items)
def test_wire_round_trip_matches(item: MissionItem) -> None:
    back = MissionItem.from_mavlink(_through_wire(item))
    assert back.matches(item)
    assert item.matches(back)
    assert (back.command, back.frame, back.autocontinue) == (
        item.command,
        item.frame,
        item.autocontinue,
    )


def test_matches_sees_differences() -> None:
    wp = MissionItem.waypoint(47.0, 8.0, 20.0)
    assert wp.matches(MissionItem.waypoint(47.0 + 1e-9, 8.0, 20.0))  # below 1e-7 deg
    assert not wp.matches(MissionItem.waypoint(47.0 + 2e-7, 8.0, 20.0))
    assert not wp.matches(MissionItem.waypoint(47.0, 8.0, 20.1))
    assert not wp.matches(MissionItem.waypoint(47.0, 8.0, 20.0, hold_s=1.0))
    assert not wp.matches(MissionItem.waypoint(47.0, 8.0, 20.0, frame=MavFrame.GLOBAL))
    assert not wp.matches(dataclasses.replace(wp, autocontinue=False))
    assert not wp.matches(dataclasses.replace(wp, param4=0.0))  # NaN != 0
    assert dataclasses.replace(wp, param3=0.1).matches(
        dataclasses.replace(wp, param3=float(np.float32(0.1)))
    )


# -- Mission ----------------------------------------------------------------------------------
def _mission(firmware: str = "ardupilot") -> Mission:
    return Mission(
        items=(MissionItem.takeoff(10.0), MissionItem.waypoint(44.6, 7.9, 10.0)),
        home_lat_deg=44.5999,
        home_lon_deg=7.8999,
        home_alt_m=301.5,
        firmware=firmware,
    )


def test_wire_items_home_for_ardupilot_only() -> None:
    ardu = _mission("ardupilot").wire_items()
    assert len(ardu) == 3
    assert (ardu[0].command, ardu[0].frame, ardu[0].alt_m) == (16, 0, 301.5)
    assert len(_mission("px4").wire_items()) == 2


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_mission_from_wire_inverts_wire_items(firmware: str) -> None:
    mission = _mission(firmware)
    back = mission_from_wire(
        mission.wire_items(),
        firmware=firmware,
        home=None
        if firmware == "ardupilot"
        else (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m),
    )
    assert back.matches(mission)
    assert (back.home_lat_deg, back.home_alt_m) == (mission.home_lat_deg, mission.home_alt_m)


def test_mission_validation() -> None:
    with pytest.raises(MissionError, match="firmware"):
        Mission(items=(), home_lat_deg=0.0, home_lon_deg=0.0, home_alt_m=0.0, firmware="inav")
    with pytest.raises(MissionError, match="home"):
        Mission(items=(), home_lat_deg=math.nan, home_lon_deg=0.0, home_alt_m=0.0)
    with pytest.raises(MissionError):
        Mission(items=("wp",), home_lat_deg=0.0, home_lon_deg=0.0, home_alt_m=0.0)  # type: ignore[arg-type]
    with pytest.raises(MissionError):
        mission_from_wire([], firmware="px4")
    with pytest.raises(MissionError):
        mission_from_wire([MissionItem.return_to_launch()], firmware="ardupilot")


def test_mission_items_become_tuple() -> None:
    m = Mission(
        items=[MissionItem.return_to_launch()], home_lat_deg=1, home_lon_deg=2, home_alt_m=3
    )  # type: ignore[arg-type]
    assert isinstance(m.items, tuple)
    assert isinstance(m.home_lat_deg, float)
