"""planner.tsp: tours are permutations from the depot, methods keep their promises, and the
default solver is optimal or near the best-known lengths (checked against an independent
exact MILP, brute force and the LKH-3 reference file)."""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import LinearConstraint, milp
from scipy.sparse import lil_matrix

from planner import tsp
from planner.errors import TourError
from planner.tsp_local import neighbour_lists, optimise, tour_length

DATA = Path(__file__).resolve().parents[1] / "data"
BEST_KNOWN = json.loads((DATA / "cube_best_known.json").read_text())["best_known_m"]


def cube(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 3)) * 100.0


def closed_length(points: np.ndarray, order: np.ndarray) -> float:
    path = points[np.concatenate((order, order[:1]))]
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def brute_force(cost: np.ndarray) -> float:
    n = cost.shape[0]
    best = np.inf
    for perm in itertools.permutations(range(1, n)):
        order = (0, *perm, 0)
        best = min(best, sum(cost[a, b] for a, b in itertools.pairwise(order)))
    return best


def milp_optimum(points: np.ndarray) -> float:
    """Exact symmetric TSP by HiGHS with lazily added subtour-elimination cuts."""
    n = points.shape[0]
    pairs = list(itertools.combinations(range(n), 2))
    cost = np.array([np.linalg.norm(points[i] - points[j]) for i, j in pairs])
    degree = lil_matrix((n, len(pairs)))
    for k, (i, j) in enumerate(pairs):
        degree[i, k] = 1
        degree[j, k] = 1
    constraints = [LinearConstraint(degree.tocsr(), 2, 2)]
    for _ in range(100):
        res = milp(cost, constraints=constraints, integrality=np.ones(len(pairs)), bounds=(0, 1))
        assert res.success
        chosen = [pairs[k] for k in np.flatnonzero(res.x > 0.5)]
        adj: dict[int, list[int]] = {i: [] for i in range(n)}
        for i, j in chosen:
            adj[i].append(j)
            adj[j].append(i)
        seen: set[int] = set()
        cycles = []
        for s in range(n):
            if s in seen:
                continue
            stack, comp = [s], set()
            while stack:
                v = stack.pop()
                if v not in comp:
                    comp.add(v)
                    stack.extend(adj[v])
            seen |= comp
            cycles.append(comp)
        if len(cycles) == 1:
            return float(res.fun)
        for comp in cycles:
            row = np.array([1.0 if i in comp and j in comp else 0.0 for i, j in pairs])
            constraints.append(LinearConstraint(row[None, :], -np.inf, len(comp) - 1))
    raise AssertionError("MILP did not converge")


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(2, 40),
    seed=st.integers(0, 10_000),
    dim=st.sampled_from([2, 3]),
    method=st.sampled_from(["auto", "nn", "ils", "nn+ga"]),
)
def test_tour_is_a_permutation_from_the_depot(n: int, seed: int, dim: int, method: str) -> None:
    points = np.random.default_rng(seed).random((n, dim)) * 50.0
    tour = tsp.solve(points, method=method, seed=seed)
    assert tour.order[0] == 0
    assert sorted(tour.order.tolist()) == list(range(n))
    assert tour.length == pytest.approx(closed_length(points, tour.order), rel=1e-9)
    assert tour.time_s >= 0.0


@settings(max_examples=30, deadline=None)
@given(
    n=st.integers(2, 30),
    seed=st.integers(0, 10_000),
    method=st.sampled_from(["auto", "nn", "ga", "nn+ga", "ils"]),
)
def test_any_cost_matrix_gives_a_valid_tour(n: int, seed: int, method: str) -> None:
    rng = np.random.default_rng(seed)
    cost = np.round(rng.random((n, n)) * 100.0, 1)  # asymmetric, with ties
    tour = tsp.solve(cost, method=method, seed=seed, is_cost=True)
    assert tour.order[0] == 0 and sorted(tour.order.tolist()) == list(range(n))
    path = np.concatenate((tour.order, [0]))
    np.fill_diagonal(cost, 0.0)
    assert tour.length == pytest.approx(float(cost[path[:-1], path[1:]].sum()))
    if method in ("auto", "nn+ga") and n > 3:
        assert tour.length <= tsp.solve(cost, method="nn", is_cost=True).length + 1e-9


