"""Compiled search kernels: A* (26 neighbours), Theta* (Daniel et al. 2010) and Lazy Theta*
(Nash et al. 2010) on a 3-D occupancy grid, plus a bounded flood fill for quick "no path".

All search state (g, parent, open/closed flags, the binary heap) is allocated inside each call;
the occupancy grid is only read. A move between two neighbouring voxels is allowed only when the
conservative supercover line of sight between their centres holds, so a diagonal step never
squeezes past an occupied voxel that shares an edge or a corner with it. Costs and heuristic are
Euclidean distances in voxels; f = g + alpha * h (the paper's heuristic weight).

Numba's on-disk cache keys these kernels on this file's modification time only, yet they inline
planner/los.py: at import this module touches itself when los.py is newer, so an edited line of
sight is never run from a stale cache.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numba import njit

from planner.los import los_supercover


def _refresh_cache_stamp() -> None:
    here = Path(__file__)
    try:
        if (here.parent / "los.py").stat().st_mtime > here.stat().st_mtime:
            os.utime(here)
    except OSError:  # a read-only install cannot be stale either
        pass


_refresh_cache_stamp()

MODE_A_STAR = 0
MODE_THETA = 1
MODE_LAZY_THETA = 2

STATUS_FOUND = 0
STATUS_NO_PATH = 1
STATUS_BUDGET = 2

_UNSEEN = 0
_OPEN = 1
_CLOSED = 2


@njit(cache=True)
def _offsets(no_vertical: bool) -> tuple[np.ndarray, np.ndarray]:
    offs = np.zeros((26, 3), np.int64)
    cost = np.zeros(26, np.float64)
    n = 0
    for dx in range(-1, 2):
        for dy in range(-1, 2):
            for dz in range(-1, 2):
                if dx == 0 and dy == 0 and dz == 0:
                    continue
                if no_vertical and dx == 0 and dy == 0:
                    continue
                offs[n, 0] = dx
                offs[n, 1] = dy
                offs[n, 2] = dz
                cost[n] = np.sqrt(float(dx * dx + dy * dy + dz * dz))
                n += 1
    return offs[:n], cost[:n]


@njit(cache=True, inline="always")
def _dist(ax: int, ay: int, az: int, bx: int, by: int, bz: int) -> float:
    dx = float(ax - bx)
    dy = float(ay - by)
    dz = float(az - bz)
    dist: float = np.sqrt(dx * dx + dy * dy + dz * dz)
    return dist


@njit(cache=True, inline="always")
def _before(f1: float, g1: float, f2: float, g2: float) -> bool:
    # Smaller f first; on ties prefer the larger g (deeper node), the usual A* tie-break.
    return f1 < f2 or (f1 == f2 and g1 > g2)


@njit(cache=True)
def _heap_push(h, size, f, g, n):  # type: ignore[no-untyped-def]
    """Binary min-heap of records h[i] = (f, g, node) in one (cap, 3) array (cache friendly)."""
    i = size
    while i > 0:
        p = (i - 1) >> 1
        if _before(f, g, h[p, 0], h[p, 1]):
            h[i, 0] = h[p, 0]
            h[i, 1] = h[p, 1]
            h[i, 2] = h[p, 2]
            i = p
        else:
            break
    h[i, 0] = f
    h[i, 1] = g
    h[i, 2] = n
    return size + 1


@njit(cache=True)
def _heap_pop(h, size):  # type: ignore[no-untyped-def]
    n = np.int64(h[0, 2])
    size -= 1
    f = h[size, 0]
    g = h[size, 1]
    m = h[size, 2]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and _before(h[c + 1, 0], h[c + 1, 1], h[c, 0], h[c, 1]):
            c += 1
        if _before(h[c, 0], h[c, 1], f, g):
            h[i, 0] = h[c, 0]
            h[i, 1] = h[c, 1]
            h[i, 2] = h[c, 2]
            i = c
        else:
            break
    h[i, 0] = f
    h[i, 1] = g
    h[i, 2] = m
    return n, size


@njit(cache=True)
def _move_checks(offs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each move, the cells that must be free besides the target: the other voxels sharing
    the crossed edge or corner (what the supercover test checks for a unit segment)."""
    n = offs.shape[0]
    extra = np.zeros((n, 6, 3), np.int64)
    count = np.zeros(n, np.int64)
    for k in range(n):
        dx = offs[k, 0]
        dy = offs[k, 1]
        dz = offs[k, 2]
        for sub in range(1, 7):
            ox = dx if sub & 1 else 0
            oy = dy if (sub >> 1) & 1 else 0
            oz = dz if (sub >> 2) & 1 else 0
            if (
                (sub & 1 and dx == 0)
                or ((sub >> 1) & 1 and dy == 0)
                or ((sub >> 2) & 1 and dz == 0)
            ):
                continue
            if ox == dx and oy == dy and oz == dz:
                continue  # the target itself
            extra[k, count[k], 0] = ox
            extra[k, count[k], 1] = oy
            extra[k, count[k], 2] = oz
            count[k] += 1
    return extra, count


