"""The SITL enforces an uploaded geofence as ArduCopter does (AC_Fence.cpp, ArduCopter/fence.cpp)
and RTL picks rally points as AP_Rally does. No sockets: Autopilot.handle / step."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from test_sitl_commands import GCS, Vehicle, lat_lon

from sim.sitl.autopilot import Mode
from sim.sitl.fence import ALT_MAX, CIRCLE, POLYGON, FenceAreas, fence_names, rally_destination

R = mavlink


Row6 = tuple[int, int, float, float, float, float]
Point3 = tuple[float, float, float]


def upload_list(v: Vehicle, mission_type: int, rows: list[Row6]) -> None:
    """rows: (command, frame, param1, east_m, north_m, alt)."""
    v.send(GCS.mission_count_encode(1, 1, len(rows), mission_type))
    for seq, (cmd, frame, p1, e, n, alt) in enumerate(rows):
        lat, lon = lat_lon(e, n)
        v.send(GCS.mission_item_int_encode(
            1, 1, seq, frame, cmd, 0, 1, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7),
            alt, mission_type,
        ))  # fmt: skip
    acks = [m for m in v.out if m.get_type() == "MISSION_ACK"]  # type: ignore[attr-defined]
    assert acks and acks[-1].type == 0 and acks[-1].mission_type == mission_type  # type: ignore[attr-defined]


def square(
    v: Vehicle, half_m: float = 40.0, *, exclusion: tuple[float, float, float] | None = None
) -> None:
    """An inclusion square around home and optionally an exclusion square (cx, cy, half)."""
    corners = [(-half_m, -half_m), (half_m, -half_m), (half_m, half_m), (-half_m, half_m)]
    rows = [(5001, 0, 4.0, e, n, 0.0) for e, n in corners]
    if exclusion is not None:
        cx, cy, h = exclusion
        rows += [(5002, 0, 4.0, cx + e, cy + n, 0.0)
                 for e, n in [(-h, -h), (h, -h), (h, h), (-h, h)]]  # fmt: skip
    upload_list(v, 1, rows)


def goto(v: Vehicle, east_m: float, north_m: float, alt_m: float) -> None:
    lat, lon = lat_lon(east_m, north_m)
    ack = v.answer(GCS.mission_item_encode(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, lat, lon, alt_m))
    assert ack.type == R.MAV_MISSION_ACCEPTED  # type: ignore[attr-defined]


def fenced_vehicle(action: int = 1, enable: int = 1, **fence: object) -> Vehicle:
    v = Vehicle()
    square(v, **fence)  # type: ignore[arg-type]
    v.set_param("FENCE_ENABLE", float(enable))
    v.set_param("FENCE_ACTION", float(action))
    v.set_param("FENCE_TYPE", float(ALT_MAX | POLYGON))
    v.take_off(10.0)
    return v


def breached(v: Vehicle) -> bool:
    return any("fence breached" in t for t in v.texts())


def test_polygon_breach_in_guided_switches_to_rtl_and_lands_home() -> None:
    v = fenced_vehicle(action=1)
    goto(v, 80.0, 0.0, 10.0)  # 40 m beyond the east side
    v.fly(40.0, until=lambda ap: ap.mode != Mode.GUIDED)
    assert v.ap.mode == Mode.RTL
    assert "Polygon fence breached" in v.texts()
    east = float(v.ap.model.pos_enu[0])
    assert 40.0 <= east < 43.0  # switched within a step or two of the line (25 Hz checks)
    status = v.of_type("FENCE_STATUS")
    assert status and status[-1].breach_status == 1 and status[-1].breach_type == 4  # type: ignore[attr-defined]
    present, _, health = v.ap.telemetry.sensor_flags()
    assert present & R.MAV_SYS_STATUS_GEOFENCE and not health & R.MAV_SYS_STATUS_GEOFENCE
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert not v.ap.model.armed
    assert np.hypot(*v.ap.model.pos_enu[:2]) < 1.5  # landed at home
    assert "Fence breach cleared" in v.texts()  # back inside on the way home
    assert v.ap.telemetry.sensor_flags()[2] & R.MAV_SYS_STATUS_GEOFENCE


def test_fence_action_2_lands_where_it_breached() -> None:
    v = fenced_vehicle(action=2)
    goto(v, 0.0, -80.0, 10.0)
    v.fly(40.0, until=lambda ap: ap.mode != Mode.GUIDED)
    assert v.ap.mode == Mode.LAND
    v.fly(60.0, until=lambda ap: not ap.model.armed)
    assert not v.ap.model.armed and v.ap.model.pos_enu[1] < -40.0  # down outside the fence


def test_fence_disabled_or_report_only_does_nothing() -> None:
    for enable, action in ((0, 1), (1, 0)):
        v = fenced_vehicle(action=action, enable=enable)
        goto(v, 80.0, 0.0, 10.0)
        v.fly(40.0, until=lambda ap: float(ap.model.pos_enu[0]) > 79.5)
        assert v.ap.mode == Mode.GUIDED and v.ap.model.pos_enu[0] > 79.5
        assert breached(v) == (enable == 1)  # report only still says so


def test_altitude_breach_and_the_backup_fence_20_m_higher() -> None:
    v = fenced_vehicle(action=0)
    v.set_param("FENCE_ALT_MAX", 20.0)
    goto(v, 0.0, 0.0, 30.0)
    v.fly(30.0, until=lambda ap: ap.relative_alt_m > 29.8)
    assert v.texts().count("Max Alt fence breached") == 1
    goto(v, 0.0, 0.0, 55.0)  # past 30 + 20 m: a fresh breach
    v.fly(40.0, until=lambda ap: ap.relative_alt_m > 54.8)
    assert v.texts().count("Max Alt fence breached") == 2


def test_altitude_breach_with_rtl_returns_under_the_ceiling() -> None:
    v = fenced_vehicle(action=1)
    v.set_param("FENCE_ALT_MAX", 12.0)
    v.set_param("RTL_ALT", 3000.0)  # 30 m: capped at FENCE_ALT_MAX - FENCE_MARGIN (2 m)
    goto(v, 20.0, 0.0, 10.0)
    v.fly(30.0, until=lambda ap: float(ap.model.pos_enu[0]) > 19.7)
    goto(v, 20.0, 0.0, 14.0)
    v.fly(30.0, until=lambda ap: ap.mode != Mode.GUIDED)
    assert v.ap.mode == Mode.RTL and "Max Alt fence breached" in v.texts()
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert not v.ap.model.armed


def test_exclusion_zone_breach() -> None:
    v = fenced_vehicle(action=1, exclusion=(20.0, 0.0, 5.0))
    goto(v, 30.0, 0.0, 10.0)  # straight through the exclusion square 15..25 m east
    v.fly(40.0, until=lambda ap: ap.mode != Mode.GUIDED)
    assert v.ap.mode == Mode.RTL and "Polygon fence breached" in v.texts()
    assert 15.0 <= float(v.ap.model.pos_enu[0]) < 17.0


def test_mission_waypoint_outside_the_fence_ends_auto_in_rtl() -> None:
    v = Vehicle()
    square(v)
    v.set_param("FENCE_ENABLE", 1.0)
    v.upload([(22, 3, 0.0, 0.0, NAN, NAN, 10.0), (16, 3, 0.0, 0.0, 0.0, 70.0, 10.0),
              (21, 3, 0.0, 0.0, 0.0, 70.0, 0.0)])  # fmt: skip
    assert v.command(176, 1.0, Mode.AUTO) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    v.fly(60.0, until=lambda ap: ap.mode != Mode.AUTO)
    assert v.ap.mode == Mode.RTL and 40.0 <= float(v.ap.model.pos_enu[1]) < 43.0


def test_a_breach_on_the_ground_disarms() -> None:
    v = Vehicle()
    square(v, 40.0)
    v.set_param("FENCE_ENABLE", 1.0)
    v.set_param("FENCE_ALT_MAX", 100.0)
    assert v.command(176, 1.0, Mode.GUIDED) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    upload_list(v, 1, [(5001, 0, 3.0, 10.0, 10.0, 0.0), (5001, 0, 3.0, 20.0, 10.0, 0.0),
                       (5001, 0, 3.0, 20.0, 20.0, 0.0)])  # fmt: skip  # home now outside
    v.fly(1.0)
    assert not v.ap.model.armed


NAN = math.nan


def test_rtl_flies_to_the_nearest_rally_point_inside_the_fence() -> None:
    v = Vehicle()
    square(v, 60.0)
    upload_list(v, 2, [(5100, 3, 0.0, 50.0, 0.0, 12.0), (5100, 3, 0.0, 90.0, 0.0, 12.0)])
    v.set_param("FENCE_ENABLE", 1.0)
    v.take_off(10.0)
    goto(v, 55.0, 30.0, 10.0)
    v.fly(60.0, until=lambda ap: float(np.hypot(*(ap.model.pos_enu[:2] - [55, 30]))) < 0.5)
    assert v.command(20) == R.MAV_RESULT_ACCEPTED
    v.fly(200.0, until=lambda ap: not ap.model.armed)
    assert not v.ap.model.armed
    # the rally point at 50 m, not the one at 90 m (outside the fence), nor home
    assert v.ap.model.pos_enu[:2] == pytest.approx([50.0, 0.0], abs=1.5)


def test_the_missions_own_rtl_item_goes_to_the_rally_point_too() -> None:
    """ModeAuto::rtl_start flies ModeRTL's path: a mission ending in NAV_RETURN_TO_LAUNCH near
    a rally point lands there, at the rally point's altitude on the way, not at home."""
    v = Vehicle()
    upload_list(v, 2, [(5100, 3, 0.0, 50.0, 0.0, 18.0)])
    v.upload([(22, 3, 0.0, 0.0, NAN, NAN, 10.0), (16, 3, 0.0, 0.0, 55.0, 30.0, 10.0),
              (20, 3, 0.0, 0.0, 0.0, 0.0, 0.0)])  # fmt: skip
    assert v.command(176, 1.0, Mode.GUIDED) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_ACCEPTED
    assert v.command(176, 1.0, Mode.AUTO) == R.MAV_RESULT_ACCEPTED
    top = 0.0

    def watch(ap: object) -> bool:
        nonlocal top
        top = max(top, float(v.ap.model.pos_enu[2]))
        return not v.ap.model.armed

    v.fly(300.0, until=watch)
    assert not v.ap.model.armed and v.ap.mode == Mode.AUTO
    assert v.ap.model.pos_enu[:2] == pytest.approx([50.0, 0.0], abs=1.5)
    assert top >= 18.0 - 0.6  # the rally point's altitude, above RTL_ALT's 15 m


