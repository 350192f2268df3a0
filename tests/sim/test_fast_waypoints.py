"""Fast waypoints: a mission waypoint whose successor is known is flown through, as ArduCopter
does since 4.1 (ModeAuto::set_next_wp, AC_WPNav::set_wp_destination_next, the corner blend of
SCurve::advance_target_along_track), at a corner speed set by the turn and WPNAV_RADIUS."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from planner.geo import GeoOrigin, enu_to_geodetic
from sim.guidance import GuidanceConfig, Waypoint, build_path, corner_speed_m_s
from sim.sitl.autopilot import Autopilot, AutopilotConfig
from sim.sitl.model import FlightModel, KinematicModel
from sim.vehicle import make_vehicle

GCS = mavlink.MAVLink(None, 255, 190)
HOME = GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=200.0)
NAN = math.nan
Row = tuple[int, int, float, float, float, float, float]  # cmd, frame, p1, p2, east, north, alt


def test_corner_speed_falls_with_the_turn_and_grows_with_the_radius() -> None:
    assert corner_speed_m_s(0.0, 1.0, 1.5, 5.0) == 5.0
    assert corner_speed_m_s(180.0, 1.0, 1.5, 5.0) == pytest.approx(0.0, abs=1e-9)
    turns = [10.0, 30.0, 60.0, 90.0, 135.0, 170.0]
    speeds = [corner_speed_m_s(t, 1.0, 1.5, 5.0) for t in turns]
    assert all(a >= b for a, b in itertools.pairwise(speeds)) and speeds[0] == 5.0
    # 90 degrees: the blend's mid point sqrt(2) d from the corner with d = R / sqrt(2)
    half = math.pi / 4
    assert speeds[3] == pytest.approx(2.0 * math.cos(half) * math.sqrt(1.5 / math.sin(half)))
    assert corner_speed_m_s(90.0, 2.0, 1.5, 5.0) > speeds[3]
    assert corner_speed_m_s(90.0, 100.0, 1.5, 5.0) == 5.0  # never above the leg speed


def test_build_path_flies_through_corners_with_fast_waypoints() -> None:
    wps = [
        Waypoint(pos_enu=(0.0, 0.0, 10.0)),
        Waypoint(pos_enu=(30.0, 0.0, 10.0), acceptance_m=1.0),  # 90 deg corner
        Waypoint(pos_enu=(30.0, 30.0, 10.0), acceptance_m=1.0, hold_s=2.0),  # a hover
        Waypoint(pos_enu=(30.0, 60.0, 10.0), acceptance_m=1.0),  # straight on
        Waypoint(pos_enu=(30.0, 30.0, 10.0), acceptance_m=1.0),  # a reversal before it
        Waypoint(pos_enu=(0.0, 30.0, 10.0)),
    ]
    fast = build_path(wps, start_enu=None, land_ground_up_m=None,
                      config=GuidanceConfig(fast_waypoints=True))  # fmt: skip
    paper = build_path(wps, start_enu=None, land_ground_up_m=None, config=GuidanceConfig())
    assert list(fast.wp_stop) == [True, False, True, True, False, True]
    assert list(paper.wp_stop) == [True] * 6  # the paper's rule stops above 30 degrees
    at = np.searchsorted(fast.s_m, fast.wp_s_m)
    assert fast.speed_m_s[at[1]] == pytest.approx(corner_speed_m_s(90.0, 1.0, 1.5, 5.0))
    assert fast.speed_m_s[at[2]] == 0.0


class Harness:
    """An Autopilot over a flight model, fed MAVLink messages in process (no sockets)."""

    def __init__(self, model: FlightModel, dt_s: float = 0.02) -> None:
        config = AutopilotConfig(auto_options=1)  # arm in AUTO
        self.ap = Autopilot(model, HOME, config=config)
        self.dt_s = dt_s

    def send(self, msg: object) -> list[object]:
        wire = mavlink.MAVLink(None).parse_char(bytearray(msg.pack(GCS)))  # type: ignore[attr-defined]
        return self.ap.handle(wire, 0.0)

    def upload(self, rows: list[Row]) -> None:
        rows = [(16, 0, 0.0, 0.0, 0.0, 0.0, HOME.alt_m), *rows]
        self.send(GCS.mission_count_encode(1, 1, len(rows), 0))
        for seq, (cmd, frame, p1, p2, e, n, alt) in enumerate(rows):
            x = y = 0
            if not math.isnan(e):
                lat, lon, _ = enu_to_geodetic(HOME, np.array([e, n, 0.0]))
                x, y = round(float(lat) * 1e7), round(float(lon) * 1e7)
            self.send(GCS.mission_item_int_encode(1, 1, seq, frame, cmd, 0, 1, p1, p2, 0.0, 0.0,
                                                  x, y, alt, 0))  # fmt: skip

    def fly(
        self, rows: list[Row], seconds: float, until_seq: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Fly the mission until it disarms (or item `until_seq` is reached); (t (k,), ENU
        position and horizontal speed (k, 4))."""
        self.upload(rows)
        self.send(GCS.command_long_encode(1, 1, 176, 0, 1.0, 3.0, 0, 0, 0, 0, 0))  # AUTO
        self.send(GCS.command_long_encode(1, 1, 400, 0, 1.0, 0, 0, 0, 0, 0, 0))  # arm
        t, log = [], []
        for _ in range(round(seconds / self.dt_s)):
            self.ap.step(self.dt_s, 0.0)
            pos, vel = self.ap.model.pos_enu, self.ap.model.vel_enu
            t.append(self.ap.t_s)
            log.append([*pos, math.hypot(vel[0], vel[1])])
            if not self.ap.model.armed or until_seq in self.ap.reached:
                break
        return np.array(t), np.array(log)


