"""Optimal split of a giant tour into sorties (Beasley's route-first, cluster-second), compiled.

The targets are served in the giant-tour order; a sortie flies from a depot to a run of
consecutive targets and back to a depot (any depot: refill and battery swap are available at
each one), within the tank (litres) and the battery (flight time). A shortest-path dynamic
programme over (targets served, depot where the drone stands) finds the cheapest split.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
Trip = tuple[int, int, IntArray]  # a sortie: (start depot, end depot, node ids in order)


@njit(cache=True)
def split_from(
    cost: FloatArray,
    seq: IntArray,
    demand_l: FloatArray,
    service_s: FloatArray,
    n_depots: int,
    start: int,
    tank_l: float,
    max_sortie_s: float,
    speed_m_s: float,
) -> tuple[FloatArray, IntArray, IntArray]:
    """DP from home (depot 0) before target ``seq[start]``.

    ``seq`` (n,) node ids of the targets in tour order; ``demand_l`` / ``service_s`` (n,) per
    tour position. Returns ``best`` (n + 1, d): metres to have served seq[start:j] and stand at
    depot b (inf if impossible), and back-pointers ``from_j``, ``from_dep`` (n + 1, d).
    """
    n = seq.shape[0]
    d = n_depots
    best = np.full((n + 1, d), np.inf)
    from_j = np.full((n + 1, d), -1, dtype=np.int64)
    from_dep = np.full((n + 1, d), -1, dtype=np.int64)
    best[start, 0] = 0.0
    for k in range(start, n):
        for a in range(d):
            base = best[k, a]
            if base == np.inf:
                continue
            litres = 0.0
            inner = cost[a, seq[k]]
            serv = 0.0
            for j in range(k, n):
                if j > k:
                    inner += cost[seq[j - 1], seq[j]]
                litres += demand_l[j]
                serv += service_s[j]
                if litres > tank_l + 1e-9 or inner / speed_m_s + serv > max_sortie_s:
                    break
                for b in range(d):
                    length = inner + cost[seq[j], b]
                    if length / speed_m_s + serv > max_sortie_s:
                        continue
                    value = base + length
                    if value < best[j + 1, b] - 1e-12:
                        best[j + 1, b] = value
                        from_j[j + 1, b] = k
                        from_dep[j + 1, b] = a
    return best, from_j, from_dep


@njit(cache=True)
def home_costs(
    cost: FloatArray,
    seq: IntArray,
    demand_l: FloatArray,
    service_s: FloatArray,
    n_depots: int,
    tank_l: float,
    max_sortie_s: float,
    speed_m_s: float,
) -> FloatArray:
    """(n + 1, n + 1) metres of the best home-to-home split of seq[a:b] (inf if impossible)."""
    n = seq.shape[0]
    out = np.full((n + 1, n + 1), np.inf)
    for a in range(n + 1):
        out[a, a] = 0.0
    for a in range(n):
        best, _, _ = split_from(
            cost, seq, demand_l, service_s, n_depots, a, tank_l, max_sortie_s, speed_m_s
        )
        for b in range(a + 1, n + 1):
            out[a, b] = best[b, 0]
    return out


@njit(cache=True)
def min_max_partition(time_s: FloatArray, parts: int) -> IntArray:
    """Cut positions 0 = c0 <= c1 <= ... <= c_parts = n minimising the largest
    ``time_s[c_i, c_i+1]`` (empty parts allowed); ``time_s`` (n + 1, n + 1)."""
    n = time_s.shape[0] - 1
    h = np.full((parts + 1, n + 1), np.inf)
    arg = np.zeros((parts + 1, n + 1), dtype=np.int64)
    h[0, 0] = 0.0
    for k in range(1, parts + 1):
        for b in range(n + 1):
            for a in range(b + 1):
                if h[k - 1, a] == np.inf:
                    continue
                value = max(h[k - 1, a], time_s[a, b])
                if value < h[k, b]:
                    h[k, b] = value
                    arg[k, b] = a
    cuts = np.zeros(parts + 1, dtype=np.int64)
    cuts[parts] = n
    for k in range(parts, 0, -1):
        cuts[k - 1] = arg[k, cuts[k]]
    return cuts