class Workspace:
    """Search state reused across the searches of one batch (e.g. a cost matrix).

    node (3 * ncell,) float64, interleaved per cell so one cache line holds a cell's state:
    [3c] mark (2 * gen = open, 2 * gen + 1 = closed in search number gen, else unseen),
    [3c + 1] g, [3c + 2] parent index; g and parent are valid where marked.
    """

    def __init__(self, shape: tuple[int, int, int]) -> None:
        ncell = int(shape[0]) * int(shape[1]) * int(shape[2])
        self.shape = tuple(int(v) for v in shape)
        self.node = np.zeros(3 * ncell, np.float64)
        self.gen = 0

    def next_gen(self) -> int:
        self.gen += 1
        if self.gen >= 2**40:
            self.node[0::3] = 0.0
            self.gen = 1
        return self.gen


class WorkspacePool:
    """One growing buffer lending Workspaces of any shape (search windows of a batch): the
    marks are generation numbers counted by the pool, so a buffer used by an earlier window
    needs no clearing."""

    def __init__(self) -> None:
        self.buffer = np.zeros(0, np.float64)
        self.gen = 0

    def for_shape(self, shape: tuple[int, ...]) -> Workspace:
        need = 3 * int(np.prod(np.asarray(shape, dtype=np.int64)))
        if need > self.buffer.size:
            self.buffer = np.zeros(need, np.float64)
        return _PooledWorkspace(self, tuple(int(v) for v in shape), self.buffer[:need])


class _PooledWorkspace(Workspace):
    def __init__(self, pool: WorkspacePool, shape: tuple[int, ...], node: np.ndarray) -> None:
        self.shape = shape
        self.node = node
        self._pool = pool
        self.gen = pool.gen

    def next_gen(self) -> int:
        pool = self._pool
        pool.gen += 1
        if pool.gen >= 2**40:
            pool.buffer[0::3] = 0.0
            pool.gen = 1
        self.gen = pool.gen
        return self.gen


