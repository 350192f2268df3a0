"""Local search on asymmetric costs (climb-aware energy): directed 2-opt and Or-opt.

Used after the symmetric search to fix the tour under the real, direction-dependent costs.
A 2-opt move reverses a stretch of the tour, so its cost change includes the stretch flown
backwards; prefix sums of the forward and backward leg costs make each test O(1). An Or-opt
move carries 1-3 consecutive cities elsewhere, keeping their direction. First improvement,
O(n^2) per pass; the depot (tour[0]) never moves.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

EPS_M = 1e-9
MAX_CITIES = 2_000  # above this the O(n^2) passes are skipped


@njit(cache=True)
def _prefix(cost: FloatArray, tour: IntArray, fwd: FloatArray, bwd: FloatArray) -> None:
    n = tour.shape[0]
    fwd[0] = 0.0
    bwd[0] = 0.0
    for k in range(n - 1):
        fwd[k + 1] = fwd[k] + cost[tour[k], tour[k + 1]]
        bwd[k + 1] = bwd[k] + cost[tour[k + 1], tour[k]]


@njit(cache=True)
def _two_opt_pass(cost: FloatArray, tour: IntArray, fwd: FloatArray, bwd: FloatArray) -> bool:
    """One improving directed 2-opt move (reverse tour[i..j], 1 <= i < j <= n - 1), if any."""
    n = tour.shape[0]
    for i in range(1, n - 1):
        a = tour[i - 1]
        for j in range(i + 1, n):
            b = tour[(j + 1) % n]
            old = cost[a, tour[i]] + cost[tour[j], b] + (fwd[j] - fwd[i])
            new = cost[a, tour[j]] + cost[tour[i], b] + (bwd[j] - bwd[i])
            if new < old - EPS_M:
                tour[i : j + 1] = tour[i : j + 1][::-1].copy()
                return True
    return False


@njit(cache=True)
def _or_opt_pass(cost: FloatArray, tour: IntArray) -> bool:
    """One improving directed Or-opt move (segment of 1-3 cities), if any."""
    n = tour.shape[0]
    for seg in range(1, 4):
        for i in range(1, n - seg + 1):
            p = tour[i - 1]
            s1 = tour[i]
            se = tour[i + seg - 1]
            nx = tour[(i + seg) % n]
            removed = cost[p, s1] + cost[se, nx] - cost[p, nx]
            if removed <= EPS_M:
                continue
            for j in range(n):
                if i - 1 <= j <= i + seg - 1:
                    continue
                a = tour[j]
                b = tour[(j + 1) % n]
                if cost[a, s1] + cost[se, b] - cost[a, b] < removed - EPS_M:
                    segment = tour[i : i + seg].copy()
                    rest = np.concatenate((tour[:i], tour[i + seg :]))
                    cut = j + 1 if j < i else j + 1 - seg  # insert after position j of rest
                    tour[:cut] = rest[:cut]
                    tour[cut : cut + seg] = segment
                    tour[cut + seg :] = rest[cut:]
                    return True
    return False


@njit(cache=True)
def directed_local_search(cost: FloatArray, tour: IntArray, max_moves: int) -> None:
    """Improve ``tour`` (n,) in place under the asymmetric ``cost`` (n, n), tour[0] fixed."""
    n = tour.shape[0]
    if n < 4:
        return
    fwd = np.empty(n)
    bwd = np.empty(n)
    for _ in range(max_moves):
        _prefix(cost, tour, fwd, bwd)
        if _two_opt_pass(cost, tour, fwd, bwd):
            continue
        if not _or_opt_pass(cost, tour):
            return
