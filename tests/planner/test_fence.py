"""planner.fence: the inclusion polygon holds every point with its margin, building exclusions
keep off the track (or are left out when it flies over them), the ceiling clears the plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planner.fence import (
    DEFAULT_MARGIN_M,
    EXCLUSION_TOLERANCE_M,
    FenceError,
    Geofence,
    check_geofence,
    grow_convex,
    inside_polygon,
    plan_geofence,
    polygon_distance,
    segments_cross_polygon,
)
from planner.obstacles import Obstacle, Obstacles


def _edge_distances(ring: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Distance from each point (n, 2) to the ring's boundary."""
    a, b = ring, np.roll(ring, -1, axis=0)
    ab = b - a
    t = np.clip(((p[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    near = a + t[..., None] * ab
    return np.linalg.norm(p[:, None, :] - near, axis=-1).min(axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_grown_hull_keeps_every_point_at_least_the_margin_inside(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(-100.0, 100.0, size=(200, 2)) * [1.0, 0.3]
    ring = grow_convex(pts, 6.0)
    assert inside_polygon(ring, pts).all()
    assert _edge_distances(ring, pts).min() >= 6.0 - 1e-5
    # and not much more than the margin: the farthest boundary point is near the hull
    assert _edge_distances(ring, pts).min() < 6.5
    assert len(ring) < 100  # fits ArduPilot's fence storage comfortably
    # convex, counter-clockwise
    d1, d2 = np.roll(ring, -1, axis=0) - ring, np.roll(ring, -2, axis=0) - np.roll(ring, -1, axis=0)
    assert (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0).all()


def test_one_point_and_a_line_are_fenced_as_discs() -> None:
    ring = grow_convex([[3.0, 4.0]], 5.0)
    angles = np.linspace(0.0, 2.0 * math.pi, 73)
    circle = np.column_stack([3.0 + 4.99 * np.cos(angles), 4.0 + 4.99 * np.sin(angles)])
    assert inside_polygon(ring, circle).all()
    line = grow_convex([[0.0, 0.0], [10.0, 0.0]], 2.0)
    assert inside_polygon(line, [[5.0, 1.9], [-1.9, 0.0], [11.9, 0.0]]).all()
    assert not inside_polygon(line, [[5.0, 2.7]]).any()


def test_segments_crossing_a_square() -> None:
    sq = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    a = np.array([[-1.0, 1.0], [-1.0, 3.0], [1.0, 1.0], [-1.0, -1.0]])
    b = np.array([[3.0, 1.0], [3.0, 3.0], [5.0, 5.0], [3.0, 3.0]])
    assert segments_cross_polygon(sq, a, b).tolist() == [True, False, True, True]


def _building(x: float, y: float, half: float = 3.0, name: str = "shed") -> Obstacle:
    ring = np.array([[x - half, y - half], [x + half, y - half], [x + half, y + half],
                     [x - half, y + half]])  # fmt: skip
    return Obstacle(kind="building", name=name, height_m=5.0, polygon_enu=ring)


def _track() -> np.ndarray:
    """Home, climb, a lawnmower at 4..9 m, back home."""
    pts = [[0.0, 0.0, 0.0], [0.0, 0.0, 5.0]]
    for row in range(4):
        y = 10.0 * row
        xs = (10.0, 60.0) if row % 2 == 0 else (60.0, 10.0)
        pts += [[xs[0], y, 4.0 + row], [xs[1], y, 5.0 + row]]
    pts += [[0.0, 0.0, 8.0], [0.0, 0.0, 0.0]]
    return np.array(pts)


def test_plan_geofence_holds_the_track_excludes_buildings_beside_it() -> None:
    track = _track()
    beside = _building(35.0, 45.0, name="barn")  # north of the last row, clear of it
    flown_over = _building(35.0, 10.0, name="shed")  # under the second row
    depot = np.array([[80.0, 15.0]])
    buildings = Obstacles(items=(beside, flown_over))
    fence = plan_geofence(track, keep_inside_xy=depot, obstacles=buildings, clearance_m=1.0)
    assert inside_polygon(fence.inclusion_enu, np.vstack([track[:, :2], depot])).all()
    assert _edge_distances(fence.inclusion_enu, track[:, :2]).min() >= DEFAULT_MARGIN_M - 1e-5
    assert len(fence.exclusions_enu) == 1 and fence.unfenced == ("shed",)
    barn = fence.exclusions_enu[0]
    assert inside_polygon(barn, [[35.0, 45.0], [38.9, 45.0]]).all()  # grown by the clearance
    assert fence.alt_max_m == pytest.approx(8.0 + 10.0)
    assert check_geofence(fence, track) == []


def test_check_geofence_names_each_kind_of_breach() -> None:
    track = _track()
    fence = plan_geofence(track, obstacles=Obstacles(items=(_building(35.0, 45.0),)))
    outside = track.copy()
    outside[4, 0] = 200.0
    assert any("outside the fence" in p for p in check_geofence(fence, outside))
    high = track.copy()
    high[5, 2] = 30.0
    assert any("above the 18.0 m ceiling" in p for p in check_geofence(fence, high))
    through = np.vstack([track, [[40.0, 50.0, 6.0]]])  # home -> past the barn's corner
    assert any("enters exclusion zone 1" in p for p in check_geofence(fence, through))


def test_bad_fences_are_refused() -> None:
    with pytest.raises(FenceError):
        Geofence(inclusion_enu=np.zeros((2, 2)))
    with pytest.raises(FenceError):
        Geofence(inclusion_enu=np.eye(3)[:, :2], alt_max_m=0.0)
    with pytest.raises(FenceError):
        plan_geofence(np.zeros((0, 3)))
    with pytest.raises(FenceError):
        grow_convex([[0.0, 0.0]], 0.0)


def test_low_flights_get_the_10_m_minimum_ceiling() -> None:
    fence = plan_geofence(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.5]]), alt_margin_m=1.0)
    assert fence.alt_max_m == 10.0


def test_an_exclusion_keeps_its_tolerance_from_the_track_and_the_landing_pads() -> None:
    """A building beside home is fenced only as far as a landing's drift allows: the exclusion
    shrinks towards the bare footprint and stays EXCLUSION_TOLERANCE_M from home and the
    track; a building closer than that is left out, not fenced against the landing."""
    track = _track()
    home = np.array([[20.0, -6.0]])
    near = _building(20.0, -10.0, name="shed")  # its north side 1 m from home
    too_near = _building(60.0, -6.5, name="silo")  # its north side 0.5 m from the depot
    depot = np.array([[60.0, -3.0]])
    fence = plan_geofence(track, keep_inside_xy=np.vstack([home, depot]),
                          obstacles=Obstacles(items=(near, too_near)), clearance_m=1.0)  # fmt: skip
    places = np.vstack([track[:, :2], home, depot])
    for ring in fence.exclusions_enu:
        assert not inside_polygon(ring, places).any()
        assert polygon_distance(ring, places, track[:-1, :2], track[1:, :2]) >= (
            EXCLUSION_TOLERANCE_M - 1e-6
        )
    assert fence.unfenced == ("silo",)
    (shed,) = fence.exclusions_enu  # the bare footprint: no room to grow it by the clearance
    assert np.allclose(np.sort(shed, axis=0), np.sort(near.polygon_enu, axis=0))
