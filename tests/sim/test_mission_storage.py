"""Per-firmware storage of one mission item: C conversions, AP_Mission's table, PX4's fields."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.sitl.mission_storage import FENCE, MISSION, RALLY, ItemRejected, WireItem, i16, u8, u16
from sim.sitl.mission_storage_ardupilot import (
    ARDUPILOT_COMMANDS,
    ardupilot_fence_valid,
    ardupilot_home,
    ardupilot_store,
    ardupilot_to_int,
)
from sim.sitl.mission_storage_px4 import px4_echo, px4_store


def wire_item(command: int = 16, frame: int = 3, p: tuple[float, ...] = (0, 0, 0, 0),
              x: float = 450_000_000, y: float = 76_000_000, z: float = 10.0,
              is_int: bool = True, seq: int = 1) -> WireItem:  # fmt: skip
    return WireItem(seq=seq, frame=frame, command=command, current=0, autocontinue=True,
                    param1=p[0], param2=p[1], param3=p[2], param4=p[3], x=x, y=y, z=z,
                    mission_type=0, is_int=is_int)  # fmt: skip


@pytest.mark.parametrize(
    ("value", "u8_", "u16_", "i16_"),
    [(2.7, 2, 2, 2), (-3.0, 0, 0, -3), (70000.0, 112, 4464, 4464), (math.nan, 0, 0, 0),
     (1900.6, 108, 1900, 1900), (40000.0, 64, 40000, -25536)],
)  # fmt: skip
def test_c_conversions_truncate_saturate_and_wrap(
    value: float, u8_: int, u16_: int, i16_: int
) -> None:
    assert (u8(value), u16(value), i16(value)) == (u8_, u16_, i16_)


@pytest.mark.parametrize(
    ("z", "expected"),
    [(10.057, 10.05), (10.07, 10.07), (-2.4, -2.4), (0.004, 0.0), (123.456789, 123.45)],
)
def test_altitude_is_kept_in_whole_centimetres_truncated(z: float, expected: float) -> None:
    stored = ardupilot_store(wire_item(z=z), MISSION)
    cm = int(np.float32(z) * np.float32(100.0))
    assert stored.z == float(np.float32(cm) * np.float32(0.01))
    assert stored.z == pytest.approx(expected, abs=1e-5)


def test_every_table_command_is_echoed_with_four_params_and_location_rules() -> None:
    for command, (located, _) in ARDUPILOT_COMMANDS.items():
        p = (0.0, 0.0, 0.0, 0.0)
        stored = ardupilot_store(wire_item(command=command, frame=6, p=p), MISSION)
        assert stored.command == command
        if located:
            assert (stored.frame, stored.x, stored.y) == (3, 450_000_000, 76_000_000)
        else:
            assert (stored.frame, stored.x, stored.y, stored.z) == (0, 0, 0, 0.0)


def test_frames_are_normalised_and_unknown_ones_refused() -> None:
    sent = (0, 2, 3, 5, 6, 10, 11)
    frames = {f: ardupilot_store(wire_item(frame=f), MISSION).frame for f in sent}
    assert frames == {0: 0, 2: 0, 3: 3, 5: 0, 6: 3, 10: 10, 11: 10}
    with pytest.raises(ItemRejected) as info:
        ardupilot_store(wire_item(frame=1), MISSION)
    assert info.value.result == 2  # MAV_MISSION_UNSUPPORTED_FRAME
    assert ardupilot_store(wire_item(command=178, frame=1), MISSION).frame == 0  # no location


def test_legacy_float_degrees_are_multiplied_in_float32() -> None:
    converted = ardupilot_to_int(wire_item(x=45.1234567, y=-7.7654321, is_int=False))
    assert converted.x == int(np.float32(np.float32(45.1234567) * np.float32(1e7)))
    assert converted.y == int(np.float32(np.float32(-7.7654321) * np.float32(1e7)))
    assert converted.is_int


def test_home_fence_and_rally_forms() -> None:
    home = ardupilot_home(0, 45.0, 7.0, 250.004)
    assert (home.frame, home.command, home.x, home.y) == (0, 16, 450_000_000, 70_000_000)
    assert home.z == pytest.approx(250.0, abs=1e-4)
    fence = ardupilot_store(wire_item(command=5002, frame=11, p=(3.9, 1, 2, 3), z=50.0), FENCE)
    assert (fence.frame, fence.param1, fence.param2, fence.z, fence.autocontinue) == (
        0, 3.0, 0.0, 0.0, False
    )  # fmt: skip
    rally = ardupilot_store(wire_item(command=5100, frame=6, z=-12.9), RALLY)
    assert (rally.frame, rally.z) == (3, -12.0)
    with pytest.raises(ItemRejected):
        ardupilot_store(wire_item(command=5100, frame=3, z=40000.0), RALLY)


def test_fence_validity() -> None:
    def vertex(n: float, command: int = 5001) -> object:
        return ardupilot_store(wire_item(command=command, p=(n, 0, 0, 0)), FENCE)

    circle = ardupilot_store(wire_item(command=5004, p=(30.0, 0, 0, 0)), FENCE)
    assert ardupilot_fence_valid((vertex(3), vertex(3), vertex(3), circle))  # type: ignore[arg-type]
    assert not ardupilot_fence_valid((vertex(4), vertex(4), vertex(4)))  # type: ignore[arg-type]
    assert not ardupilot_fence_valid((vertex(2), vertex(2)))  # type: ignore[arg-type]
    zero = ardupilot_store(wire_item(command=5003, p=(0.0, 0, 0, 0)), FENCE)
    assert not ardupilot_fence_valid((zero,))


def test_px4_keeps_named_fields_and_rederives_frames() -> None:
    wp = px4_store(wire_item(frame=6, p=(2.5, 1.0, 9.0, 450.0), z=10.057), MISSION, int_mode=True)
    assert (wp.param1, wp.param2, wp.param3) == (2.5, 1.0, 0.0)
    assert wp.param4 == pytest.approx(90.0, abs=1e-3) and wp.z == float(np.float32(10.057))
    assert px4_echo(wp, int_mode=True).frame == 6 and px4_echo(wp, int_mode=False).frame == 3
    with pytest.raises(ItemRejected):
        px4_store(wire_item(frame=6), MISSION, int_mode=False)  # INT frames only from INT clients
    jump = px4_store(wire_item(command=177, frame=2, p=(3.7, 2.2, 5.0, 6.0), x=0, y=0, z=0.0),
                     MISSION, int_mode=True)  # fmt: skip
    assert (jump.param1, jump.param2, jump.param3, jump.param4, jump.frame) == (3, 2, 5, 6, 2)


finite = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@settings(max_examples=300, deadline=None)
@given(
    command=st.sampled_from(sorted(ARDUPILOT_COMMANDS)),
    frame=st.sampled_from([0, 2, 3, 5, 6, 10, 11]),
    p=st.tuples(finite, finite, finite, finite),
    x=st.integers(-900_000_000, 900_000_000),
    y=st.integers(-1_800_000_000, 1_800_000_000),
    z=st.floats(-8e4, 8e4, allow_nan=False, width=32),
)
def test_ardupilot_echo_re_uploaded_is_stable_but_altitude_may_lose_a_centimetre(
    command: int, frame: int, p: tuple[float, float, float, float], x: int, y: int, z: float
) -> None:
    """A downloaded mission uploaded again comes back the same, except that the float32
    centimetre arithmetic can move an altitude 1 cm toward zero on each round trip."""
    first = ardupilot_store(wire_item(command=command, frame=frame, p=p, x=x, y=y, z=z), MISSION)
    located = ARDUPILOT_COMMANDS[command][0]
    slack = 0.01 + 1.2e-7 * abs(z)  # a centimetre, plus float32 resolution at that altitude
    if located:
        assert abs(first.z) <= abs(z) + 1e-6 and abs(z - first.z) < slack
    echo = (first.param1, first.param2, first.param3, first.param4)
    again = ardupilot_store(
        wire_item(command=command, frame=first.frame, p=echo, x=first.x, y=first.y, z=first.z),
        MISSION,
    )
    assert (again.frame, again.command, again.x, again.y) == (
        first.frame, first.command, first.x, first.y
    )  # fmt: skip
    assert (again.param1, again.param2, again.param3, again.param4) == echo
    assert abs(again.z) <= abs(first.z) and abs(first.z - again.z) < slack


def test_a_centimetre_lost_on_a_round_trip_is_real_float32_arithmetic() -> None:
    once = ardupilot_store(wire_item(z=0.05), MISSION)
    assert once.z == float(np.float32(5) * np.float32(0.01)) < 0.05  # 5 cm echoed as 0.049999997
    twice = ardupilot_store(wire_item(z=once.z), MISSION)
    assert twice.z == pytest.approx(0.04, abs=1e-7)  # 4.9999997 cm truncates to 4
