"""Lazy leg costs: obstacle-aware lengths only for the legs a tour can use.

The straight 3-D distance is a lower bound of every leg. LazyLegCosts starts from that bound,
makes the k nearest neighbours of every point exact at once (one compiled batch of
line-of-sight checks; vertical-plane path or a windowed search for the pairs out of sight),
and makes any other pair exact when asked (``ensure``). ``solve_exactly`` then alternates:
solve on the current lengths, make the solution's legs exact, and stop when none of them
grew. A tour whose legs are all exact costs what it is measured at, and every other tour
costs at least what the bounds say, so the solver's choice is as good as on the full matrix
at a fraction of the searches (the full matrix, planner.leg_costs, stays as the reference).

Reachability comes first and costs one 2-D flood: the planning grid is a height field with a
ceiling, so each column's free voxels are one vertical run and two neighbouring columns are
joined when their runs meet (26-adjacency). Points in different regions get an exact
infinite length without any search.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from planner.errors import PathError
from planner.geo import FloatArray
from planner.leg_costs import PLANE_TOLERANCE, blocked_leg, checked_points
from planner.los import segments_free_pairs
from planner.progress import Progress, silent, steps
from planner.search_kernels import Workspace, WorkspacePool
from planner.voxels import VoxelGrid

log = logging.getLogger(__name__)

IntArray = npt.NDArray[np.int64]
NEIGHBOURS = 10
#: grids up to this many cells search with one shared workspace (24 bytes a cell), larger
#: ones search a window around each leg
WHOLE_WORKSPACE_CELLS = 8_000_000
MAX_ROUNDS = 40
#: legs longer than this are searched with heuristic weight LONG_LEG_ALPHA: across open field
#: the weighted search keeps to the straight line and goes round what blocks it (lengths at
#: most LONG_LEG_ALPHA times the best; 19 such legs took 16 s of 25 s on 10 ha with poplars),
#: in pieces of at most LONG_LEG_M through free points near the straight line (planner.search
#: search_window: the boxes, and so the memory, of a few short legs, not of the whole field)
LONG_LEG_M = 50.0
LONG_LEG_ALPHA = 1.2
#: stop re-solving once exact legs add less than this to the solution (0.1 %)
GAP_TOLERANCE = 1e-3

Plan = TypeVar("Plan")


@njit(cache=True)
def _label_columns(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(nx, ny) labels (1..) of the regions joined through free runs [lo, hi) of neighbouring
    columns (8-neighbourhood, runs meeting within one voxel: 26-adjacency); 0 = no free run."""
    nx, ny = lo.shape
    labels = np.zeros((nx, ny), np.int32)
    queue = np.empty(nx * ny, np.int64)
    current = 0
    for i0 in range(nx):
        for j0 in range(ny):
            if labels[i0, j0] != 0 or lo[i0, j0] >= hi[i0, j0]:
                continue
            current += 1
            labels[i0, j0] = current
            head = 0
            tail = 0
            queue[tail] = i0 * ny + j0
            tail += 1
            while head < tail:
                c = queue[head]
                head += 1
                i = c // ny
                j = c - i * ny
                for di in range(-1, 2):
                    for dj in range(-1, 2):
                        a = i + di
                        b = j + dj
                        if a < 0 or b < 0 or a >= nx or b >= ny or labels[a, b] != 0:
                            continue
                        if lo[a, b] >= hi[a, b]:
                            continue
                        if lo[a, b] <= hi[i, j] and lo[i, j] <= hi[a, b]:
                            labels[a, b] = current
                            queue[tail] = a * ny + b
                            tail += 1
    return labels


