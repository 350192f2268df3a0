"""Closed-tour TSP over the depot (city 0) and the targets: ``solve`` returns a ``Tour``.

Methods:
  "nn"     nearest neighbour from the depot (the paper's first estimate);
  "ga"     the paper's genetic algorithm (Kirk's toolbox) from a random population;
  "nn+ga"  the same GA with the NN tour seeded into the population (the paper's choice);
  "ils"    iterated local search: 2-opt + Or-opt with neighbour lists and don't-look bits,
           segment-local double-bridge kicks, from the NN tour;
  "exact"  Held-Karp dynamic programming (at most 13 cities);
  "auto"   the default: "exact" up to 13 cities, "ils" above.

Asymmetric costs (climb-aware energy) are used as they are by "nn", "ga", "nn+ga" and "exact".
"ils" searches the symmetrised matrix (C + C^T) / 2, flies that tour in its cheaper direction
and improves it under the real costs with directed 2-opt and Or-opt (planner.tsp_atsp); up to
200 cities the NN tour is improved the same way and the cheaper of the two is kept.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.spatial.distance import cdist

from planner.errors import TourError
from planner.tsp_atsp import MAX_CITIES as MAX_DIRECTED_CITIES
from planner.tsp_atsp import directed_local_search
from planner.tsp_exact import MAX_EXACT_CITIES, held_karp
from planner.tsp_ga import evolve, random_population, seed_rng
from planner.tsp_local import ils, neighbour_lists, optimise, tour_length
from planner.tsp_nn import nearest_neighbour

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

log = logging.getLogger(__name__)

METHODS = ("auto", "nn", "ga", "nn+ga", "ils", "exact")
GA_POPULATION = 100  # Kirk's default population
GA_GENERATIONS = 10_000  # Kirk's default number of iterations
GA_PATIENCE = 2_000  # generations without improvement before the GA stops
NEIGHBOURS = 10  # candidate list size of the local search
KICK_SEGMENT = 30  # longest segment moved by a double-bridge kick
CHUNK_ITERATIONS = 2_000  # ILS iterations between two time-limit checks
SMALL_ASYMMETRIC = 200  # up to this size the NN tour is also tried on asymmetric costs


@dataclass(frozen=True, slots=True, kw_only=True)
class Tour:
    """A closed tour: ``order`` (n,) int, a permutation of range(n) starting at 0 (the depot);
    ``length`` the closed length in the cost's unit (metres); the ``method`` that made it and
    the solver's wall time ``time_s``."""

    order: IntArray
    length: float
    method: str
    time_s: float

    def __post_init__(self) -> None:
        order = np.asarray(self.order)
        n = order.shape[0] if order.ndim == 1 else 0
        if order.ndim != 1 or n < 2 or not np.array_equal(np.sort(order), np.arange(n)):
            raise TourError(f"tour order is not a permutation of 0..n-1: {order!r}")
        if order[0] != 0:
            raise TourError(f"tour must start at the depot (city 0), starts at {order[0]}")
        if not math.isfinite(self.length) or self.length < 0.0:
            raise TourError(f"tour length must be finite and >= 0, got {self.length}")
        if self.time_s < 0.0:
            raise TourError(f"tour time must be >= 0, got {self.time_s}")


def solve(
    points_or_cost: npt.ArrayLike,
    *,
    method: str = "auto",
    seed: int = 0,
    time_limit_s: float | None = None,
    is_cost: bool | None = None,
) -> Tour:
    """Shortest closed tour through all cities, city 0 (the depot) first.

    ``points_or_cost``: (n, 2|3) points in metres (Euclidean costs), or an (n, n) cost matrix
    (row = from, column = to). Which one is decided by ``is_cost`` and the shape alone, never by
    the values: ``is_cost=True`` reads a cost matrix, ``is_cost=False`` points, and with
    ``is_cost=None`` an (n, n) array is a cost matrix only when n > 3 (it cannot be points);
    every other array, including a 2 x 2 or 3 x 3 one (two 2-D or three 3-D points, say the
    depot at the ENU origin and two targets), is read as points. Pass ``is_cost=True`` whenever
    the input is a matrix.
    ``time_limit_s`` caps the GA and ILS (the result then depends on the machine's speed);
    without it they run a fixed budget and the result depends only on ``seed``.
    """
    t0 = time.perf_counter()
    if method not in METHODS:
        raise TourError(f"unknown TSP method {method!r}; use one of {', '.join(METHODS)}")
    if time_limit_s is not None and not time_limit_s > 0.0:
        raise TourError(f"time limit must be > 0 s, got {time_limit_s}")
    cost = cost_matrix(points_or_cost, is_cost=is_cost)
    n = cost.shape[0]
    if method == "auto":
        method = "exact" if n <= MAX_EXACT_CITIES else "ils"
    deadline = None if time_limit_s is None else t0 + time_limit_s
    if n <= 3:
        order = np.arange(n, dtype=np.int64)
        if n == 3 and tour_length(cost, order[[0, 2, 1]]) < tour_length(cost, order):
            order = order[[0, 2, 1]]
    elif method == "nn":
        order = nearest_neighbour(cost, 0)
    elif method == "exact":
        if n > MAX_EXACT_CITIES:
            raise TourError(f"exact method handles at most {MAX_EXACT_CITIES} cities, got {n}")
        order = held_karp(cost)
    elif method in ("ga", "nn+ga"):
        order = _genetic(cost, seed, deadline, nn_seed=method == "nn+ga")
    else:
        order = _iterated_local_search(cost, seed, deadline)
    order = _rotate_to_depot(order)
    length = float(tour_length(cost, order))
    elapsed = time.perf_counter() - t0
    log.debug("tsp %s: n=%d length=%.3f in %.3f s", method, n, length, elapsed)
    return Tour(order=order, length=length, method=method, time_s=elapsed)