@njit(cache=True)
def search_kernel(  # type: ignore[no-untyped-def]
    occ, sx, sy, sz, gx, gy, gz, mode, alpha, no_vertical, max_expansions, node, gen
):
    """Run one search. Returns (path (k, 3) int64, status, expansions, los_checks).

    mode: 0 A*, 1 Theta*, 2 Lazy Theta*. status: 0 found, 1 no path, 2 expansion budget spent.
    node: a Workspace's state array; gen: its fresh generation number.
    The caller guarantees that start and goal are free cells of the grid.
    """
    nx, ny, nz = occ.shape
    nyz = ny * nz
    offs, ocost = _offsets(no_vertical)
    extra, nextra = _move_checks(offs)
    nnb = offs.shape[0]
    m_open = float(2 * gen)
    m_closed = float(2 * gen + 1)
    cap = 4096
    heap = np.empty((cap, 3), np.float64)
    size = 0
    start = (sx * ny + sy) * nz + sz
    goal = (gx * ny + gy) * nz + gz
    node[3 * start] = m_open
    node[3 * start + 1] = 0.0
    node[3 * start + 2] = start
    size = _heap_push(heap, size, alpha * _dist(sx, sy, sz, gx, gy, gz), 0.0, start)
    expansions = 0
    los_checks = 0
    status = STATUS_NO_PATH
    while size > 0:
        s, size = _heap_pop(heap, size)
        if node[3 * s] == m_closed:
            continue
        x = s // nyz
        y = (s // nz) % ny
        z = s % nz
        if mode == MODE_LAZY_THETA and np.int64(node[3 * s + 2]) != s:
            # SetVertex: the parent was assumed visible; verify and repair if not.
            p = np.int64(node[3 * s + 2])
            px = p // nyz
            py = (p // nz) % ny
            pz = p % nz
            los_checks += 1
            if not los_supercover(occ, px, py, pz, x, y, z):
                best = np.inf
                bestp = -1
                for k in range(nnb):
                    qx = x + offs[k, 0]
                    qy = y + offs[k, 1]
                    qz = z + offs[k, 2]
                    if qx < 0 or qy < 0 or qz < 0 or qx >= nx or qy >= ny or qz >= nz:
                        continue
                    q = (qx * ny + qy) * nz + qz
                    if node[3 * q] != m_closed:
                        continue
                    cand = node[3 * q + 1] + ocost[k]
                    if cand < best and _move_ok(occ, qx, qy, qz, x, y, z):
                        best = cand
                        bestp = q
                node[3 * s + 1] = best
                node[3 * s + 2] = bestp
        node[3 * s] = m_closed
        if s == goal:
            status = STATUS_FOUND
            break
        expansions += 1
        if max_expansions > 0 and expansions >= max_expansions:
            status = STATUS_BUDGET
            break
        ps = np.int64(node[3 * s + 2])
        ppx = ps // nyz
        ppy = (ps // nz) % ny
        ppz = ps % nz
        gs = node[3 * s + 1]
        gps = node[3 * ps + 1]
        for k in range(nnb):
            tx = x + offs[k, 0]
            ty = y + offs[k, 1]
            tz = z + offs[k, 2]
            if tx < 0 or ty < 0 or tz < 0 or tx >= nx or ty >= ny or tz >= nz:
                continue
            t = (tx * ny + ty) * nz + tz
            mt = node[3 * t]
            if mt == m_closed or occ[tx, ty, tz]:
                continue
            ok = True
            for e in range(nextra[k]):
                ex = x + extra[k, e, 0]
                ey = y + extra[k, e, 1]
                ez = z + extra[k, e, 2]
                if ex < 0 or ey < 0 or ez < 0 or ex >= nx or ey >= ny or ez >= nz:
                    ok = False
                    break
                if occ[ex, ey, ez]:
                    ok = False
                    break
            if not ok:
                continue
            if mt != m_open:
                node[3 * t + 1] = np.inf
                node[3 * t] = m_open
            newg = gs + ocost[k]
            newp = s
            shortcut = mode != MODE_A_STAR and ps != s
            if shortcut and no_vertical and ppx == tx and ppy == ty:
                shortcut = False  # the climb restriction: no purely vertical segment
            if shortcut:
                cand = gps + _dist(ppx, ppy, ppz, tx, ty, tz)
                if cand < node[3 * t + 1]:
                    if mode == MODE_THETA:
                        los_checks += 1
                        shortcut = los_supercover(occ, ppx, ppy, ppz, tx, ty, tz)
                    if shortcut:  # Lazy Theta*: assumed visible, checked on expansion
                        newg = cand
                        newp = ps
            if newg < node[3 * t + 1]:
                node[3 * t + 1] = newg
                node[3 * t + 2] = newp
                if size == cap:
                    cap *= 2
                    grown = np.empty((cap, 3), np.float64)
                    grown[:size] = heap[:size]
                    heap = grown
                f = newg + alpha * _dist(tx, ty, tz, gx, gy, gz)
                size = _heap_push(heap, size, f, newg, t)
    if status != STATUS_FOUND:
        return np.zeros((0, 3), np.int64), status, expansions, los_checks
    count = 1
    n = goal
    while n != start:
        n = np.int64(node[3 * n + 2])
        count += 1
    path = np.empty((count, 3), np.int64)
    n = goal
    for i in range(count - 1, -1, -1):
        path[i, 0] = n // nyz
        path[i, 1] = (n // nz) % ny
        path[i, 2] = n % nz
        n = np.int64(node[3 * n + 2])
    return path, status, expansions, los_checks


@njit(cache=True, inline="always")
def _move_ok(occ, ax, ay, az, bx, by, bz):  # type: ignore[no-untyped-def]
    return los_supercover(occ, ax, ay, az, bx, by, bz)


@njit(cache=True)
def flood_reaches(  # type: ignore[no-untyped-def]
    occ, sx, sy, sz, gx, gy, gz, no_vertical, limit
):
    """Breadth-first flood from s with the search's moves, at most `limit` cells.

    Returns 1 when g is reached, 0 when s's free component is exhausted without reaching g
    (no path exists), 2 when the limit was hit first (unknown).
    """
    nx, ny, nz = occ.shape
    nyz = ny * nz
    offs, _ = _offsets(no_vertical)
    seen = np.zeros(nx * nyz, np.bool_)
    queue = np.empty(limit + 27, np.int64)
    head = 0
    tail = 0
    s = (sx * ny + sy) * nz + sz
    goal = (gx * ny + gy) * nz + gz
    seen[s] = True
    queue[tail] = s
    tail += 1
    if s == goal:
        return 1
    while head < tail:
        c = queue[head]
        head += 1
        x = c // nyz
        y = (c // nz) % ny
        z = c % nz
        for k in range(offs.shape[0]):
            tx = x + offs[k, 0]
            ty = y + offs[k, 1]
            tz = z + offs[k, 2]
            if tx < 0 or ty < 0 or tz < 0 or tx >= nx or ty >= ny or tz >= nz:
                continue
            t = (tx * ny + ty) * nz + tz
            if seen[t] or occ[tx, ty, tz]:
                continue
            if not los_supercover(occ, x, y, z, tx, ty, tz):
                continue
            if t == goal:
                return 1
            seen[t] = True
            if tail >= limit:
                return 2
            queue[tail] = t
            tail += 1
    return 0
