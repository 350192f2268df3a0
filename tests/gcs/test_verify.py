"""Verification by meaning: items built as ArduPilot / PX4 echo them pass, real corruption fails.

The echoes are written by hand from the firmware source (AP_Mission.cpp mission_cmd_to_mavlink_int
and PX4's format_mavlink_mission_item), not produced by gcs.mavlink.verify, so the tables are tested
against an independent reading of what the vehicle stores.
"""

from __future__ import annotations

import math

import pytest

from gcs.errors import VerifyError
from gcs.mavlink.verify import (
    command_name,
    count_matching,
    item_differences,
    storage_notes,
    verify_lists,
    verify_mission,
)
from gcs.mission.items import Mission, MissionItem

WP = MissionItem.waypoint(45.1234567, 7.6543210, 12.345, hold_s=5.5, acceptance_m=2.0, yaw_deg=90.0)


def echo(
    command: int,
    frame: int,
    p: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0),
    x: int = 0,
    y: int = 0,
    z: float = 0.0,
) -> MissionItem:
    """An item as the vehicle sends it back (MISSION_ITEM_INT fields)."""
    return MissionItem(
        command=command, frame=frame, param1=p[0], param2=p[1], param3=p[2], param4=p[3],
        lat_deg=x * 1e-7, lon_deg=y * 1e-7, alt_m=z,
    )  # fmt: skip


def differs(sent: MissionItem, back: MissionItem, firmware: str = "ardupilot") -> list[str]:
    return [str(d) for d in item_differences(sent, back, firmware=firmware, seq=1)]


# -- ArduPilot ----------------------------------------------------------------------------------


def test_ardupilot_waypoint_echo_passes() -> None:
    # hold kept as a uint16 of seconds (5.5 -> 5), acceptance/pass/yaw not kept (0),
    # altitude as int32 cm (12.345 m -> 1234 cm -> 12.34 m), frame 3 kept
    back = echo(16, 3, (5.0, 0.0, 0.0, 0.0), 451234567, 76543210, 12.34)
    assert differs(WP, back) == []


def test_ardupilot_rounded_altitude_and_int_frames_pass() -> None:
    sent = MissionItem.waypoint(45.0, 7.6, 10.37, frame=6)  # GLOBAL_RELATIVE_ALT_INT
    assert differs(sent, echo(16, 3, x=450000000, y=76000000, z=10.37)) == []
    terrain = MissionItem.waypoint(45.0, 7.6, 8.0, frame=11)  # TERRAIN_ALT_INT comes back 10
    assert differs(terrain, echo(16, 10, x=450000000, y=76000000, z=8.0)) == []
    amsl = MissionItem.waypoint(45.0, 7.6, 312.5, frame=5)  # GLOBAL_INT comes back 0
    assert differs(amsl, echo(16, 0, x=450000000, y=76000000, z=312.5)) == []


def test_ardupilot_do_items_come_back_in_frame_0_at_0_0_0() -> None:
    for sent, back in (
        (MissionItem.sprayer(True), echo(216, 0, (1.0, 0.0, 0.0, 0.0))),
        (MissionItem.set_servo(9, 1900), echo(183, 0, (9.0, 1900.0, 0.0, 0.0))),
        (MissionItem.set_relay(0, True), echo(181, 0, (0.0, 1.0, 0.0, 0.0))),
        (MissionItem.change_speed(7.5), echo(178, 0, (1.0, 7.5, -1.0, 0.0))),
        (MissionItem.return_to_launch(), echo(20, 0)),
    ):
        assert differs(sent, back) == [], (sent, back)


def test_ardupilot_takeoff_and_land() -> None:
    takeoff = MissionItem.takeoff(10.0)  # no position: NaN sent as 0, 0
    assert differs(takeoff, echo(22, 3, z=10.0)) == []
    land = MissionItem.land(45.0, 7.6, 0.0)  # param4 yaw NaN: only a direction flag, +1
    assert differs(land, echo(21, 3, (0.0, 0.0, 0.0, 1.0), 450000000, 76000000, 0.0)) == []
    assert differs(land, echo(21, 3, (0.0, 0.0, 0.0, -1.0), 450000000, 76000000, 0.0)) == [
        "item 1 (NAV_LAND) param4 yaw: sent NaN, vehicle has -1.0"
    ]