def cost_matrix(points_or_cost: npt.ArrayLike, *, is_cost: bool | None = None) -> FloatArray:
    """(n, n) float64 validated costs from points (n, 2|3) or a cost matrix (n, n); ``is_cost``
    as in ``solve`` (None: a square array is a cost matrix only when n > 3)."""
    try:
        arr = np.array(points_or_cost, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TourError(f"TSP input is not a numeric array: {exc}") from exc
    if arr.ndim != 2:
        raise TourError(f"TSP input must be (n, 2|3) points or an (n, n) matrix, got {arr.shape}")
    rows, cols = arr.shape
    if is_cost is None:
        is_cost = rows == cols and rows > 3  # shape only: see solve()
    if rows < 2:
        raise TourError(f"a tour needs at least 2 cities (the depot and a target), got {rows}")
    if is_cost:
        return _check_cost(arr)
    if cols not in (2, 3):
        raise TourError(f"points must have 2 or 3 coordinates, got shape {arr.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        raise TourError(f"point {bad[0]} has a NaN or infinite coordinate: {arr[bad[0]]}")
    order = np.lexsort(arr.T[::-1])
    same = np.flatnonzero(np.all(arr[order[1:]] == arr[order[:-1]], axis=1))
    if same.size:
        i, j = sorted((int(order[same[0]]), int(order[same[0] + 1])))
        raise TourError(f"points {i} and {j} are duplicates at {arr[i]}")
    return np.asarray(cdist(arr, arr), dtype=np.float64)


def _check_cost(arr: FloatArray) -> FloatArray:
    if arr.shape[0] != arr.shape[1]:
        raise TourError(f"cost matrix must be square, got shape {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        i, j = bad[0]
        raise TourError(f"cost from {i} to {j} is not a finite number: {arr[i, j]}")
    neg = np.argwhere(arr < 0.0)
    if neg.size:
        i, j = neg[0]
        raise TourError(f"cost from {i} to {j} is negative: {arr[i, j]}")
    np.fill_diagonal(arr, 0.0)  # arr is cost_matrix's own copy
    return arr


def _rotate_to_depot(order: IntArray) -> IntArray:
    order = np.asarray(order, dtype=np.int64)
    return np.ascontiguousarray(np.roll(order, -int(np.flatnonzero(order == 0)[0])))


def _stream_seed(seed: int, stream: int) -> int:
    """A 32-bit seed for numba's generator, distinct for every (seed, stream), any int seed."""
    sequence = np.random.SeedSequence(entropy=seed % 2**64, spawn_key=(stream,))
    return int(sequence.generate_state(1)[0])


def _genetic(cost: FloatArray, seed: int, deadline: float | None, *, nn_seed: bool) -> IntArray:
    n = cost.shape[0]
    seed_rng(_stream_seed(seed, 0))
    pop: IntArray = random_population(n, GA_POPULATION)
    if nn_seed:
        pop[0] = nearest_neighbour(cost, 0)
    best: IntArray = pop[0].copy()
    best_len, done, stall = np.inf, 0, 0
    while done < GA_GENERATIONS and stall < GA_PATIENCE:
        chunk = min(500, GA_GENERATIONS - done)
        best_len, ran, stall = evolve(cost, pop, best, best_len, chunk, GA_PATIENCE, stall)
        done += ran
        if ran < chunk or (deadline is not None and time.perf_counter() > deadline):
            break
    return best


def ils_iterations(n: int) -> int:
    """Default kick budget of the ILS for n cities: 100 n up to 500 cities, then 50 n (the
    gap to the best known hardly moves past that), at most 150 000 (measured, 2-core box:
    n = 1000 about 0.35 % in 1 s unloaded)."""
    return int(min(max(100 * n, 1_000), max(50_000, 50 * n), 150_000))


def _iterated_local_search(cost: FloatArray, seed: int, deadline: float | None) -> IntArray:
    if np.array_equal(cost, cost.T):
        return _ils(cost, seed, deadline)
    # asymmetric: the symmetric search finds the shape, directed moves fix the direction
    n = cost.shape[0]
    tour = _ils(0.5 * (cost + cost.T), seed, deadline)
    rev = np.concatenate((tour[:1], tour[:0:-1]))
    candidates = [min((tour, rev), key=lambda t: float(tour_length(cost, t)))]
    if n <= SMALL_ASYMMETRIC:
        candidates.append(nearest_neighbour(cost, 0))
    if n <= MAX_DIRECTED_CITIES:
        for cand in candidates:
            directed_local_search(cost, cand, 20 * n)
    return min(candidates, key=lambda t: float(tour_length(cost, t)))


def _ils(sym: FloatArray, seed: int, deadline: float | None) -> IntArray:
    neigh = neighbour_lists(sym, NEIGHBOURS)
    tour = nearest_neighbour(sym, 0)
    optimise(sym, neigh, tour)
    budget = ils_iterations(sym.shape[0])
    chunk_no = 0
    while budget > 0:
        chunk = min(CHUNK_ITERATIONS, budget)
        ils(sym, neigh, tour, chunk, KICK_SEGMENT, _stream_seed(seed, 1 + chunk_no))
        budget -= chunk
        chunk_no += 1
        if deadline is not None and time.perf_counter() > deadline:
            break
    return tour
