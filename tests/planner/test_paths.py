"""From voxel paths to flyable ENU legs, checked against the terrain itself."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import PathError, UnreachableTargetError
from planner.geo import GeoOrigin, geodetic_to_enu
from planner.obstacles import Obstacle, Obstacles
from planner.paths import (
    check_clearance,
    drop_collinear,
    flyable_path,
    lift_to_clearance,
    plan_leg,
    polyline_length,
    split_long_segments,
)
from planner.terrain import Terrain, load_dem
from planner.voxels import voxelize

DATA = Path(__file__).parents[1] / "data"
ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=250.0)


def hills(size_m: float = 60.0) -> Terrain:
    x = np.arange(0.0, size_m + 1e-9, 1.0)
    gx, gy = np.meshgrid(x, x)
    h = 2.0 * np.sin(gx / 9.0) + 1.5 * np.cos(gy / 7.0) + 0.05 * gx
    return Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=1.0, heights_m=h)


def independent_clearance(points, terrain, obstacles, ch, cv) -> float:
    """Smallest (height above the ground or an obstacle top) minus the clearance demanded,
    sampling every 5 cm with a 32-point ring at 4 radii: independent of planner.paths."""
    worst = math.inf
    ang = np.linspace(0, 2 * np.pi, 32, endpoint=False)
    for a, b in itertools.pairwise(np.asarray(points)):
        n = max(2, int(np.linalg.norm(b - a) / 0.05) + 1)
        q = a + (b - a) * np.linspace(0, 1, n)[:, None]
        for r in (0.0, 0.33 * ch, 0.66 * ch, 0.99 * ch):
            need = cv * math.sqrt(1 - (r / ch) ** 2)
            ring = q[:, None, :2] + r * np.stack([np.cos(ang), np.sin(ang)], -1)[None]
            ground = terrain.height_at(ring)
            top = ground.copy()
            for o in obstacles.items:
                inside = o.distance_to(ring) <= 0.0
                roof = ground + o.height_m
                top = np.where(inside, np.maximum(top, roof), top)
            worst = min(worst, float((q[:, 2:3] - top - need).min()))
    return worst


def test_drop_collinear_and_split() -> None:
    p = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [2, 2, 2], [3, 2, 2], [4, 2, 2.0]])
    out = drop_collinear(p)
    assert np.array_equal(out, [[0, 0, 0], [2, 2, 2], [4, 2, 2]])
    back = np.array([[0, 0, 0], [2, 0, 0], [1, 0, 0.0]])  # a reversal is not collinear-dropped
    assert len(drop_collinear(back)) == 3
    s = split_long_segments(np.array([[0, 0, 0], [10, 0, 0], [10, 3, 0.0]]), 4.0)
    assert np.allclose(np.linalg.norm(np.diff(s, axis=0), axis=1).max(), 10 / 3)
    assert polyline_length(s) == pytest.approx(13.0)
    with pytest.raises(PathError):
        split_long_segments(s, 0.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(*[st.floats(-50, 50)] * 3), min_size=2, max_size=8), st.floats(0.5, 20))
def test_split_and_drop_keep_the_geometry(pts, max_seg) -> None:
    p = np.array(pts)
    s = split_long_segments(p, max_seg)
    assert np.allclose(s[0], p[0]) and np.allclose(s[-1], p[-1])
    assert polyline_length(s) == pytest.approx(polyline_length(p), rel=1e-9, abs=1e-9)
    assert (np.linalg.norm(np.diff(s, axis=0), axis=1) <= max_seg + 1e-9).all()
    d = drop_collinear(s)
    assert polyline_length(d) == pytest.approx(polyline_length(p), rel=1e-6, abs=1e-6)


def test_leg_over_a_building_keeps_the_clearance() -> None:
    terrain = hills()
    house = Obstacle(
        kind="building",
        name="house",
        height_m=7.0,
        flat_roof=True,
        polygon_enu=np.array([[25.0, 5.0], [35.0, 5.0], [35.0, 55.0], [25.0, 55.0]]),
    )
    row = Obstacle(
        kind="row",
        name="row",
        height_m=1.8,
        line_enu=np.array([[8.0, 2.0], [8.0, 58.0]]),
        width_m=0.8,
    )
    obstacles = Obstacles(items=(house, row))
    grid = voxelize(
        terrain, obstacles, voxel_m=0.5, clearance_h_m=1.0, clearance_v_m=1.0, top_m=20.0
    )
    a = np.array([4.0, 30.0, float(terrain.height_at([4.0, 30.0])) + 4.0])
    b = np.array([55.0, 31.0, float(terrain.height_at([55.0, 31.0])) + 4.0])
    gx, gy = np.meshgrid(np.arange(25.0, 35.01, 0.5), np.arange(5.0, 55.01, 0.5))
    roof = float(terrain.height_at(np.stack([gx, gy], -1)).max()) + 7.0
    for method in ("a_star", "theta", "lazy_theta"):
        leg = plan_leg(
            grid, a, b, terrain=terrain, obstacles=obstacles, method=method, max_segment_m=8.0
        )
        assert not leg.direct
        assert np.allclose(leg.points_enu[0], a) and np.allclose(leg.points_enu[-1], b)
        assert (np.linalg.norm(np.diff(leg.points_enu, axis=0), axis=1) <= 8.0 + 1e-9).all()
        assert leg.length_m >= np.linalg.norm(b - a)
        assert independent_clearance(leg.points_enu, terrain, obstacles, 1.0, 1.0) >= -0.02
        # It goes over the roof or round the ends of the house: the house is 50 m long.
        over = leg.points_enu[:, 2].max() >= roof + 1.0 - 1e-6
        assert over or np.abs(leg.points_enu[:, 1] - 30).max() > 24


def test_direct_leg_when_in_sight() -> None:
    terrain = hills()
    grid = voxelize(terrain, voxel_m=0.5, top_m=20.0)
    a = np.array([5.0, 5.0, 12.0])
    b = np.array([50.0, 40.0, 13.0])
    leg = plan_leg(grid, a, b, terrain=terrain, max_segment_m=100.0)
    assert leg.direct and len(leg.points_enu) == 2 and leg.expansions == 0
    geo = leg.geodetic(ORIGIN)
    back = geodetic_to_enu(ORIGIN, geo[:, 0], geo[:, 1], geo[:, 2])
    assert np.allclose(back, leg.points_enu, atol=1e-6)


def test_lift_repairs_a_segment_cutting_a_hill() -> None:
    terrain = hills()
    a = np.array([2.0, 20.0, float(terrain.height_at([2.0, 20.0])) + 1.2])
    b = np.array([58.0, 20.0, float(terrain.height_at([58.0, 20.0])) + 1.2])
    with pytest.raises(PathError, match="too close"):
        check_clearance([a, b], terrain, clearance_h_m=1.0, clearance_v_m=1.0)
    fixed = lift_to_clearance([a, b], terrain, clearance_h_m=1.0, clearance_v_m=1.0)
    assert np.array_equal(fixed[0], a) and np.array_equal(fixed[-1], b)
    assert check_clearance(fixed, terrain, clearance_h_m=1.0, clearance_v_m=1.0) >= 0.0
    assert independent_clearance(fixed, terrain, Obstacles(), 1.0, 1.0) >= -0.02
    # The repaired path stays in the vertical plane of the segment.
    assert np.allclose(fixed[:, 1], 20.0)


def test_flyable_path_rejects_a_waypoint_in_the_ground() -> None:
    terrain = hills()
    low = np.array([[10.0, 10.0, float(terrain.height_at([10.0, 10.0])) + 0.3], [30.0, 10.0, 15.0]])
    with pytest.raises(PathError, match="too close"):
        flyable_path(low, terrain=terrain, clearance_m=1.0)


def test_bad_end_points_and_unreachable_goal() -> None:
    terrain = hills()
    # A courtyard: four 30 m walls around the goal under a 15 m ceiling.
    walls = tuple(
        Obstacle(kind="wall", name=f"w{k}", height_m=30.0, line_enu=np.array(line), width_m=0.6)
        for k, line in enumerate(
            [[[20, 20], [40, 20]], [[40, 20], [40, 40]], [[40, 40], [20, 40]], [[20, 40], [20, 20]]]
        )
    )
    obstacles = Obstacles(items=walls)
    grid = voxelize(terrain, obstacles, voxel_m=0.5, ceiling_agl_m=15.0, top_m=25.0)
    inside = np.array([30.0, 30.0, float(terrain.height_at([30.0, 30.0])) + 4.0])
    outside = np.array([5.0, 5.0, float(terrain.height_at([5.0, 5.0])) + 4.0])
    with pytest.raises(UnreachableTargetError, match="no path"):
        plan_leg(grid, outside, inside, terrain=terrain, obstacles=obstacles, name="R01P01")
    in_wall = np.array([20.0, 30.0, 5.0])
    with pytest.raises(PathError, match="clearance"):
        plan_leg(grid, outside, in_wall)
    with pytest.raises(PathError, match="outside"):
        plan_leg(grid, outside, np.array([500.0, 5.0, 5.0]))


def test_leg_on_the_real_san_francisco_dem() -> None:
    terrain = load_dem(DATA / "rio-rgbify_elev.tif")
    # Two points 6 m above the ground on either side of a hill crest about 300 m apart.
    xs = np.arange(-200.0, 201.0, 5.0)
    prof = terrain.height_at(np.stack([xs, np.zeros_like(xs)], -1))
    crest = int(np.nanargmax(prof))
    xa, xb = xs[max(0, crest - 30)], xs[min(len(xs) - 1, crest + 30)]
    a = np.array([xa, 0.0, float(terrain.height_at([xa, 0.0])) + 6.0])
    b = np.array([xb, 0.0, float(terrain.height_at([xb, 0.0])) + 6.0])
    grid = voxelize(
        terrain,
        voxel_m=2.0,
        clearance_h_m=3.0,
        clearance_v_m=3.0,
        area_enu=(min(xa, xb) - 60, -60.0, max(xa, xb) + 60, 60.0),
    )
    leg = plan_leg(grid, a, b, terrain=terrain, max_segment_m=25.0)
    assert independent_clearance(leg.points_enu, terrain, Obstacles(), 3.0, 3.0) >= -0.05
    assert leg.length_m >= np.linalg.norm(b - a) - 1e-9
    assert leg.length_m < 2.0 * np.linalg.norm(b - a)