def speed_near(log: np.ndarray, east: float, north: float, within_m: float) -> float:
    """Lowest horizontal speed while within `within_m` of (east, north)."""
    near = np.hypot(log[:, 0] - east, log[:, 1] - north) < within_m
    assert near.any()
    return float(log[near, 3].min())


def lane_rows(corner_hold_s: float) -> list[Row]:
    return [
        (22, 3, 0.0, 0.0, NAN, NAN, 10.0),
        (16, 3, 0.0, 0.0, 40.0, 0.0, 10.0),
        (16, 3, corner_hold_s, 0.0, 40.0, 30.0, 10.0),  # 90 degree corner
        (16, 3, 0.0, 0.0, 0.0, 30.0, 10.0),
        (20, 2, 0.0, 0.0, NAN, NAN, NAN),
    ]


@pytest.mark.parametrize("model", ["kinematic", "6dof"])
def test_a_corner_without_a_hold_is_flown_through(model: str) -> None:
    def harness() -> Harness:
        if model == "kinematic":
            return Harness(KinematicModel(accel_m_s2=1.5))
        return Harness(make_vehicle(start_enu=(0.0, 0.0, 0.0)), dt_s=0.02)  # type: ignore[arg-type]

    fast = harness()
    t_fast, log_fast = fast.fly(lane_rows(0.0), 200.0)
    held = harness()
    t_held, log_held = held.fly(lane_rows(3.0), 200.0)
    assert fast.ap.reached == held.ap.reached == [1, 2, 3, 4, 5]
    v_corner = corner_speed_m_s(90.0, 1.0, 1.5, 5.0)  # WPNAV_RADIUS 1 m
    assert speed_near(log_fast, 40.0, 30.0, 2.0) > 0.6 * v_corner  # no stop at the corner
    assert speed_near(log_held, 40.0, 30.0, 2.0) < 0.3  # the hold time stops it
    # the straight-on waypoint at (40, 0) -> (40, 30) is a 90 degree corner too; both flights
    # pass it without stopping: a waypoint followed by a waypoint is never a stop
    assert speed_near(log_fast, 40.0, 0.0, 2.0) > 0.6 * v_corner
    assert speed_near(log_held, 40.0, 0.0, 2.0) > 0.6 * v_corner
    # the corner is cut by no more than about the radius
    corner = np.hypot(log_fast[:, 0] - 40.0, log_fast[:, 1] - 30.0).min()
    assert corner < 2.0
    assert t_held[-1] - t_fast[-1] > 1.0 + 1.0  # the hold plus braking into and out of it


def test_collinear_waypoints_cost_no_time() -> None:
    """A line cut into 10 m items flies as fast as one item (the 6-DoF SITL vehicle)."""
    many: list[Row] = [(22, 3, 0.0, 0.0, NAN, NAN, 10.0)]
    many += [(16, 3, 0.0, 0.0, float(e), 0.0, 10.0) for e in range(10, 61, 10)]
    one: list[Row] = [(22, 3, 0.0, 0.0, NAN, NAN, 10.0), (16, 3, 0.0, 0.0, 60.0, 0.0, 10.0)]
    flights = []
    for rows in (many, one):
        h = Harness(make_vehicle(start_enu=(0.0, 0.0, 0.0)))  # type: ignore[arg-type]
        t, log = h.fly(rows, 100.0, until_seq=len(rows))
        assert h.ap.reached[-1] == len(rows)
        flights.append((t, log))
    (t_many, log_many), (t_one, _) = flights
    for east in (20.0, 30.0, 40.0):  # items in the middle of the line: cruise speed there
        assert speed_near(log_many, east, 0.0, 1.0) > 4.5
    assert t_many[-1] == pytest.approx(t_one[-1], abs=1.0)