@settings(max_examples=30, deadline=None)
@given(n=st.integers(5, 300), seed=st.integers(0, 10_000))
def test_local_search_never_lengthens_a_tour(n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = tsp.cost_matrix(rng.random((n, 3)) * 100.0)
    start = rng.permutation(n).astype(np.int64)
    before = tour_length(cost, start)
    tour = start.copy()
    after = optimise(cost, neighbour_lists(cost, 10), tour)
    assert sorted(tour.tolist()) == list(range(n))
    assert after <= before + 1e-9
    assert after == pytest.approx(tour_length(cost, tour))


@settings(max_examples=25, deadline=None)
@given(n=st.integers(2, 60), seed=st.integers(0, 10_000))
def test_directed_local_search_never_lengthens_and_keeps_the_depot(n: int, seed: int) -> None:
    from planner.tsp_atsp import directed_local_search

    rng = np.random.default_rng(seed)
    cost = rng.random((n, n)) * 100.0
    np.fill_diagonal(cost, 0.0)
    start = np.concatenate(([0], 1 + rng.permutation(n - 1))).astype(np.int64)
    tour = start.copy()
    directed_local_search(cost, tour, 50 * n)
    assert tour[0] == 0 and sorted(tour.tolist()) == list(range(n))
    assert tour_length(cost, tour) <= tour_length(cost, start) + 1e-9


@pytest.mark.parametrize("n", [20, 100, 500])
def test_ga_never_worse_than_its_nn_seed(n: int) -> None:
    points = cube(n, 3)
    nn = tsp.solve(points, method="nn")
    ga = tsp.solve(points, method="nn+ga", seed=1)
    assert ga.length <= nn.length + 1e-9
    assert ga.method == "nn+ga"


def test_ga_improves_a_random_population_on_small_instances() -> None:
    points = cube(20, 0)
    ga = tsp.solve(points, method="ga", seed=0)
    nn = tsp.solve(points, method="nn")
    assert ga.length < nn.length  # the paper's 20-city GA beats NN too
    assert ga.length <= 1.05 * BEST_KNOWN["n20_seed0"]


def test_nearest_neighbour_is_greedy() -> None:
    points = np.array([[0.0, 0.0], [10.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    assert tsp.solve(points, method="nn").order.tolist() == [0, 2, 3, 1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_exact_matches_brute_force_including_asymmetric(seed: int) -> None:
    rng = np.random.default_rng(seed)
    cost = rng.random((8, 8)) * 100.0
    np.fill_diagonal(cost, 0.0)
    assert tsp.solve(cost, method="exact").length == pytest.approx(brute_force(cost))
    assert tsp.solve(cost).length == pytest.approx(brute_force(cost))  # auto: exact for n <= 13


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_auto_is_optimal_at_30_cities(seed: int) -> None:
    points = cube(30, seed)
    optimum = milp_optimum(points)
    tour = tsp.solve(points)
    assert tour.length == pytest.approx(optimum, rel=1e-7)


@pytest.mark.parametrize("n", [20, 100])
def test_auto_within_half_a_percent_of_best_known(n: int) -> None:
    for seed in range(5):
        tour = tsp.solve(cube(n, seed))
        best = BEST_KNOWN[f"n{n}_seed{seed}"]
        assert tour.length <= best * 1.005, (n, seed, tour.length, best)
        assert tour.time_s < 1.0


def test_auto_is_deterministic_for_a_seed() -> None:
    points = cube(150, 7)
    a, b = tsp.solve(points, seed=3), tsp.solve(points, seed=3)
    assert np.array_equal(a.order, b.order)


def test_time_limit_caps_the_search() -> None:
    points = cube(1000, 0)
    tsp.solve(points[:50], time_limit_s=0.05)  # warm the compiled kernels
    t0 = time.perf_counter()
    tour = tsp.solve(points, time_limit_s=0.2)
    assert time.perf_counter() - t0 < 1.2  # the full budget takes 1.5-3 s here
    assert tour.length <= 1.05 * BEST_KNOWN["n1000_seed0"]


def test_time_limit_caps_the_ga() -> None:
    points = cube(500, 1)
    tour = tsp.solve(points, method="nn+ga", time_limit_s=0.2)
    assert tour.time_s < 1.0
    assert tour.length <= tsp.solve(points, method="nn").length


def test_asymmetric_costs_are_evaluated_as_given() -> None:
    rng = np.random.default_rng(5)
    points = rng.random((40, 3)) * 100.0
    base = tsp.cost_matrix(points)
    climb = np.maximum(points[None, :, 2] - points[:, None, 2], 0.0)
    cost = base + 3.0 * climb  # climbing costs more than descending
    tour = tsp.solve(cost)
    path = np.concatenate((tour.order, [0]))
    assert tour.length == pytest.approx(float(cost[path[:-1], path[1:]].sum()))
    reverse = np.concatenate(([0], tour.order[:0:-1], [0]))
    assert tour.length <= float(cost[reverse[:-1], reverse[1:]].sum()) + 1e-9


def test_climb_aware_costs_make_the_tour_go_up_gently() -> None:
    from planner.tsp_costs import climb_aware_costs, euclidean_costs

    # a ridge: start low, targets at rising heights; climbing costs more than descending
    points = np.array([[0, 0, 0], [10, 0, 5], [20, 0, 10], [20, 10, 10], [10, 10, 5]], float)
    cost = climb_aware_costs(euclidean_costs(points), points[:, 2], climb_m_per_m=4.0)
    assert cost[0, 2] == pytest.approx(np.linalg.norm(points[2]) + 40.0)
    assert cost[2, 0] == pytest.approx(np.linalg.norm(points[2]))
    tour = tsp.solve(cost, method="exact")
    path = np.concatenate((tour.order, [0]))
    rises = np.diff(points[path, 2])
    assert rises[rises > 0].sum() == pytest.approx(10.0)  # never climbs more than needed
    with pytest.raises(TourError, match="node 1 has no height"):
        climb_aware_costs(np.zeros((2, 2)), [0.0, np.nan])
    with pytest.raises(TourError, match="climb penalty"):
        climb_aware_costs(np.zeros((2, 2)), [0.0, 1.0], climb_m_per_m=-1.0)


def test_tiny_instances() -> None:
    assert tsp.solve([[0.0, 0.0], [3.0, 4.0]]).length == pytest.approx(10.0)
    corners = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 4.0, 0.0]]
    assert tsp.solve(corners, is_cost=False).length == pytest.approx(12.0)
    asym = np.array([[0.0, 1.0, 9.0], [9.0, 0.0, 1.0], [1.0, 9.0, 0.0]])
    tour = tsp.solve(asym, is_cost=True)
    assert tour.order.tolist() == [0, 1, 2]
    assert tour.length == pytest.approx(3.0)


def test_small_square_arrays_are_points_unless_told() -> None:
    # the depot at the ENU origin gives a zero diagonal: still three 3-D points, not costs
    corners = [[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [0.0, 4.0, 0.0]]
    assert tsp.solve(corners).length == pytest.approx(12.0)
    assert tsp.solve([[0.0, 0.0], [0.0, 5.0]]).length == pytest.approx(10.0)  # two 2-D points
    assert tsp.solve(corners, is_cost=True).length == pytest.approx(0.0)  # as costs: all zero
    assert tsp.solve([[0.0, 2.0], [3.0, 0.0]], is_cost=True).length == pytest.approx(5.0)
    np.testing.assert_allclose(tsp.cost_matrix(corners)[0], [0.0, 3.0, 4.0])
    # n > 3 square arrays cannot be points: cost matrices, whatever their values
    four = np.ones((4, 4))
    assert tsp.solve(four).length == pytest.approx(4.0)
    with pytest.raises(TourError, match="2 or 3 coordinates"):
        tsp.solve(four, is_cost=False)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ([[0.0, 0.0]], "at least 2"),
        ([[0.0, 0.0], [np.nan, 1.0], [2.0, 2.0]], "point 1"),
        ([[0.0, 0.0], [5.0, 1.0], [2.0, 2.0], [5.0, 1.0]], "points 1 and 3"),
        (np.zeros((4, 5)), "2 or 3 coordinates"),
        (np.zeros((3,)), r"\(n, 2\|3\)"),
    ],
)
def test_bad_points_raise_tour_error(data: object, match: str) -> None:
    with pytest.raises(TourError, match=match):
        tsp.solve(data)  # type: ignore[arg-type]


def test_bad_cost_matrices_raise_tour_error() -> None:
    cost = np.ones((5, 5))
    cost[2, 3] = np.nan
    with pytest.raises(TourError, match="from 2 to 3"):
        tsp.solve(cost)
    cost[2, 3] = -1.0
    with pytest.raises(TourError, match="negative"):
        tsp.solve(cost)
    with pytest.raises(TourError, match="square"):
        tsp.solve(np.ones((5, 4)), is_cost=True)
    with pytest.raises(TourError, match="unknown TSP method"):
        tsp.solve(np.ones((5, 5)), method="lkh")
    with pytest.raises(TourError, match="at most 13"):
        tsp.solve(cube(20, 0), method="exact")


def test_tour_validates_itself() -> None:
    with pytest.raises(TourError, match="permutation"):
        tsp.Tour(order=np.array([0, 1, 1]), length=1.0, method="x", time_s=0.0)
    with pytest.raises(TourError, match="depot"):
        tsp.Tour(order=np.array([1, 0, 2]), length=1.0, method="x", time_s=0.0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_auto_1000_cities_within_1_5_percent_in_5_s(seed: int) -> None:
    tour = tsp.solve(cube(1000, seed))
    assert tour.length <= BEST_KNOWN[f"n1000_seed{seed}"] * 1.015
    assert tour.time_s < 5.0