@pytest.mark.parametrize(
    ("back", "message"),
    [
        (echo(16, 3, (0.0, 0.0, 0.0, 0.0), 451234567, 76543210, 12.34),
         "item 1 (NAV_WAYPOINT) param1 hold: sent 5.5, vehicle has 0.0"),
        (echo(16, 3, (5.0, 0.0, 0.0, 0.0), 451234568, 76543210, 12.34),
         "item 1 (NAV_WAYPOINT) latitude: sent 45.1234567, vehicle has 45.1234568"),
        (echo(16, 3, (5.0, 0.0, 0.0, 0.0), 451234567, 76543209, 12.34),
         "item 1 (NAV_WAYPOINT) longitude: sent 7.6543210, vehicle has 7.6543209"),
        (echo(16, 3, (5.0, 0.0, 0.0, 0.0), 451234567, 76543210, 12.32),
         "item 1 (NAV_WAYPOINT) altitude: sent 12.345 m, vehicle has 12.32 m"),
        (echo(16, 0, (5.0, 0.0, 0.0, 0.0), 451234567, 76543210, 12.34),
         "item 1 (NAV_WAYPOINT) frame: sent 3, vehicle has 0"),
        (echo(19, 3, (5.0, 0.0, 0.0, 0.0), 451234567, 76543210, 12.34),
         "item 1 (NAV_WAYPOINT) command: sent NAV_WAYPOINT, vehicle has NAV_LOITER_TIME"),
    ],
)  # fmt: skip
def test_ardupilot_real_corruption_is_caught(back: MissionItem, message: str) -> None:
    assert differs(WP, back) == [message]


def test_do_item_corruption_is_caught() -> None:
    assert differs(MissionItem.sprayer(True), echo(216, 0, (0.0, 0.0, 0.0, 0.0))) == [
        "item 1 (DO_SPRAYER) param1 enable: sent 1.0, vehicle has 0.0"
    ]
    assert differs(MissionItem.set_servo(9, 1900), echo(183, 0, (9.0, 1100.0, 0.0, 0.0))) == [
        "item 1 (DO_SET_SERVO) param2 pwm: sent 1900.0, vehicle has 1100.0"
    ]
    assert differs(MissionItem.change_speed(7.5), echo(178, 0, (1.0, 5.0, -1.0, 0.0))) == [
        "item 1 (DO_CHANGE_SPEED) param2 speed: sent 7.5, vehicle has 5.0"
    ]


def test_unknown_commands_compare_every_param() -> None:
    sent = MissionItem(command=30999, frame=2, param1=1.0, param2=2.0, param3=3.0, param4=4.0)
    assert differs(sent, echo(30999, 2, (1.0, 2.0, 3.0, 4.0))) == []
    assert differs(sent, echo(30999, 2, (1.0, 2.0, 0.0, 4.0))) == [
        "item 1 (MAV_CMD 30999) param3: sent 3.0, vehicle has 0.0"
    ]
    assert command_name(16) == "NAV_WAYPOINT"


def mission(*items: MissionItem) -> Mission:
    return Mission(items=items, home_lat_deg=45.0, home_lon_deg=7.6, home_alt_m=250.0)


def test_verify_mission_ignores_home_and_numbers_items_by_wire_seq() -> None:
    items = [MissionItem.takeoff(10.0)] + [
        MissionItem.waypoint(45.0 + i * 1e-5, 7.6, 10.0, hold_s=5.0) for i in range(6)
    ]
    sent = mission(*items)
    good = [echo(22, 3, z=10.0)] + [
        echo(16, 3, (5.0, 0.0, 0.0, 0.0), round((45.0 + i * 1e-5) * 1e7), 76000000, 10.0)
        for i in range(6)
    ]
    back = Mission(items=tuple(good), home_lat_deg=45.1, home_lon_deg=7.7, home_alt_m=0.0)
    verify_mission(sent, back, firmware="ardupilot")  # another home: not compared
    bad = list(good)
    bad[6] = echo(16, 3, (0.0, 0.0, 0.0, 0.0), round((45.0 + 5e-5) * 1e7), 76000000, 10.0)
    with pytest.raises(VerifyError) as info:
        verify_mission(sent, mission(*bad), firmware="ardupilot")
    # ArduPilot numbers the first mission item 1 (home is 0): the 7th item is item 7
    assert "item 7 (NAV_WAYPOINT) param1 hold: sent 5.0, vehicle has 0.0" in str(info.value)
    assert count_matching(items, bad, firmware="ardupilot", first_seq=1) == 6
    with pytest.raises(VerifyError, match="holds 6 mission items after the upload, 7 were sent"):
        verify_lists(items, good[:6], firmware="ardupilot")


