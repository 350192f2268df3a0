"""Compiled TSP local search: 2-opt + Or-opt with neighbour lists and don't-look bits, and an
iterated local search (ILS) driven by segment-local double-bridge kicks.

The tour is an array ``tour[pos] = city`` with its inverse ``pos[city]``. Every move is a
sequence of 2-opt flips expressed by cities, not positions, and each flip reverses the shorter
of the two paths it could reverse, so a move costs O(min(k, n - k)) and the orientation of the
array may flip between moves (all code reads successors through ``pos`` afterwards).
The cost matrix must be symmetric (the caller symmetrises asymmetric costs).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from numba import njit

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

EPS_M = 1e-9  # smallest gain (metres) counted as an improvement


@njit(cache=True)
def tour_length(cost: FloatArray, tour: IntArray) -> float:
    """Length of the closed tour ``tour`` (n,) under ``cost`` (n, n)."""
    n = tour.shape[0]
    total: float = 0.0
    for i in range(n - 1):
        total += cost[tour[i], tour[i + 1]]
    total += cost[tour[n - 1], tour[0]]
    return total


def neighbour_lists(cost: FloatArray, k: int) -> IntArray:
    """(n, k) the k cheapest other cities of each city, cheapest first."""
    n = cost.shape[0]
    k = max(1, min(k, n - 1))
    out = np.empty((n, k), dtype=np.int64)
    step = max(1, 4_000_000 // max(n, 1))  # rows at a time: memory stays O(n), not O(n^2)
    for r0 in range(0, n, step):
        r1 = min(n, r0 + step)
        masked = cost[r0:r1].copy()
        masked[np.arange(r1 - r0), np.arange(r0, r1)] = np.inf
        part = np.argpartition(masked, k - 1, axis=1)[:, :k]
        rows = np.arange(r1 - r0)[:, None]
        order = np.argsort(masked[rows, part], axis=1, kind="stable")
        out[r0:r1] = part[rows, order]
    return out


@njit(cache=True)
def _succ(tour: IntArray, pos: IntArray, c: int) -> int:
    p = pos[c] + 1
    city: int = tour[0] if p == tour.shape[0] else tour[p]
    return city


@njit(cache=True)
def _pred(tour: IntArray, pos: IntArray, c: int) -> int:
    p = pos[c] - 1
    city: int = tour[tour.shape[0] - 1] if p < 0 else tour[p]
    return city


@njit(cache=True)
def _reverse(tour: IntArray, pos: IntArray, i: int, j: int) -> None:
    """Reverse the cyclic path of positions i..j (forward, inclusive), or its complement."""
    n = tour.shape[0]
    inner = (j - i) % n + 1
    if 2 * inner > n:
        i, j = (j + 1) % n, (i - 1) % n
        inner = n - inner
    for _ in range(inner // 2):
        a = tour[i]
        b = tour[j]
        tour[i] = b
        pos[b] = i
        tour[j] = a
        pos[a] = j
        i += 1
        if i == n:
            i = 0
        j -= 1
        if j < 0:
            j = n - 1


@njit(cache=True)
def _move2(tour: IntArray, pos: IntArray, a: int, b: int, c: int, d: int) -> None:
    """2-opt: remove edges (a, b), (c, d) and add (a, c), (b, d).

    b and d are both successors (or both predecessors) of a and c in the current orientation.
    """
    if _succ(tour, pos, a) == b:
        _reverse(tour, pos, pos[b], pos[c])
    else:
        _reverse(tour, pos, pos[a], pos[d])


@njit(cache=True)
def _or_move(tour: IntArray, pos: IntArray, f1: int, f2: int, x: int, y: int, same: bool) -> None:
    """Move the forward segment f1..f2 between x and y = succ(x); ``same`` keeps its direction
    (x-f1..f2-y), otherwise it is reversed (x-f2..f1-y). x, y lie outside the segment and
    y != pred(f1)."""
    p = _pred(tour, pos, f1)
    nx = _succ(tour, pos, f2)
    _move2(tour, pos, p, f1, x, y)  # p x .. nx f2 .. f1 y
    if x != nx:
        _move2(tour, pos, p, x, nx, f2)  # p nx .. x f2 .. f1 y
    if same and f1 != f2:
        _move2(tour, pos, x, f2, f1, y)  # x f1 .. f2 y


@njit(cache=True)
def _push(
    queue: IntArray, inq: npt.NDArray[np.bool_], tail: int, count: int, c: int
) -> tuple[int, int]:
    if not inq[c]:
        n = queue.shape[0]
        queue[tail] = c
        inq[c] = True
        tail += 1
        if tail == n:
            tail = 0
        count += 1
    return tail, count


@njit(cache=True)
def _try_2opt(
    cost: FloatArray, neigh: IntArray, tour: IntArray, pos: IntArray, a: int
) -> tuple[float, int, int, int]:
    """Find an improving 2-opt move at city a; returns (gain, an, c, cn) or gain 0."""
    for direction in range(2):
        an = _succ(tour, pos, a) if direction == 0 else _pred(tour, pos, a)
        d_a = cost[a, an]
        for k in range(neigh.shape[1]):
            c = neigh[a, k]
            g1 = d_a - cost[a, c]
            if g1 <= EPS_M:
                break
            cn = _succ(tour, pos, c) if direction == 0 else _pred(tour, pos, c)
            if cn == a or c == an:
                continue
            gain = g1 + cost[c, cn] - cost[an, cn]
            if gain > EPS_M:
                _move2(tour, pos, a, an, c, cn)
                return gain, an, c, cn
    return 0.0, -1, -1, -1


@njit(cache=True)
def _try_oropt(
    cost: FloatArray, neigh: IntArray, tour: IntArray, pos: IntArray, a: int
) -> tuple[float, int, int, int, int, int]:
    """Find an improving Or-opt move (segment of 1..3 cities starting at a) and apply it.

    Returns (gain, p, nx, other, c, d) naming the touched cities, or gain 0.
    """
    n = tour.shape[0]
    for direction in range(2):
        for seg_len in range(1, 4):
            if n < seg_len + 4:
                break
            if seg_len == 1 and direction == 1:
                continue  # the same single-city moves as direction 0
            se = a
            for _ in range(seg_len - 1):
                se = _succ(tour, pos, se) if direction == 0 else _pred(tour, pos, se)
            # the middle city of a 3-city segment (else a repeat of a, harmless)
            mid = a
            if seg_len == 3:
                mid = _succ(tour, pos, a) if direction == 0 else _pred(tour, pos, a)
            if direction == 0:
                p = _pred(tour, pos, a)
                nx = _succ(tour, pos, se)
                f1, f2, big_p = a, se, p
            else:
                p = _succ(tour, pos, a)
                nx = _pred(tour, pos, se)
                f1, f2, big_p = se, a, nx
            g1 = cost[p, a] + cost[se, nx] - cost[p, nx]
            if g1 <= EPS_M:
                continue
            for end_i in range(1 if seg_len == 1 else 2):
                end = a if end_i == 0 else se
                other = se if end_i == 0 else a
                for k in range(neigh.shape[1]):
                    c = neigh[end, k]
                    if cost[end, c] >= g1 - EPS_M:
                        break
                    if c in (a, se, mid):
                        continue
                    for side in range(2):
                        d = _succ(tour, pos, c) if side == 0 else _pred(tour, pos, c)
                        if d in (a, se, mid):
                            continue
                        gain = g1 + cost[c, d] - cost[end, c] - cost[other, d]
                        if gain <= EPS_M:
                            continue
                        if side == 0:
                            x, y = c, d
                        else:
                            x, y = d, c
                        if y == big_p:
                            continue
                        xa = end if x == c else other
                        _or_move(tour, pos, f1, f2, x, y, xa == f1)
                        return gain, p, nx, other, c, d
    return 0.0, -1, -1, -1, -1, -1


@njit(cache=True)
def local_search(
    cost: FloatArray,
    neigh: IntArray,
    tour: IntArray,
    pos: IntArray,
    queue: IntArray,
    inq: npt.NDArray[np.bool_],
    head: int,
    count: int,
) -> float:
    """Apply improving 2-opt and Or-opt moves until none is left among the queued cities.

    ``queue``/``inq`` hold the active cities (don't-look bits off); returns the total gain.
    """
    n = tour.shape[0]
    tail = (head + count) % n
    total = 0.0
    while count > 0:
        a = queue[head]
        inq[a] = False
        head += 1
        if head == n:
            head = 0
        count -= 1
        gain, b, c, d = _try_2opt(cost, neigh, tour, pos, a)
        if gain > 0.0:
            total += gain
            for city in (a, b, c, d):
                tail, count = _push(queue, inq, tail, count, city)
            continue
        gain, p, nx, other, c, d = _try_oropt(cost, neigh, tour, pos, a)
        if gain > 0.0:
            total += gain
            for city in (a, p, nx, other, c, d):
                tail, count = _push(queue, inq, tail, count, city)
    return total


@njit(cache=True)
def _seed(seed: int) -> None:
    np.random.seed(seed)


@njit(cache=True)
def _double_bridge(
    cost: FloatArray, tour: IntArray, pos: IntArray, max_seg: int, out: IntArray
) -> float:
    """Segment-local double bridge A B C D -> A C B D near a random position; returns the
    length change and writes the six touched cities to ``out``."""
    n = tour.shape[0]
    lim = max(1, min(max_seg, (n - 2) // 3))
    i = np.random.randint(n)
    lb = 1 + np.random.randint(lim)
    lc = 1 + np.random.randint(lim)
    a = tour[i]
    b1 = tour[(i + 1) % n]
    b2 = tour[(i + lb) % n]
    c1 = tour[(i + lb + 1) % n]
    c2 = tour[(i + lb + lc) % n]
    d = tour[(i + lb + lc + 1) % n]
    delta: float = (
        cost[a, c1] + cost[c2, b1] + cost[b2, d] - cost[a, b1] - cost[b2, c1] - cost[c2, d]
    )
    buf = np.empty(lb + lc, dtype=np.int64)
    for t in range(lc):
        buf[t] = tour[(i + lb + 1 + t) % n]
    for t in range(lb):
        buf[lc + t] = tour[(i + 1 + t) % n]
    for t in range(lb + lc):
        q = (i + 1 + t) % n
        tour[q] = buf[t]
        pos[buf[t]] = q
    out[0], out[1], out[2], out[3], out[4], out[5] = a, b1, b2, c1, c2, d
    return delta


@njit(cache=True)
def optimise(cost: FloatArray, neigh: IntArray, tour: IntArray) -> float:
    """Local search from ``tour`` (modified in place) with every city active; returns length."""
    n = tour.shape[0]
    pos = np.empty(n, dtype=np.int64)
    for i in range(n):
        pos[tour[i]] = i
    queue = tour.copy()
    inq = np.ones(n, dtype=np.bool_)
    local_search(cost, neigh, tour, pos, queue, inq, 0, n)
    return tour_length(cost, tour)


@njit(cache=True)
def ils(
    cost: FloatArray, neigh: IntArray, tour: IntArray, iterations: int, max_seg: int, seed: int
) -> float:
    """Iterated local search from the local optimum ``tour`` (overwritten with the best tour).

    Each iteration kicks with a local double bridge, repairs with the queued local search and
    keeps the result only if it is shorter. Returns the best length.
    """
    n = tour.shape[0]
    if n < 8:
        return tour_length(cost, tour)
    _seed(seed)
    pos = np.empty(n, dtype=np.int64)
    for i in range(n):
        pos[tour[i]] = i
    saved = tour.copy()
    queue = np.empty(n, dtype=np.int64)
    inq = np.zeros(n, dtype=np.bool_)
    touched = np.empty(6, dtype=np.int64)
    cur = tour_length(cost, tour)
    for _ in range(iterations):
        delta = _double_bridge(cost, tour, pos, max_seg, touched)
        count = 0
        for t in range(6):
            c = touched[t]
            if not inq[c]:
                inq[c] = True
                queue[count] = c
                count += 1
        delta -= local_search(cost, neigh, tour, pos, queue, inq, 0, count)
        if delta < -EPS_M:
            cur += delta
            saved[:] = tour
        else:
            tour[:] = saved
            for i in range(n):
                pos[tour[i]] = i
    return tour_length(cost, tour)
