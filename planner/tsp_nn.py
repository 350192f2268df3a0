"""Nearest-neighbour tour construction (the paper's first, rough estimate)."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@njit(cache=True)
def nearest_neighbour(cost: FloatArray, start: int) -> IntArray:
    """(n,) the greedy tour from ``start``: always fly to the cheapest unvisited city next.

    Ties go to the lowest index; ``cost`` (n, n) may be asymmetric (row = from, column = to).
    """
    n = cost.shape[0]
    tour = np.empty(n, dtype=np.int64)
    visited = np.zeros(n, dtype=np.bool_)
    current = start
    tour[0] = start
    visited[start] = True
    for step in range(1, n):
        best = -1
        best_cost = np.inf
        for j in range(n):
            if not visited[j] and cost[current, j] < best_cost:
                best_cost = cost[current, j]
                best = j
        tour[step] = best
        visited[best] = True
        current = best
    return tour
