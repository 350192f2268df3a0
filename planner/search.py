"""Any-angle 3-D path search on an occupancy grid: A*, Theta*, Lazy Theta* (compiled).

`occupied` is a 3-D bool array indexed [x, y, z] (True = blocked, e.g. VoxelGrid.occupied);
`start` and `goal` are integer index triples. Each planner returns a (k, 3) int64 array of voxel
indices from start to goal, or None when no path exists (or the expansion budget is spent).
Options (keyword only):

* `alpha` (1.0): heuristic weight, f = g + alpha * h (the paper); > 1 trades length for speed.
* `no_vertical` (False): the paper's climb restriction, no purely vertical moves or segments.
* `max_expansions` (None = unbounded): stop and return None after this many expansions.
* `direct_if_visible` (True for Theta*/Lazy Theta*, False for A*): no search at all when start
  and goal see each other; A* keeps its grid path unless asked.

Before searching, a small bounded flood fill from the goal and from the start detects a start
or goal sealed in a pocket, so the common "no path" case returns None at once.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from planner.errors import PathError
from planner.los import los_bresenham, los_supercover
from planner.search_kernels import (
    MODE_A_STAR,
    MODE_LAZY_THETA,
    MODE_THETA,
    STATUS_BUDGET,
    STATUS_FOUND,
    Workspace,
    WorkspacePool,
    flood_reaches,
    search_kernel,
)

log = logging.getLogger(__name__)

IntArray = npt.NDArray[np.int64]
METHODS = {"a_star": MODE_A_STAR, "theta": MODE_THETA, "lazy_theta": MODE_LAZY_THETA}
_FLOOD_LIMIT = 4096


@dataclass(frozen=True, slots=True, kw_only=True)
class SearchResult:
    """Outcome of one search. path: (k, 3) voxel indices start..goal, or None.

    status: "direct" (start sees goal, no search), "found", "no_path" or "budget".
    """

    method: str
    path: IntArray | None
    status: str
    expansions: int
    los_checks: int
    time_s: float

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise PathError(f"unknown search method {self.method!r}")
        if self.status not in ("direct", "found", "no_path", "budget"):
            raise PathError(f"unknown search status {self.status!r}")
        if (self.path is None) == (self.status in ("direct", "found")):
            raise PathError(f"search status {self.status} does not match its path")

    @property
    def length(self) -> float:
        """Path length in voxels (inf without a path)."""
        return math.inf if self.path is None else path_length(self.path)


def path_length(path: npt.ArrayLike) -> float:
    """Sum of the segment lengths of a (k, d) polyline."""
    p = np.asarray(path, dtype=np.float64)
    if p.shape[0] < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def _grid(occupied: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    occ = np.asarray(occupied)
    if occ.ndim != 3:
        raise PathError(f"the occupancy grid must be 3-D [x, y, z], got shape {occ.shape}")
    if occ.dtype != np.bool_:
        occ = occ.astype(np.bool_)
    return np.ascontiguousarray(occ)


def _cell(occ: npt.NDArray[np.bool_], p: npt.ArrayLike, what: str) -> tuple[int, int, int]:
    a = np.asarray(p)
    if a.shape != (3,) or not np.issubdtype(a.dtype, np.integer):
        if a.shape == (3,) and np.all(np.isfinite(a)) and np.all(a == np.round(a)):
            a = a.astype(np.int64)
        else:
            raise PathError(f"{what} must be three integer voxel indices, got {p!r}")
    x, y, z = (int(v) for v in a)
    nx, ny, nz = occ.shape
    if not (0 <= x < nx and 0 <= y < ny and 0 <= z < nz):
        raise PathError(
            f"{what} voxel ({x}, {y}, {z}) is outside the planning grid ({nx} x {ny} x {nz})"
        )
    if occ[x, y, z]:
        raise PathError(
            f"{what} voxel ({x}, {y}, {z}) is inside an obstacle, the terrain or its safety "
            "clearance"
        )
    return x, y, z


def line_of_sight(
    occupied: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike, *, method: str = "supercover"
) -> bool:
    """True when the segment between the centres of voxels a and b is free.

    method "supercover" (default) is exact and conservative: no occupied voxel may touch the
    segment, edges and corners included. "bresenham" is the paper's two-projection test, which
    can cut past occupied voxels that share only an edge or a corner with the line.
    Ends outside the grid are not in sight.
    """
    occ = _grid(occupied)
    pa = [int(v) for v in np.asarray(a).reshape(3)]
    pb = [int(v) for v in np.asarray(b).reshape(3)]
    if method == "supercover":
        return bool(los_supercover(occ, *pa, *pb))
    if method == "bresenham":
        return bool(los_bresenham(occ, *pa, *pb))
    raise PathError(f"unknown line-of-sight method {method!r} (use supercover or bresenham)")


def search(
    occupied: npt.ArrayLike,
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    method: str = "theta",
    alpha: float = 1.0,
    no_vertical: bool = False,
    max_expansions: int | None = None,
    direct_if_visible: bool | None = None,
    precheck: bool = True,
    workspace: Workspace | None = None,
) -> SearchResult:
    """Plan from start to goal and report how (expansions, line-of-sight checks, time).

    precheck: run the bounded pocket flood first (quick None for a sealed start or goal).
    workspace: reuse the search arrays of a batch (see search_kernels.Workspace); by default
    each call allocates its own.
    """
    if method not in METHODS:
        raise PathError(f"unknown search method {method!r} (use {', '.join(METHODS)})")
    if not (math.isfinite(alpha) and alpha > 0.0):
        raise PathError(f"heuristic weight alpha must be a positive number, got {alpha}")
    if max_expansions is not None and max_expansions < 1:
        raise PathError(f"max_expansions must be at least 1, got {max_expansions}")
    occ = _grid(occupied)
    s = _cell(occ, start, "start")
    g = _cell(occ, goal, "goal")
    if direct_if_visible is None:
        direct_if_visible = method != "a_star"
    t0 = time.perf_counter()

    def done(path: IntArray | None, status: str, exp: int = 0, los: int = 0) -> SearchResult:
        return SearchResult(
            method=method,
            path=path,
            status=status,
            expansions=exp,
            los_checks=los,
            time_s=time.perf_counter() - t0,
        )

    if s == g:
        return done(np.array([s], dtype=np.int64), "direct")
    vertical = s[0] == g[0] and s[1] == g[1]
    if direct_if_visible and not (no_vertical and vertical) and los_supercover(occ, *s, *g):
        return done(np.array([s, g], dtype=np.int64), "direct", los=1)
    if precheck:
        for a, b in ((g, s), (s, g)):
            if flood_reaches(occ, *a, *b, no_vertical, _FLOOD_LIMIT) == 0:
                log.info("no path: voxel %s is sealed off from %s", a, b)
                return done(None, "no_path")
    budget = 0 if max_expansions is None else int(max_expansions)
    ws = workspace if workspace is not None else Workspace(occ.shape)
    if ws.shape != occ.shape:
        raise PathError(f"workspace for a {ws.shape} grid used on a {occ.shape} grid")
    path, status, exp, los = search_kernel(
        occ,
        *s,
        *g,
        METHODS[method],
        float(alpha),
        bool(no_vertical),
        budget,
        ws.node,
        ws.next_gen(),
    )
    if status == STATUS_FOUND:
        return done(path, "found", int(exp), int(los))
    if status == STATUS_BUDGET:
        log.warning("%s gave up after %d expansions from %s to %s", method, exp, s, g)
        return done(None, "budget", int(exp), int(los))
    return done(None, "no_path", int(exp), int(los))


def a_star(
    occupied: npt.ArrayLike, start: npt.ArrayLike, goal: npt.ArrayLike, **options: Any
) -> IntArray | None:
    """26-neighbour A*; (k, 3) voxel path or None."""
    return search(occupied, start, goal, method="a_star", **options).path


def theta_star(
    occupied: npt.ArrayLike, start: npt.ArrayLike, goal: npt.ArrayLike, **options: Any
) -> IntArray | None:
    """Theta* (Daniel et al. 2010); (k, 3) voxel path or None."""
    return search(occupied, start, goal, method="theta", **options).path


def lazy_theta_star(
    occupied: npt.ArrayLike, start: npt.ArrayLike, goal: npt.ArrayLike, **options: Any
) -> IntArray | None:
    """Lazy Theta* (Nash et al. 2010); (k, 3) voxel path or None."""
    return search(occupied, start, goal, method="lazy_theta", **options).path


WINDOW_MARGIN_VOXELS = 24
WINDOW_SPAN_FRACTION = 0.15  # of the pair's horizontal span, added to the margin
SPLIT_CELLS = 8_000_000  # a box above this (a 190 MB workspace) may be split in two halves


def search_window(
    occupied: npt.NDArray[np.bool_],
    start: npt.ArrayLike,
    goal: npt.ArrayLike,
    *,
    method: str = "theta",
    margin_voxels: int = WINDOW_MARGIN_VOXELS,
    max_window_cells: int = 40_000_000,
    pool: WorkspacePool | None = None,
    split_span_voxels: int = 1_000_000,
    **options: Any,
) -> SearchResult:
    """`search` in a box of the grid around start and goal, with a workspace of the box's
    size: memory follows the leg, not the field. The box grows by a margin of margin_voxels
    plus WINDOW_SPAN_FRACTION of the pair's horizontal span and holds the layers that have a
    free voxel in it; when no path is found inside it, it doubles until it holds the whole
    grid or max_window_cells (then the last result stands: a path that leaves so wide a box
    is not worth flying). pool: one buffer reused by every window of a batch.

    A pair further apart than split_span_voxels whose box would exceed SPLIT_CELLS is
    searched in two halves through the free voxel nearest the middle of its straight line,
    so that a long diagonal leg does not need the box of the whole field (the caller
    string-pulls the corner away; measured on 10 ha: +0.2 % mean, +2.3 % worst leg)."""
    occ = _grid(occupied)
    s = np.asarray(_cell(occ, start, "start"), dtype=np.int64)
    g = np.asarray(_cell(occ, goal, "goal"), dtype=np.int64)
    shape = np.array(occ.shape[:2], dtype=np.int64)
    span = float(np.abs(s[:2] - g[:2]).max())
    margin = int(margin_voxels + WINDOW_SPAN_FRACTION * span)
    pool = pool if pool is not None else WorkspacePool()
    box = (np.minimum(np.maximum(s[:2], g[:2]) + margin + 1, shape)
           - np.maximum(np.minimum(s[:2], g[:2]) - margin, 0)).prod() * occ.shape[2]  # fmt: skip
    if span > split_span_voxels and box > SPLIT_CELLS:
        halves = _split_search(occ, s, g, method, margin_voxels, max_window_cells, pool,
                               split_span_voxels, options)  # fmt: skip
        if halves is not None:
            return halves
    while True:
        lo = np.maximum(np.minimum(s[:2], g[:2]) - margin, 0)
        hi = np.minimum(np.maximum(s[:2], g[:2]) + margin + 1, shape)
        whole = bool((lo == 0).all() and (hi == shape).all())
        box = occ[lo[0] : hi[0], lo[1] : hi[1], :]
        layers = np.flatnonzero(~box.all(axis=(0, 1)))  # all-solid layers cannot matter
        z0, z1 = int(layers[0]), int(layers[-1]) + 1
        sub = np.ascontiguousarray(box[:, :, z0:z1])
        offset = np.array([lo[0], lo[1], z0], dtype=np.int64)
        res = search(
            sub, s - offset, g - offset, method=method, workspace=pool.for_shape(sub.shape),
            **options,
        )  # fmt: skip
        if res.path is not None:
            return SearchResult(
                method=res.method,
                path=res.path + offset,
                status=res.status,
                expansions=res.expansions,
                los_checks=res.los_checks,
                time_s=res.time_s,
            )
        grown = (hi - lo + 2 * margin).prod() * occ.shape[2]
        if whole or res.status == "budget" or grown > max_window_cells:
            return res
        margin *= 2


def _split_search(
    occ: npt.NDArray[np.bool_],
    s: IntArray,
    g: IntArray,
    method: str,
    margin_voxels: int,
    max_window_cells: int,
    pool: WorkspacePool,
    split_span_voxels: int,
    options: dict[str, Any],
) -> SearchResult | None:
    """search_window from s to g through a free voxel near the middle, or None."""
    mid = np.rint((s + g) / 2.0).astype(np.int64)
    free = np.flatnonzero(~occ[mid[0], mid[1], :])
    if free.size == 0:
        return None
    mid[2] = free[np.argmin(np.abs(free - mid[2]))]  # the nearest free height in that column
    if (mid == s).all() or (mid == g).all():
        return None
    parts = []
    for a, b in ((s, mid), (mid, g)):
        res = search_window(occ, a, b, method=method, margin_voxels=margin_voxels,
                            max_window_cells=max_window_cells, pool=pool,
                            split_span_voxels=split_span_voxels, **options)  # fmt: skip
        if res.path is None:
            return None
        parts.append(res)
    first, second = parts
    assert first.path is not None and second.path is not None
    return SearchResult(
        method=first.method,
        path=np.vstack([first.path, second.path[1:]]),
        status="found",
        expansions=first.expansions + second.expansions,
        los_checks=first.los_checks + second.los_checks,
        time_s=first.time_s + second.time_s,
    )
