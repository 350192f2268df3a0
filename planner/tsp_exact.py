"""Exact TSP by Held-Karp dynamic programming, for the few-city tours an operator often plans.

O(2^n n^2) time and O(2^n n) memory: used up to ``MAX_EXACT_CITIES`` cities. Works on
asymmetric costs as they are.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

MAX_EXACT_CITIES = 13


@njit(cache=True)
def held_karp(cost: FloatArray) -> IntArray:
    """(n,) an optimal closed tour starting at city 0 under ``cost`` (n, n), n >= 2."""
    n = cost.shape[0]
    m = n - 1  # cities 1..n-1 are bits 0..m-1
    full = 1 << m
    best = np.full((full, m), np.inf)
    parent = np.full((full, m), -1, dtype=np.int64)
    for j in range(m):
        best[1 << j, j] = cost[0, j + 1]
    for subset in range(1, full):
        for j in range(m):
            if not (subset >> j) & 1:
                continue
            here = best[subset, j]
            if here == np.inf:
                continue
            for k in range(m):
                if (subset >> k) & 1:
                    continue
                nxt = subset | (1 << k)
                value = here + cost[j + 1, k + 1]
                if value < best[nxt, k]:
                    best[nxt, k] = value
                    parent[nxt, k] = j
    last = 0
    best_len = np.inf
    for j in range(m):
        value = best[full - 1, j] + cost[j + 1, 0]
        if value < best_len:
            best_len = value
            last = j
    tour = np.zeros(n, dtype=np.int64)
    subset = full - 1
    for step in range(n - 1, 0, -1):
        tour[step] = last + 1
        prev = parent[subset, last]
        subset ^= 1 << last
        last = prev
    return tour