def test_rally_choice_rules() -> None:
    rally = [(50.0, 0.0, 10.0), (0.0, 400.0, 10.0)]

    def best(xy: tuple[float, float], points: list[Point3], home: bool) -> object:
        return rally_destination(xy, (0.0, 0.0), points, limit_km=0.3, include_home=home)

    assert best((40.0, 0.0), rally, True) == rally[0]
    assert best((10.0, 0.0), rally, True) is None  # home is nearer
    assert best((10.0, 0.0), rally, False) == rally[0]  # RALLY_INCL_HOME 0
    far = [(0.0, 400.0, 10.0)]
    assert best((0.0, 390.0), far, True) == far[0]
    assert best((0.0, -10.0), far, False) is None  # beyond RALLY_LIMIT_KM


def test_breach_geometry_and_names() -> None:
    ring = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    hole = np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]])
    areas = FenceAreas((ring,), (hole,), (), ((20.0, 20.0, 3.0),))
    assert areas.breach_distance((1.0, 5.0)) == pytest.approx(-1.0)
    assert areas.breach_distance((12.0, 5.0)) == pytest.approx(2.0)
    assert areas.breach_distance((5.0, 4.5)) == pytest.approx(0.5)
    assert fence_names(POLYGON) == "Polygon fence"
    assert fence_names(ALT_MAX | CIRCLE | POLYGON) == "Max Alt, Circle and Polygon fences"


