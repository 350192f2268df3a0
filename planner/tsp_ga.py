"""The paper's genetic algorithm (Kirk's MATLAB TSP-GA toolbox, ``tsp_ga``), compiled.

A population of permutations; each generation it is shuffled into groups of four, the best
route of each group survives unchanged and three mutants of it replace the others:
flip (reverse a random segment), swap (exchange two random cities) and slide (the last city of a
random segment is pulled out and reinserted at its beginning). Routes are closed tours, so
the elite never gets worse: the GA never returns a tour longer than the one it was seeded with.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@njit(cache=True)
def seed_rng(seed: int) -> None:
    """Seed numba's generator (used by every compiled kernel in this package)."""
    np.random.seed(seed)


@njit(cache=True)
def random_population(n: int, pop_size: int) -> IntArray:
    """(pop_size, n) random permutations of range(n)."""
    pop = np.empty((pop_size, n), dtype=np.int64)
    for p in range(pop_size):
        pop[p] = np.random.permutation(n)
    return pop


@njit(cache=True)
def _route_length(cost: FloatArray, route: IntArray) -> float:
    n = route.shape[0]
    total: float = cost[route[n - 1], route[0]]
    for i in range(n - 1):
        total += cost[route[i], route[i + 1]]
    return total


@njit(cache=True)
def evolve(
    cost: FloatArray,
    pop: IntArray,
    best_route: IntArray,
    best_len: float,
    generations: int,
    patience: int,
    stall: int,
) -> tuple[float, int, int]:
    """Run up to ``generations`` generations on ``pop`` (pop_size, n), pop_size a multiple of 4,
    in place. ``best_route`` (n,) / ``best_len`` hold the best seen so far and are updated;
    stops early once ``stall`` reaches ``patience`` generations without improvement.
    Returns (best_len, generations run, stall)."""
    pop_size, n = pop.shape
    dist = np.empty(pop_size)
    new_pop = np.empty_like(pop)
    ran = 0
    for _ in range(generations):
        for p in range(pop_size):
            dist[p] = _route_length(cost, pop[p])
        i_min = np.argmin(dist)
        if dist[i_min] < best_len - 1e-12:
            best_len = dist[i_min]
            best_route[:] = pop[i_min]
            stall = 0
        else:
            stall += 1
        if stall >= patience:
            break
        ran += 1
        order = np.random.permutation(pop_size)
        for g in range(0, pop_size, 4):
            best_k = order[g]
            for t in range(1, 4):
                if dist[order[g + t]] < dist[best_k]:
                    best_k = order[g + t]
            route = pop[best_k]
            i = np.random.randint(n)
            j = np.random.randint(n)
            if i > j:
                i, j = j, i
            for t in range(4):
                new_pop[g + t] = route
            for t in range(j - i + 1):  # flip
                new_pop[g + 1, i + t] = route[j - t]
            new_pop[g + 2, i] = route[j]  # swap
            new_pop[g + 2, j] = route[i]
            new_pop[g + 3, i] = route[j]  # slide
            for t in range(i, j):
                new_pop[g + 3, t + 1] = route[t]
        pop[:] = new_pop
    return best_len, ran, stall