def test_fence_and_rally_forms() -> None:
    vertex = MissionItem(command=5001, frame=3, param1=4.0, lat_deg=45.0, lon_deg=7.6, alt_m=0.0)
    # ArduPilot's polyfence keeps no altitude and sends the item back in frame 0
    assert not item_differences(
        vertex, echo(5001, 0, (4.0, 0, 0, 0), 450000000, 76000000, 0.0),
        firmware="ardupilot", seq=0, mission_type=1,
    )  # fmt: skip
    assert item_differences(
        vertex, echo(5001, 0, (3.0, 0, 0, 0), 450000000, 76000000, 0.0),
        firmware="ardupilot", seq=0, mission_type=1,
    )  # fmt: skip
    rally = MissionItem(command=5100, frame=3, lat_deg=45.0, lon_deg=7.6, alt_m=30.7)
    # the rally altitude is an int16 of metres
    assert not item_differences(
        rally, echo(5100, 3, x=450000000, y=76000000, z=30.0),
        firmware="ardupilot", seq=0, mission_type=2,
    )  # fmt: skip


# -- PX4 ----------------------------------------------------------------------------------------


def test_px4_waypoint_echo_passes_and_corruption_fails() -> None:
    sent = MissionItem.waypoint(45.1234567, 7.654321, 12.345, hold_s=5.5, acceptance_m=2.0,
                                pass_radius_m=3.0, yaw_deg=-90.0)  # fmt: skip
    # time_inside and acceptance_radius kept, pass radius dropped, yaw wrapped to [0, 360),
    # altitude a float32, frame echoed as GLOBAL_RELATIVE_ALT_INT (6)
    back = echo(16, 6, (5.5, 2.0, 0.0, 270.0), 451234567, 76543210, 12.345)
    assert differs(sent, back, "px4") == []
    wrong_acceptance = echo(16, 6, (5.5, 0.5, 0.0, 270.0), 451234567, 76543210, 12.345)
    assert differs(sent, wrong_acceptance, "px4") == [
        "item 1 (NAV_WAYPOINT) param2 acceptance: sent 2.0, vehicle has 0.5"
    ]
    wrong_alt = echo(16, 6, (5.5, 2.0, 0.0, 270.0), 451234567, 76543210, 12.35)  # float32 kept
    assert differs(sent, wrong_alt, "px4") == [
        "item 1 (NAV_WAYPOINT) altitude: sent 12.345 m, vehicle has 12.35 m"
    ]


def test_px4_keeps_every_param_of_do_items() -> None:
    sent = MissionItem.change_speed(7.5)
    assert differs(sent, echo(178, 2, (1.0, 7.5, -1.0, 0.0)), "px4") == []
    assert differs(sent, echo(178, 2, (1.0, 7.5, 0.0, 0.0)), "px4") == [
        "item 1 (DO_CHANGE_SPEED) param3 throttle: sent -1.0, vehicle has 0.0"
    ]
    takeoff = MissionItem.takeoff(10.0)  # PX4 keeps only the yaw (NaN stays NaN)
    assert differs(takeoff, echo(22, 6, (0.0, 0.0, 0.0, math.nan), 0, 0, 10.0), "px4") == []


def test_storage_notes_name_what_the_firmware_rounds() -> None:
    items = [
        MissionItem.waypoint(45.0, 7.6, 10.0, hold_s=3.7),
        MissionItem.waypoint(45.0, 7.6, 10.0, hold_s=2.5),
        MissionItem.waypoint(45.0, 7.6, 10.0, hold_s=4.0, yaw_deg=33.3),
        MissionItem.change_speed(4.5),
    ]
    note, ignored = storage_notes(items, firmware="ardupilot")
    assert note.startswith("ardupilot keeps NAV_WAYPOINT hold as a whole number: 2 item(s)")
    assert "1.2 less in all" in note
    assert ignored.startswith("ardupilot does not keep NAV_WAYPOINT yaw (1 item(s) set it)")
    assert storage_notes(items, firmware="px4") == ()  # PX4 keeps time_inside as a float
