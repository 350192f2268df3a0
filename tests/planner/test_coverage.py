"""planner.coverage: boustrophedon lanes lie inside the field (and its margin), sweep its area,
and the coverage route flies each lane once, end to end, with short transits."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from matplotlib.path import Path as MplPath

from planner.coverage import (
    best_lane_angle,
    boustrophedon_lanes,
    coverage_route,
    polygon_area,
)
from planner.errors import PlanningError
from planner.geo import GeoOrigin, geodetic_to_enu

DATA = Path(__file__).resolve().parents[1] / "data"


@pytest.fixture(scope="module")
def field_enu() -> np.ndarray:
    """The Fields2Cover test parcel in ENU metres, origin at its first vertex."""
    doc = json.loads((DATA / "fields2cover_test.json").read_text())
    lon_lat = np.array(doc["features"][0]["geometry"]["coordinates"][0])[:, :2]
    origin = GeoOrigin(lat_deg=float(lon_lat[0, 1]), lon_deg=float(lon_lat[0, 0]))
    enu = geodetic_to_enu(origin, lon_lat[:, 1], lon_lat[:, 0], 0.0)
    assert np.allclose(enu[0], 0.0, atol=1e-6)
    assert np.allclose(enu[-1], 0.0, atol=1e-6)  # the ring is closed: drop the repeat
    return np.asarray(enu[:-1, :2])


def lane_lengths(lanes: np.ndarray) -> np.ndarray:
    return np.linalg.norm(lanes[:, 1] - lanes[:, 0], axis=1)


def samples(lanes: np.ndarray, count: int = 25) -> np.ndarray:
    t = np.linspace(0.02, 0.98, count)[None, :, None]
    return (lanes[:, None, 0] + t * (lanes[:, None, 1] - lanes[:, None, 0])).reshape(-1, 2)


def boundary_distance(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    a, b = polygon, np.roll(polygon, -1, axis=0)
    ab = b - a
    t = np.clip(
        np.einsum("pkj,kj->pk", points[:, None] - a[None], ab) / np.einsum("kj,kj->k", ab, ab),
        0.0,
        1.0,
    )
    nearest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - nearest, axis=-1).min(axis=1)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 77.0, 135.0])
def test_real_field_lanes_inside_and_sweep_its_area(
    field_enu: np.ndarray, angle_deg: float
) -> None:
    area = polygon_area(field_enu)
    assert 35_000 < area < 37_000  # the parcel is about 3.6 ha
    lanes = boustrophedon_lanes(field_enu, spacing_m=3.0, angle_deg=angle_deg)
    inside = MplPath(field_enu).contains_points(samples(lanes))
    assert inside.all()
    swept = lane_lengths(lanes).sum() * 3.0
    assert swept == pytest.approx(area, rel=0.01)
    heading = (lanes[:, 1] - lanes[:, 0]) / lane_lengths(lanes)[:, None]
    theta = math.radians(angle_deg)
    assert np.allclose(heading, [math.cos(theta), math.sin(theta)], atol=1e-9)
    across = lanes[:, 0] @ np.array([-math.sin(theta), math.cos(theta)])
    steps = np.diff(np.unique(np.round(across, 6)))
    assert np.allclose(steps, 3.0, atol=1e-6)


def test_margin_keeps_lanes_off_the_boundary(field_enu: np.ndarray) -> None:
    lanes = boustrophedon_lanes(field_enu, spacing_m=3.0, angle_deg=20.0, margin_m=5.0)
    points = np.concatenate((samples(lanes), lanes.reshape(-1, 2)))
    assert MplPath(field_enu).contains_points(samples(lanes)).all()
    assert boundary_distance(points, field_enu).min() >= 5.0 - 1e-6
    # the ends touch the margin: lanes are not cut shorter than needed
    assert np.median(boundary_distance(lanes.reshape(-1, 2), field_enu)) < 5.5
    full = lane_lengths(boustrophedon_lanes(field_enu, spacing_m=3.0, angle_deg=20.0)).sum()
    assert lane_lengths(lanes).sum() < full


def test_non_convex_field_gives_split_lanes() -> None:
    u_shape = np.array([[0, 0], [30, 0], [30, 30], [20, 30], [20, 10], [10, 10], [10, 30], [0, 30]])
    lanes = boustrophedon_lanes(u_shape.astype(float), spacing_m=2.0, angle_deg=0.0)
    assert lane_lengths(lanes).sum() * 2.0 == pytest.approx(polygon_area(u_shape))
    rows = np.round(lanes[:, 0, 1], 6)
    assert (np.bincount(np.unique(rows, return_inverse=True)[1]) == 2).any()
    assert MplPath(u_shape).contains_points(samples(lanes)).all()


def test_holes_are_not_sprayed() -> None:
    square = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 40.0], [0.0, 40.0]])
    shed = np.array([[10.0, 10.0], [25.0, 10.0], [25.0, 20.0], [10.0, 20.0]])
    lanes = boustrophedon_lanes(square, spacing_m=1.0, angle_deg=0.0, holes_enu=[shed])
    assert lane_lengths(lanes).sum() == pytest.approx(1600.0 - 150.0)
    pts = samples(lanes)
    assert not MplPath(shed).contains_points(pts).any()
    kept = boustrophedon_lanes(square, spacing_m=1.0, angle_deg=0.0, holes_enu=[shed], margin_m=2.0)
    assert boundary_distance(samples(kept), shed).min() >= 2.0 - 1e-6
    assert boundary_distance(samples(kept), square).min() >= 2.0 - 1e-6


@settings(max_examples=30, deadline=None)
@given(
    radii=st.lists(st.floats(20.0, 100.0), min_size=5, max_size=14),
    angle=st.floats(0.0, 180.0),
    spacing=st.floats(2.5, 10.0),
)
def test_random_star_fields(radii: list[float], angle: float, spacing: float) -> None:
    k = len(radii)
    phi = np.linspace(0.0, 2 * np.pi, k, endpoint=False)
    poly = np.c_[np.cos(phi), np.sin(phi)] * np.array(radii)[:, None]
    lanes = boustrophedon_lanes(poly, spacing_m=spacing, angle_deg=angle)
    assert MplPath(poly).contains_points(samples(lanes, 9)).all()
    perimeter = np.linalg.norm(np.roll(poly, -1, axis=0) - poly, axis=1).sum()
    assert abs(lane_lengths(lanes).sum() * spacing - polygon_area(poly)) <= spacing * perimeter
    route = coverage_route(lanes, np.zeros(2))
    flown = route[1:-1].reshape(-1, 2, 2)
    key = lambda seg: tuple(np.round(np.sort(seg, axis=0).ravel(), 9))  # noqa: E731
    assert sorted(map(key, flown)) == sorted(map(key, lanes))


def test_route_flies_every_lane_once_end_to_end(field_enu: np.ndarray) -> None:
    lanes = boustrophedon_lanes(field_enu, spacing_m=6.0, angle_deg=45.0)
    start = np.array([-20.0, -20.0])
    route = coverage_route(lanes, start)
    assert route.shape == (2 * lanes.shape[0] + 2, 2)
    assert np.array_equal(route[0], start) and np.array_equal(route[-1], start)
    flown = route[1:-1].reshape(-1, 2, 2)
    as_set = {tuple(np.round(np.sort(lane, axis=0).ravel(), 9)) for lane in lanes}
    assert {tuple(np.round(np.sort(leg, axis=0).ravel(), 9)) for leg in flown} == as_set
    length = np.linalg.norm(np.diff(route, axis=0), axis=1).sum()
    # against the plain sweep (lanes in order, directions alternating)
    sweep = lanes.copy()
    sweep[1::2] = sweep[1::2, ::-1]
    plain = np.concatenate((start[None], sweep.reshape(-1, 2), start[None]))
    assert length <= np.linalg.norm(np.diff(plain, axis=0), axis=1).sum() + 1e-6


def test_best_angle_runs_along_a_long_field() -> None:
    theta = math.radians(30.0)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    strip = np.array([[0.0, 0.0], [200.0, 0.0], [200.0, 20.0], [0.0, 20.0]]) @ rot.T
    angle = best_lane_angle(strip, spacing_m=2.0)
    assert abs(angle - 30.0) <= 1.0
    lanes = boustrophedon_lanes(strip, spacing_m=2.0, angle_deg=angle)
    assert lanes.shape[0] == 10


def test_best_angle_on_the_real_field(field_enu: np.ndarray) -> None:
    angle = best_lane_angle(field_enu, spacing_m=6.0, step_deg=5.0)
    count = boustrophedon_lanes(field_enu, spacing_m=6.0, angle_deg=angle).shape[0]
    for other in np.arange(0.0, 180.0, 15.0):
        assert count <= boustrophedon_lanes(field_enu, spacing_m=6.0, angle_deg=other).shape[0]


def test_route_of_no_lanes_and_one_lane() -> None:
    start = np.array([1.0, 2.0])
    assert coverage_route(np.empty((0, 2, 2)), start).shape == (2, 2)
    one = np.array([[[10.0, 0.0], [0.0, 0.0]]])
    route = coverage_route(one, start)
    assert route.shape == (4, 2)
    assert np.allclose(route[[0, 3]], start)
    assert {tuple(route[1]), tuple(route[2])} == {(0.0, 0.0), (10.0, 0.0)}


def test_bad_fields_raise_planning_error() -> None:
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    with pytest.raises(PlanningError, match="spacing"):
        boustrophedon_lanes(square, spacing_m=0.0, angle_deg=0.0)
    with pytest.raises(PlanningError, match="at least 3 vertices"):
        boustrophedon_lanes(square[:2], spacing_m=1.0, angle_deg=0.0)
    with pytest.raises(PlanningError, match="vertex 2"):
        boustrophedon_lanes(np.where(np.arange(4)[:, None] == 2, np.nan, square), spacing_m=1.0,
                            angle_deg=0.0)  # fmt: skip
    with pytest.raises(PlanningError, match="margin"):
        boustrophedon_lanes(square, spacing_m=1.0, angle_deg=0.0, margin_m=-1.0)
    assert boustrophedon_lanes(square, spacing_m=1.0, angle_deg=0.0, margin_m=6.0).shape == (
        0,
        2,
        2,
    )