def test_prearm_refuses_outside_the_fence_and_a_forced_arm_goes() -> None:
    v = Vehicle()
    upload_list(v, 1, [(5001, 0, 3.0, 10.0, 10.0, 0.0), (5001, 0, 3.0, 20.0, 10.0, 0.0),
                       (5001, 0, 3.0, 20.0, 20.0, 0.0)])  # fmt: skip  # home is outside
    v.set_param("FENCE_ENABLE", 1.0)
    v.set_param("FENCE_TYPE", float(POLYGON))
    assert v.command(176, 1.0, Mode.GUIDED) == R.MAV_RESULT_ACCEPTED
    assert v.command(400, 1.0) == R.MAV_RESULT_FAILED
    assert "PreArm: Vehicle breaching Polygon fence" in v.texts()
    assert not v.ap.model.armed
    v.set_param("FENCE_TYPE", 0.0)
    assert v.command(400, 1.0) == R.MAV_RESULT_FAILED
    assert "PreArm: Fences enabled, but none selected" in v.texts()
    assert v.command(400, 1.0, 2989.0) == R.MAV_RESULT_ACCEPTED  # forced: checks skipped
    v.set_param("FENCE_ENABLE", 0.0)
    v.set_param("FENCE_TYPE", float(POLYGON))
    v.fly(1.0)
    assert v.ap.model.armed  # a disabled fence does nothing