@njit(cache=True)
def column_runs(occ: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """Per column of occ (nx, ny, nz): the first free voxel lo and one past the last hi
    (lo = nz, hi = 0 when none), and whether every column's free voxels are one run."""
    nx, ny, nz = occ.shape
    lo = np.full((nx, ny), nz, np.int64)
    hi = np.zeros((nx, ny), np.int64)
    single = True
    for i in range(nx):
        for j in range(ny):
            count = 0
            for k in range(nz):
                if not occ[i, j, k]:
                    if count == 0:
                        lo[i, j] = k
                    hi[i, j] = k + 1
                    count += 1
            if count and count != hi[i, j] - lo[i, j]:
                single = False
    return lo, hi, single


def point_regions(grid: VoxelGrid, idx: IntArray) -> IntArray | None:
    """Free-region label of each voxel idx (m, 3), equal labels when joined by free space, or
    None when the grid's free columns are not single vertical runs (then nothing is known)."""
    lo, hi, single = column_runs(grid.occupied)
    if not single:
        return None
    labels = _label_columns(lo, hi)
    return np.asarray(labels[idx[:, 0], idx[:, 1]], dtype=np.int64)


def nearest_pairs(points: FloatArray, k: int) -> IntArray:
    """(m, 2) pairs i < j joining every point to its k nearest others (3-D), each once."""
    n = len(points)
    if n < 2:
        return np.zeros((0, 2), np.int64)
    kk = min(k, n - 1)
    _, nbr = cKDTree(points).query(points, k=kk + 1)
    i = np.repeat(np.arange(n), kk)
    j = np.asarray(nbr[:, 1:], dtype=np.int64).reshape(-1)
    return _unique_pairs(np.stack([i, j], axis=1))


def _unique_pairs(pairs: IntArray) -> IntArray:
    p = np.sort(np.asarray(pairs, dtype=np.int64).reshape(-1, 2), axis=1)
    p = p[p[:, 0] != p[:, 1]]
    return np.unique(p, axis=0) if len(p) else p


class LazyLegCosts:
    """Leg lengths (m) between points_enu (n, 3), exact where asked, lower bounds elsewhere.

    ``lengths_m`` (n, n): symmetric, the straight 3-D distance until a pair is made exact
    (then its flight path length, inf when there is none). ``exact`` (n, n) marks which.
    ``path(i, j)`` makes the pair exact and gives its ENU polyline. The first ``hubs`` points
    (depots, which every sortie starts and ends at) get every leg to the others settled up
    front where no search is needed. Counters: ``searches``,
    ``expansions``, ``plane_pairs``, ``checked_pairs``, ``time_s`` (all work so far)."""

    def __init__(
        self,
        grid: VoxelGrid,
        points_enu: npt.ArrayLike,
        *,
        method: str = "theta",
        names: Sequence[str] | None = None,
        plane_tolerance: float = PLANE_TOLERANCE,
        neighbours: int = NEIGHBOURS,
        hubs: int = 0,
        progress: Progress | None = None,
        **options: Any,
    ) -> None:
        t0 = time.perf_counter()
        pts, self._labels = checked_points(grid, points_enu, names, plane_tolerance)
        n = len(pts)
        self.grid = grid
        self.points_enu = pts
        self._method = method
        self._options = options
        self._tolerance = plane_tolerance
        self._idx = grid.index_of(pts)
        self._index_coords = grid.to_index_coords(pts)
        self._lengths = np.asarray(cdist(pts, pts), dtype=np.float64)
        self._exact = np.eye(n, dtype=bool)
        self._paths: dict[tuple[int, int], FloatArray | None] = {}
        self._floor_k: IntArray | None = None
        self._workspace: Workspace | None = None
        self._pool = WorkspacePool()
        self.searches = 0
        self.expansions = 0
        self.plane_pairs = 0
        self.checked_pairs = 0
        regions = point_regions(grid, self._idx)
        self.regions = regions
        if regions is not None:
            apart = regions[:, None] != regions[None, :]
            self._lengths[apart] = math.inf
            self._exact |= apart
        self.time_s = time.perf_counter() - t0
        self.ensure(nearest_pairs(pts, neighbours), progress=progress)
        if hubs:
            others = np.arange(n, dtype=np.int64)
            spokes = np.array([(h, j) for h in range(min(hubs, n)) for j in others], np.int64)
            self.ensure(spokes.reshape(-1, 2), search=False)

    @property
    def n(self) -> int:
        return len(self.points_enu)

    @property
    def lengths_m(self) -> FloatArray:
        view = self._lengths.view()
        view.setflags(write=False)
        return view

    @property
    def exact(self) -> npt.NDArray[np.bool_]:
        view = self._exact.view()
        view.setflags(write=False)
        return view

    def ensure(
        self, pairs: npt.ArrayLike, *, search: bool = True, progress: Progress | None = None
    ) -> int:
        """Make the pairs (m, 2) exact; returns how many of them got longer than their bound.
        search=False settles only what needs no search (in sight, or over the vertical plane
        within the tolerance) and leaves the rest as bounds. progress hears "leg costs"."""
        p = _unique_pairs(np.asarray(pairs, dtype=np.int64))
        if len(p):
            p = p[~self._exact[p[:, 0], p[:, 1]]]
        report = progress or silent
        if len(p) == 0:
            report("leg costs", 0, 0)
            return 0
        t0 = time.perf_counter()
        visible = segments_free_pairs(self.grid.occupied, self._index_coords, p)
        self._exact[p[visible, 0], p[visible, 1]] = True
        self._exact[p[visible, 1], p[visible, 0]] = True
        seen = int(visible.sum())
        tick = steps(progress, "leg costs", len(p), every=25)
        tick(seen)
        grew = 0
        for done, (i, j) in enumerate(p[~visible], start=seen + 1):
            if self._exact_blocked(int(i), int(j), search=search):
                grew += 1
            tick(done)
        self.checked_pairs += len(p)
        self.time_s += time.perf_counter() - t0
        return grew

    def _exact_blocked(self, i: int, j: int, *, search: bool = True) -> bool:
        grid = self.grid
        if self._floor_k is None:
            self._floor_k = column_runs(grid.occupied)[0]
            if grid.occupied.size <= WHOLE_WORKSPACE_CELLS:
                self._workspace = Workspace(grid.shape)
        options = self._options
        if "alpha" not in options and self._lengths[i, j] > LONG_LEG_M:
            options = options | {"alpha": LONG_LEG_ALPHA}
            if self._workspace is None:  # windowed searches
                options["split_span_voxels"] = int(LONG_LEG_M / grid.voxel_m)
        leg = blocked_leg(
            grid,
            self._floor_k,
            self.points_enu[i],
            self.points_enu[j],
            self._idx[i],
            self._idx[j],
            method=self._method,
            plane_tolerance=self._tolerance,
            workspace=self._workspace,
            precheck=self.regions is None,
            may_search=search,
            pool=self._pool,
            **options,
        )
        if leg is None:
            return False
        self.searches += leg.searched
        self.expansions += leg.expansions
        self.plane_pairs += leg.by_plane
        if leg.path is None:
            log.info("no path between %s and %s (%s)", self._labels[i], self._labels[j], leg.status)
        self._paths[(i, j)] = leg.path
        length = leg.length_m
        before = self._lengths[i, j]
        self._lengths[i, j] = self._lengths[j, i] = length
        self._exact[i, j] = self._exact[j, i] = True
        return bool(length > before * (1 + 1e-12))

    def path(self, i: int, j: int) -> FloatArray:
        """(k, 3) ENU polyline from point i to point j. PathError when there is none."""
        if i == j:
            return self.points_enu[[i, i]]
        self.ensure([(i, j)])
        a, b = min(i, j), max(i, j)
        if not math.isfinite(self._lengths[a, b]):
            raise PathError(f"no safe path between {self._labels[a]} and {self._labels[b]}")
        p = self._paths.get((a, b))
        if p is None:
            p = self.points_enu[[a, b]]
        return p if i < j else p[::-1].copy()


def solve_exactly(
    costs: LazyLegCosts,
    solve: Callable[[FloatArray], Plan],
    legs_of: Callable[[Plan], IntArray],
    *,
    max_rounds: int = MAX_ROUNDS,
    tolerance: float = GAP_TOLERANCE,
    progress: Progress | None = None,
) -> tuple[Plan, int]:
    """Solve on the current lengths, make the solution's legs exact, and solve again until
    they no longer grow by more than `tolerance` (relative, over the whole solution) or
    max_rounds solves; returns the last solution (its legs exact) and the number of solves.

    Why the tolerance is safe: the solution P was the best found on the bounds B, and every
    other solution Q costs at least B(Q) >= B(P); so P's exact cost C(P) exceeds the best
    possible by at most C(P) - B(P). progress hears "sorties" once per solve."""
    report = progress or silent
    for rounds in range(1, max_rounds + 1):
        report("sorties", rounds - 1, rounds)
        plan = solve(costs.lengths_m)
        legs = legs_of(plan)
        bound = float(costs.lengths_m[legs[:, 0], legs[:, 1]].sum())
        if costs.ensure(legs) == 0:
            break
        exact = float(costs.lengths_m[legs[:, 0], legs[:, 1]].sum())
        if exact <= bound * (1.0 + tolerance):
            log.debug(
                "solution within %.3f %% of its bound after %d solves", 100 * tolerance, rounds
            )
            break
    else:
        log.warning("legs still changing after %d solves; keeping the last solution", max_rounds)
        return plan, max_rounds
    report("sorties", rounds, rounds)
    return plan, rounds
