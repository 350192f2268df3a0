"""Waypoint enrichment, the speed profile and the selector."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.errors import SimulationError
from sim.guidance import GuidanceConfig, Waypoint, build_path, enrich
from sim.params import Q4T
from sim.vehicle import Vehicle

points3 = st.lists(
    st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(0, 50)), min_size=2, max_size=8
)


@settings(max_examples=100, deadline=None)
@given(pts=points3, spacing=st.floats(0.1, 5.0))
def test_enrichment_keeps_the_polyline_and_spacing(pts, spacing) -> None:
    p = np.array(pts, dtype=np.float64)
    out, index = enrich(p, spacing)
    np.testing.assert_allclose(out[index], p)
    steps = np.linalg.norm(np.diff(out, axis=0), axis=1)
    assert np.all(steps <= spacing + 1e-9)
    length = np.linalg.norm(np.diff(p, axis=0), axis=1).sum()
    assert steps.sum() == pytest.approx(length, rel=1e-9, abs=1e-9)


def test_path_adds_takeoff_and_landing_and_marks_stops() -> None:
    wps = [
        Waypoint(pos_enu=(0.0, 0.0, 5.0)),
        Waypoint(pos_enu=(10.0, 0.0, 5.0)),  # straight on: passed through
        Waypoint(pos_enu=(20.0, 0.0, 5.0)),  # a 90 deg corner: a stop
        Waypoint(pos_enu=(20.0, 10.0, 5.0), hold_s=3.0, spray_l=0.3),
        Waypoint(pos_enu=(20.0, 20.0, 6.0), spray_l=0.1),
    ]
    cfg = GuidanceConfig(pump_l_s=0.05)
    path = build_path(wps, start_enu=(0.0, 0.0, 1.0), land_ground_up_m=2.0, config=cfg)
    assert list(path.mission_index) == [-1, 0, 1, 2, 3, 4, -1]
    assert list(path.wp_stop) == [True, True, False, True, True, True, True]
    np.testing.assert_allclose(path.wp_ned[0], [0.0, 0.0, -1.0])
    np.testing.assert_allclose(path.wp_ned[-1], [20.0, 20.0, -1.0])  # 1 m below the ground
    assert path.wp_hold_s[4] == 3.0 and path.wp_spray_l_s[4] == pytest.approx(0.1)
    assert path.wp_hold_s[5] == pytest.approx(2.0)  # spray with no hover: pump time
    stops = np.flatnonzero(np.isin(path.s_m, path.wp_s_m[path.wp_stop]))
    assert np.all(path.speed_m_s[stops] == 0.0)


@settings(max_examples=40, deadline=None)
@given(pts=points3, speed=st.floats(1.0, 12.0))
def test_speed_profile_respects_every_limit(pts, speed) -> None:
    wps = [Waypoint(pos_enu=p, speed_m_s=speed) for p in pts]
    cfg = GuidanceConfig()
    try:
        path = build_path(wps, start_enu=None, land_ground_up_m=None, config=cfg)
    except SimulationError:
        return  # all points coincide
    v = path.speed_m_s
    ds = np.diff(path.s_m)
    assert np.all(v <= speed + 1e-9) and np.all(v >= 0.0)
    assert np.all(np.abs(np.diff(v**2)) <= 2 * cfg.accel_m_s2 * ds + 1e-6)
    dz = -np.diff(path.points_ned[:, 2])
    vmid = np.minimum(v[:-1], v[1:])
    climb = np.where(ds > 0, vmid * dz / np.maximum(ds, 1e-12), 0.0)
    assert np.all(climb <= cfg.climb_m_s + 1e-6)
    assert np.all(-climb <= cfg.descent_m_s + 1e-6)


def test_waypoints_are_validated() -> None:
    with pytest.raises(SimulationError):
        Waypoint(pos_enu=(0.0, math.inf, 1.0))
    with pytest.raises(SimulationError):
        Waypoint(pos_enu=(0.0, 0.0, 1.0), speed_m_s=0.0)
    with pytest.raises(SimulationError):
        Waypoint(pos_enu=(0.0, 0.0, 1.0), hold_s=-1.0)
    with pytest.raises(SimulationError):
        build_path([], start_enu=None, land_ground_up_m=None)
    with pytest.raises(SimulationError):
        build_path([Waypoint(pos_enu=(1.0, 1.0, 1.0))], start_enu=None, land_ground_up_m=None)
    with pytest.raises(SimulationError):
        enrich(np.zeros((3, 2)), 1.0)


def test_selector_waits_inside_the_acceptance_radius_and_hovers() -> None:
    wps = [
        Waypoint(pos_enu=(0.0, 0.0, 5.0), acceptance_m=0.3),
        Waypoint(pos_enu=(0.0, 15.0, 5.0), acceptance_m=0.3, hold_s=4.0, spray_l=0.2),
        Waypoint(pos_enu=(15.0, 15.0, 5.0), acceptance_m=0.3),
    ]
    path = build_path(wps, start_enu=(0.0, 0.0, 0.0), land_ground_up_m=None)
    v = Vehicle(Q4T.__class__(**{**_fields(Q4T), "tank_capacity_l": 1.0}), start_enu=(0, 0, 0))
    v.arm()
    v.follow(path)
    v.start_log(10)
    v.advance(30.0)
    log = v.log_array()
    assert v.mission_done
    assert np.all(v.waypoint_min_distance_m <= 0.3)
    target = path.wp_ned[list(path.mission_index).index(1)]
    at_target = np.linalg.norm(log[:, 1:4] - target, axis=1) < 0.3
    pumping = log[:, 32] > 0
    assert pumping.any() and np.all(at_target[pumping])  # sprays only while at the target
    hover_time = pumping.sum() * 0.01
    assert hover_time == pytest.approx(4.0, abs=0.05)
    assert v.tank_l == pytest.approx(0.8, abs=1e-3)


def _fields(obj: object) -> dict[str, object]:
    return {name: getattr(obj, name) for name in obj.__slots__}  # type: ignore[attr-defined]
