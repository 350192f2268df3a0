"""Lazy leg costs: bounds, exactness, reachability and the tour they give, against the full
all-pairs matrix on real GeoTIFF fields."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
from scipy import ndimage

from planner.errors import UnreachableTargetError
from planner.geo import GeoOrigin
from planner.leg_costs import leg_cost_matrix
from planner.leg_lazy import (
    LazyLegCosts,
    column_runs,
    nearest_pairs,
    point_regions,
    solve_exactly,
)
from planner.los import segment_free
from planner.obstacles import Obstacle, Obstacles, read_obstacles
from planner.route import RouteOptions, plan_route
from planner.search import search, search_window
from planner.targets import locate_targets, read_targets
from planner.terrain import Terrain, load_dem
from planner.tsp import solve
from planner.vineyard import write_vineyard
from planner.voxels import voxelize

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=250.0)


@pytest.fixture(scope="module")
def hillside(tmp_path_factory: pytest.TempPathFactory):
    """A steep vineyard (26 m of relief over 50 m) with 45 plants: many pairs out of sight."""
    out = tmp_path_factory.mktemp("steep")
    files = write_vineyard(out, n_targets=45, seed=3, size_m=60.0, relief_m=26.0)
    home = (files.home_lat_deg, files.home_lon_deg)
    terrain = load_dem(files.dem, home_lat_lon=home)
    obstacles = read_obstacles(files.obstacles, terrain.origin)
    targets = locate_targets(read_targets(files.targets), terrain)
    return terrain, obstacles, targets


def _nodes_and_grid(hillside):
    terrain, obstacles, targets = hillside
    spray = targets.points_enu + np.array([0.0, 0.0, 4.0])
    home = np.array([[0.0, 0.0, float(terrain.height_at(np.zeros(2))) + 4.0]])
    nodes = np.vstack([home, spray])
    grid = voxelize(terrain, obstacles, voxel_m=0.5, clearance_h_m=1.0, clearance_v_m=1.0)
    return nodes, grid


def test_lazy_lengths_are_bounds_and_exact_where_marked(hillside) -> None:
    nodes, grid = _nodes_and_grid(hillside)
    full = leg_cost_matrix(grid, nodes)
    lazy = LazyLegCosts(grid, nodes, hubs=1)
    assert (full.lengths_m < full.lengths_m.T + 1e-9).all()
    assert (lazy.lengths_m <= full.lengths_m + 1e-9).all()  # a lower bound everywhere
    exact = lazy.exact
    assert np.allclose(lazy.lengths_m[exact], full.lengths_m[exact], rtol=1e-9, atol=1e-9)
    n = len(nodes)
    assert exact.sum() < n * n  # it did not compute everything
    assert (~full.direct).sum() > 100  # the hill really hides many pairs
    assert lazy.searches < full.searches
    # every point's nearest neighbours and the legs from home are settled at once
    for i, j in nearest_pairs(nodes, 10):
        assert exact[i, j] and exact[j, i]


def test_path_makes_a_pair_exact_and_free(hillside) -> None:
    nodes, grid = _nodes_and_grid(hillside)
    lazy = LazyLegCosts(grid, nodes, neighbours=2)
    full = leg_cost_matrix(grid, nodes)
    far = np.argwhere(~lazy.exact & ~full.direct)
    assert len(far) > 0
    i, j = (int(v) for v in far[0])
    path = lazy.path(i, j)
    assert lazy.exact[i, j] and lazy.exact[j, i]
    assert np.allclose(path[0], nodes[i]) and np.allclose(path[-1], nodes[j])
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    assert length == pytest.approx(lazy.lengths_m[i, j])
    assert length == pytest.approx(full.lengths_m[i, j], rel=1e-9)
    coords = grid.to_index_coords(path)
    assert all(segment_free(grid.occupied, *a, *b) for a, b in itertools.pairwise(coords))
    back = lazy.path(j, i)
    assert np.allclose(back, path[::-1])


def test_lazy_tour_matches_the_full_matrix_tour(hillside) -> None:
    terrain, obstacles, targets = hillside
    options = RouteOptions(seed=2)
    lazy = plan_route(terrain, targets, obstacles, options)
    full = plan_route(terrain, targets, obstacles, dataclasses.replace(options, leg_costs="full"))
    assert lazy.path_length_m <= full.path_length_m * 1.005
    assert sorted(i for s in lazy.sorties for i in s.target_index) == list(range(len(targets)))


def test_solve_exactly_resolves_until_no_leg_grows(hillside) -> None:
    nodes, grid = _nodes_and_grid(hillside)
    lazy = LazyLegCosts(grid, nodes, neighbours=1)  # poor bounds: rounds are needed
    calls: list[float] = []

    def tour_of(cost: np.ndarray) -> np.ndarray:
        calls.append(float(cost.sum()))
        return solve(cost, is_cost=True, seed=0).order

    def legs(order: np.ndarray) -> np.ndarray:
        return np.array(list(itertools.pairwise([*order, order[0]])))

    order, rounds = solve_exactly(lazy, tour_of, legs, tolerance=0.0)
    assert rounds == len(calls) and rounds >= 2
    assert calls == sorted(calls)  # bounds only grow
    for i, j in legs(order):
        assert lazy.exact[i, j]
    exact_len = sum(lazy.lengths_m[i, j] for i, j in legs(order))
    full = leg_cost_matrix(grid, nodes)
    assert exact_len == pytest.approx(sum(full.lengths_m[i, j] for i, j in legs(order)))

    # with the default tolerance it stops once the exact legs add less than 0.1 %
    fresh = LazyLegCosts(grid, nodes, neighbours=1)
    seen: list[float] = []

    def bound_of(cost: np.ndarray) -> np.ndarray:
        order = solve(cost, is_cost=True, seed=0).order
        seen.append(float(sum(cost[i, j] for i, j in legs(order))))
        return order

    order, rounds = solve_exactly(fresh, bound_of, legs)
    exact_len = sum(fresh.lengths_m[i, j] for i, j in legs(order))
    assert rounds <= len(calls)
    assert all(fresh.exact[i, j] for i, j in legs(order))
    assert exact_len <= seen[-1] * 1.001  # exact cost within 0.1 % of what it was chosen at


def test_column_runs_and_regions_agree_with_3d_labels() -> None:
    occ = np.zeros((6, 5, 8), dtype=bool)
    occ[:, :, :2] = True  # ground
    occ[:, :, 7] = True  # ceiling
    occ[3, :, :] = True  # a wall to the top cuts the field in two
    lo, hi, single = column_runs(occ)
    assert single and lo[0, 0] == 2 and hi[0, 0] == 7 and lo[3, 0] == 8 and hi[3, 0] == 0
    overhang = occ.copy()
    overhang[0, 0, 4] = True  # a free voxel above and below: two runs
    assert not column_runs(overhang)[2]

    terrain = Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=1.0, heights_m=np.zeros((41, 41)))
    ring = np.array([[15.0, 15.0], [25.0, 15.0], [25.0, 25.0], [15.0, 25.0], [15.0, 15.0]])
    walls = Obstacles(
        items=(Obstacle(kind="wall", name="pen", height_m=30.0, line_enu=ring, width_m=0.6),)
    )
    grid = voxelize(terrain, walls, voxel_m=0.5, top_m=12.0)
    pts = np.array([[5.0, 5.0, 3.0], [20.0, 20.0, 3.0], [35.0, 30.0, 3.0], [21.0, 19.0, 3.0]])
    idx = grid.index_of(pts)
    regions = point_regions(grid, idx)
    assert regions is not None
    labels, _ = ndimage.label(~grid.occupied, structure=np.ones((3, 3, 3), bool))
    ref = labels[idx[:, 0], idx[:, 1], idx[:, 2]]
    for a, b in itertools.combinations(range(len(pts)), 2):
        assert (regions[a] == regions[b]) == (ref[a] == ref[b])
    assert regions[0] == regions[2] != regions[1] == regions[3]
    lazy = LazyLegCosts(grid, pts)
    apart = [(0, 1), (0, 3), (2, 1), (2, 3)]
    assert all(np.isinf(lazy.lengths_m[a, b]) and lazy.exact[b, a] for a, b in apart)


def test_a_penned_plant_is_refused_before_any_tour() -> None:
    terrain = Terrain(
        origin=ORIGIN, x0_m=-30.0, y0_m=-30.0, cell_m=1.0, heights_m=np.zeros((61, 61))
    )
    ring = np.array([[5.0, 5.0], [15.0, 5.0], [15.0, 15.0], [5.0, 15.0], [5.0, 5.0]])
    walls = Obstacles(
        items=(Obstacle(kind="wall", name="pen", height_m=40.0, line_enu=ring, width_m=0.6),)
    )
    from planner.targets import Targets

    targets = Targets(
        ids=("free", "penned"),
        points_enu=np.array([[-10.0, 8.0, 0.0], [10.0, 10.0, 0.0]]),
        dose_l=np.array([0.1, 0.1]),
        lat_deg=np.array([44.6, 44.6]),
        lon_deg=np.array([7.9, 7.9]),
    )
    with pytest.raises(UnreachableTargetError, match="penned"):
        plan_route(terrain, targets, walls, RouteOptions())


def test_search_window_grows_until_the_detour_fits() -> None:
    occ = np.zeros((200, 60, 6), dtype=bool)
    occ[:, :, 0] = True
    occ[:, :, 5] = True
    occ[100, 5:, :] = True  # a long wall with its gap at y < 5, far from the pair
    start, goal = (90, 50, 2), (110, 50, 2)
    res = search_window(occ, start, goal, margin_voxels=4)
    ref = search(occ, start, goal)
    assert res.path is not None and ref.path is not None
    assert tuple(res.path[0]) == start and tuple(res.path[-1]) == goal
    assert res.length == pytest.approx(ref.length, rel=1e-6)
    assert all(not occ[tuple(v)] for v in res.path)


def test_obstacle_nearest_point_is_on_the_footprint() -> None:
    rng = np.random.default_rng(1)
    shapes = [
        Obstacle(kind="tree", name="t", height_m=5.0, point_enu=np.array([1.0, 2.0]), radius_m=2),
        Obstacle(
            kind="row",
            name="r",
            height_m=2.0,
            line_enu=np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 8.0]]),
            width_m=0.8,
        ),
        Obstacle(
            kind="building",
            name="b",
            height_m=4.0,
            polygon_enu=np.array([[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]]),
        ),
    ]
    xy = rng.uniform(-8.0, 16.0, size=(400, 2))
    for item in shapes:
        nearest, dist = item.nearest(xy)
        assert np.allclose(dist, item.distance_to(xy), atol=1e-9)
        assert np.allclose(item.distance_to(nearest), 0.0, atol=1e-7)
        gap = np.hypot(*(xy - nearest).T)
        assert np.allclose(gap, dist, atol=1e-7)


def test_bilinear_heights_match_the_formula() -> None:
    rng = np.random.default_rng(4)
    h = rng.uniform(100.0, 120.0, size=(7, 9))
    h[3, 4] = np.nan
    terrain = Terrain(origin=ORIGIN, x0_m=2.0, y0_m=-1.0, cell_m=0.5, heights_m=h)
    xy = rng.uniform(1.0, 7.5, size=(500, 2))
    got = terrain.height_at(xy)
    fx = (xy[:, 0] - 2.0) / 0.5
    fy = (xy[:, 1] + 1.0) / 0.5
    inside = (fx >= 0) & (fx <= 8) & (fy >= 0) & (fy <= 6)
    i0 = np.minimum(np.floor(np.clip(fx, 0, 8)).astype(int), 7)
    j0 = np.minimum(np.floor(np.clip(fy, 0, 6)).astype(int), 5)
    tx, ty = np.clip(fx, 0, 8) - i0, np.clip(fy, 0, 6) - j0
    ref = (
        h[j0, i0] * (1 - tx) * (1 - ty)
        + h[j0, i0 + 1] * tx * (1 - ty)
        + h[j0 + 1, i0] * (1 - tx) * ty
        + h[j0 + 1, i0 + 1] * tx * ty
    )
    ref = np.where(inside, ref, np.nan)
    assert np.array_equal(np.isnan(got), np.isnan(ref))
    assert np.allclose(got[~np.isnan(ref)], ref[~np.isnan(ref)], rtol=0, atol=1e-9)
    assert terrain.height_at(xy.reshape(25, 20, 2)).shape == (25, 20)


def test_more_targets_than_one_plan_holds_are_refused_with_the_memory() -> None:
    from planner.errors import CapacityError
    from planner.route import MAX_TARGETS
    from planner.targets import Targets

    n = MAX_TARGETS + 1
    terrain = Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=1.0, heights_m=np.zeros((5, 5)))
    xy = np.random.default_rng(0).uniform(0.0, 4.0, size=(n, 2))
    targets = Targets(
        ids=tuple(f"T{k}" for k in range(n)),
        points_enu=np.column_stack([xy, np.zeros(n)]),
        dose_l=np.full(n, 0.1),
        lat_deg=np.full(n, 44.6),
        lon_deg=np.full(n, 7.9),
    )
    with pytest.raises(CapacityError, match=r"about \d+ GiB .* at most 10000"):
        plan_route(terrain, targets, Obstacles(), RouteOptions())


def test_a_pooled_workspace_searches_like_a_fresh_one_across_shapes() -> None:
    from planner.search_kernels import WorkspacePool

    rng = np.random.default_rng(8)
    pool = WorkspacePool()
    for shape in [(30, 20, 6), (12, 40, 5), (30, 20, 6), (25, 25, 4), (8, 8, 8)] * 2:
        occ = rng.random(shape) < 0.2
        start, goal = (0, 0, 1), (shape[0] - 1, shape[1] - 1, shape[2] - 2)
        occ[start] = occ[goal] = False
        fresh = search(occ, start, goal)
        pooled = search(occ, start, goal, workspace=pool.for_shape(shape))
        assert pooled.status == fresh.status
        assert pooled.length == pytest.approx(fresh.length)


def test_a_long_leg_round_a_tall_tree_is_as_short_as_the_unweighted_search() -> None:
    from planner.leg_lazy import LONG_LEG_M

    terrain = Terrain(
        origin=ORIGIN, x0_m=-10.0, y0_m=-20.0, cell_m=1.0, heights_m=np.zeros((41, 141))
    )
    poplar = Obstacle(
        kind="tree", name="poplar", height_m=14.0, point_enu=np.array([30.0, 0.3]), radius_m=0.8
    )
    grid = voxelize(terrain, Obstacles(items=(poplar,)), voxel_m=0.5, top_m=20.0)
    pts = np.array([[0.0, 0.0, 4.0], [58.0, 0.5, 4.0]])  # over the top would be 3 % longer
    assert np.linalg.norm(pts[1] - pts[0]) > LONG_LEG_M
    lazy = LazyLegCosts(grid, pts)
    full = leg_cost_matrix(grid, pts, plane_tolerance=0.0)  # unweighted Theta*
    assert not full.direct[0, 1] and lazy.searches == 1
    assert lazy.lengths_m[0, 1] <= full.lengths_m[0, 1] * 1.002
    path = lazy.path(0, 1)
    coords = grid.to_index_coords(path)
    assert all(segment_free(grid.occupied, *a, *b) for a, b in itertools.pairwise(coords))


def test_a_long_diagonal_leg_is_searched_in_halves_within_a_few_percent() -> None:
    from planner.search import SPLIT_CELLS

    occ = np.zeros((600, 600, 24), dtype=bool)
    occ[:, :, :2] = True  # ground
    occ[:, :, 23] = True  # ceiling
    for c in (150, 300, 450):  # pillars to the ceiling on the diagonal
        occ[c - 3 : c + 4, c - 3 : c + 4, :] = True
    start, goal = (5, 5, 4), (594, 590, 4)
    assert occ.size > SPLIT_CELLS
    whole = search_window(occ, start, goal, alpha=1.2)
    halves = search_window(occ, start, goal, split_span_voxels=100, alpha=1.2)
    assert whole.path is not None and halves.path is not None
    assert tuple(halves.path[0]) == start and tuple(halves.path[-1]) == goal
    coords = halves.path.astype(float)
    assert all(segment_free(occ, *a, *b) for a, b in itertools.pairwise(coords))
    assert halves.length <= whole.length * 1.03
