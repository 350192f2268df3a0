"""The obstacle-aware cost matrix between all pairs of points."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from planner.errors import PathError
from planner.geo import GeoOrigin, geodetic_to_enu
from planner.leg_costs import leg_cost_matrix, plane_path
from planner.los import segment_free
from planner.obstacles import Obstacle, Obstacles, read_obstacles
from planner.paths import flyable_path
from planner.targets import read_targets
from planner.terrain import Terrain, load_dem
from planner.vineyard import write_vineyard
from planner.voxels import VoxelGrid, voxelize

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=250.0)


def field() -> tuple[Terrain, Obstacles]:
    x = np.arange(0.0, 80.0 + 1e-9, 1.0)
    gx, gy = np.meshgrid(x, x)
    h = 6.0 * np.exp(-((gx - 40) ** 2 + (gy - 40) ** 2) / 150.0)  # a round hill in the middle
    terrain = Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=1.0, heights_m=h)
    barn = Obstacle(
        kind="building",
        name="barn",
        height_m=9.0,
        flat_roof=True,
        polygon_enu=np.array([[10.0, 50.0], [25.0, 50.0], [25.0, 75.0], [10.0, 75.0]]),
    )
    tree = Obstacle(
        kind="tree", name="oak", height_m=10.0, point_enu=np.array([62.0, 18.0]), radius_m=2.5
    )
    return terrain, Obstacles(items=(barn, tree))


def points_above(terrain: Terrain, xy: np.ndarray, up_m: float) -> np.ndarray:
    return np.column_stack([xy, terrain.height_at(xy) + up_m])


def grid_path_free(grid: VoxelGrid, path: np.ndarray) -> bool:
    pts = grid.to_index_coords(path)
    return all(segment_free(grid.occupied, *a, *b) for a, b in itertools.pairwise(pts))


@pytest.fixture(scope="module")
def costs_case():
    terrain, obstacles = field()
    grid = voxelize(terrain, obstacles, voxel_m=0.5, top_m=25.0)
    rng = np.random.default_rng(7)
    xy = rng.uniform(3.0, 77.0, size=(18, 2))
    xy = xy[(np.abs(xy[:, 0] - 17.5) > 10) | (np.abs(xy[:, 1] - 62.5) > 15)]  # not on the barn
    xy = xy[np.hypot(xy[:, 0] - 62, xy[:, 1] - 18) > 5]  # nor under the oak
    pts = points_above(terrain, xy, 3.0)
    return terrain, obstacles, grid, pts, leg_cost_matrix(grid, pts)


def test_matrix_is_a_metric_of_real_paths(costs_case) -> None:
    terrain, obstacles, grid, pts, costs = costs_case
    n = len(pts)
    L = costs.lengths_m
    assert L.shape == (n, n) and np.allclose(L, L.T) and np.all(np.diag(L) == 0)
    straight = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    assert np.all(straight - 1e-9 <= L)
    assert np.allclose(L[costs.direct], straight[costs.direct])
    assert costs.direct.sum() < n * (n - 1)  # the hill, the barn and the oak block some pairs
    for i, j in itertools.combinations(range(n), 2):
        p = costs.path(i, j)
        assert np.allclose(p[0], pts[i]) and np.allclose(p[-1], pts[j])
        assert np.allclose(costs.path(j, i), p[::-1])
        assert np.linalg.norm(np.diff(p, axis=0), axis=1).sum() == pytest.approx(L[i, j])
        assert grid_path_free(grid, p)


def test_paths_are_flyable_over_the_real_terrain(costs_case) -> None:
    terrain, obstacles, grid, pts, costs = costs_case
    blocked = [
        (i, j) for i, j in itertools.combinations(range(len(pts)), 2) if not costs.direct[i, j]
    ]
    for i, j in blocked[:25]:
        fly = flyable_path(
            costs.path(i, j), terrain=terrain, grid=grid, obstacles=obstacles, max_segment_m=10.0
        )
        assert np.allclose(fly[0], pts[i]) and np.allclose(fly[-1], pts[j])


def test_vertical_plane_shortcut_is_never_much_longer(costs_case) -> None:
    terrain, obstacles, grid, pts, costs = costs_case
    searched = leg_cost_matrix(grid, pts, plane_tolerance=0.0)
    assert searched.plane_pairs == 0
    assert costs.searches < searched.searches
    ok = np.isfinite(searched.lengths_m)
    assert np.all(costs.lengths_m[ok] <= 1.02 * searched.lengths_m[ok] + 1e-9)


def test_plane_path_is_the_hull_over_a_wall() -> None:
    floor = np.zeros((21, 3), np.int64)
    floor[10, :] = 8  # a wall: voxels 0..7 occupied in column x = 10
    hull = plane_path(floor, np.array([0.0, 1.0, 2.0]), np.array([20.0, 1.0, 2.0]))
    assert np.allclose(hull[0], [0, 1, 2]) and np.allclose(hull[-1], [20, 1, 2])
    top = 8 - 0.5
    assert hull[:, 2].max() == pytest.approx(top, abs=1e-5)
    # Both corners of the wall top are hull vertices.
    xs = sorted(hull[np.isclose(hull[:, 2], top, atol=1e-5), 0])
    assert xs[0] == pytest.approx(9.5) and xs[-1] == pytest.approx(10.5)


def test_unreachable_and_blocked_points() -> None:
    terrain, _ = field()
    ring = tuple(
        Obstacle(kind="wall", name=f"w{k}", height_m=40.0, line_enu=np.array(line), width_m=0.6)
        for k, line in enumerate(
            [[[5, 5], [20, 5]], [[20, 5], [20, 20]], [[20, 20], [5, 20]], [[5, 20], [5, 5]]]
        )
    )
    obstacles = Obstacles(items=ring)
    grid = voxelize(terrain, obstacles, voxel_m=0.5, ceiling_agl_m=20.0, top_m=30.0)
    pts = points_above(terrain, np.array([[40.0, 70.0], [12.0, 12.0], [70.0, 70.0]]), 3.0)
    costs = leg_cost_matrix(grid, pts, names=["home", "T1", "T2"])
    assert np.isinf(costs.lengths_m[0, 1]) and np.isfinite(costs.lengths_m[0, 2])
    assert costs.unreachable_from(0) == [1]
    with pytest.raises(PathError, match="no safe path"):
        costs.path(0, 1)
    bad = points_above(terrain, np.array([[40.0, 70.0], [20.0, 12.0]]), 3.0)  # in a wall
    with pytest.raises(PathError, match="T9"):
        leg_cost_matrix(grid, bad, names=["home", "T9"])


def test_hundred_vineyard_targets(tmp_path) -> None:
    files = write_vineyard(tmp_path, n_targets=100, seed=1)
    terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
    obstacles = read_obstacles(files.obstacles, terrain.origin)
    targets = read_targets(files.targets)
    xy = geodetic_to_enu(
        terrain.origin, targets.lat_deg, targets.lon_deg, np.zeros(len(targets.ids))
    )[:, :2]
    pts = points_above(terrain, xy, 4.0)
    lo, hi = xy.min(axis=0) - 10, xy.max(axis=0) + 10
    grid = voxelize(
        terrain,
        obstacles,
        voxel_m=0.5,
        area_enu=(lo[0], lo[1], hi[0], hi[1]),
        top_m=float(pts[:, 2].max()) + 12,
    )
    leg_cost_matrix(grid, pts[:4])  # compile outside the timing
    t0 = time.perf_counter()
    costs = leg_cost_matrix(grid, pts, names=list(targets.ids))
    elapsed = time.perf_counter() - t0
    assert np.isfinite(costs.lengths_m).all()
    assert elapsed < 10.0  # 5 s on an idle machine (see tests/bench/bench_search.py)
