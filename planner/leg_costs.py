"""Obstacle-aware cost matrix: flight path lengths between all pairs of n points.

For every pair, the straight segment between the exact points is tried first (one compiled
batch of conservative line-of-sight checks); only pairs that do not see each other are searched
(Theta* by default) between their voxels, and the search result is string-pulled through the
grid with the exact end points attached. Paths are symmetric: j -> i is i -> j reversed.

Unreachable pairs get an infinite length; a point inside the clearance or outside the grid is
a PathError naming it. Free-space components (VoxelGrid.components: scipy.ndimage.label,
26-connected, on grids up to voxels.LABEL_MAX_CELLS) are computed first, so points in
different components are known unreachable without searching.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from planner.errors import PathError
from planner.geo import FloatArray
from planner.los import axis_start, segment_free, segments_free_pairs
from planner.paths import attach_ends, drop_collinear, polyline_length, string_pull
from planner.search import search, search_window
from planner.search_kernels import Workspace, WorkspacePool
from planner.voxels import VoxelGrid

log = logging.getLogger(__name__)

PLANE_TOLERANCE = 0.02


@njit(cache=True)
def plane_path(floor_k: np.ndarray, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Shortest path from p to q (index coordinates, (3,)) in their vertical plane, above the
    occupied floor of every column the plane crosses: the upper convex hull of the floor
    profile. floor_k (nx, ny): first voxel above each column's occupied floor. Returns (k, 3)
    vertices in index coordinates, or an empty array when the plane leaves the grid or is
    vertical. Columns touched only at an edge or a corner count (conservative)."""
    nx, ny = floor_k.shape
    eps = 1e-7
    d = np.array([q[0] - p[0], q[1] - p[1]])
    if abs(d[0]) < 1e-12 and abs(d[1]) < 1e-12:
        return np.zeros((0, 3))
    # Profile points (t, z): each touched column contributes its floor top at entry and exit.
    ts = np.empty(64)
    zs = np.empty(64)
    n = 0
    idx = np.zeros(2, np.int64)
    step = np.zeros(2, np.int64)
    tmax = np.full(2, np.inf)
    tdelta = np.full(2, np.inf)
    dual = np.zeros(2, np.int64)
    for a in range(2):
        idx[a], step[a], tmax[a], tdelta[a], dual[a] = axis_start(p[a], d[a], eps)
    t_in = 0.0
    while True:
        t = min(tmax[0], tmax[1])
        t_out = min(t, 1.0)
        tied0 = tmax[0] <= t + 1e-9
        tied1 = tmax[1] <= t + 1e-9
        # The current column (both sides when on a face), then the corner neighbours.
        for sub in range(8):
            ox = sub & 1
            oy = (sub >> 1) & 1
            cx = (sub >> 2) & 1
            if cx and not (t <= 1.0 + 1e-9 and tied0 and tied1):
                continue
            if (ox and not dual[0]) or (oy and not dual[1]):
                continue
            i = idx[0] + ox
            j = idx[1] + oy
            t0 = t_in
            t1 = t_out
            if cx:  # corner crossing: the two side columns are touched at a single point
                for side in range(2):
                    ii = i + (step[0] if side == 0 else 0)
                    jj = j + (step[1] if side == 1 else 0)
                    if ii < 0 or jj < 0 or ii >= nx or jj >= ny:
                        return np.zeros((0, 3))
                    if n + 2 > ts.size:
                        ts = np.concatenate((ts, np.empty(ts.size)))
                        zs = np.concatenate((zs, np.empty(zs.size)))
                    ts[n] = t_out
                    zs[n] = floor_k[ii, jj] - 0.5 + 1e-6
                    n += 1
                continue
            if i < 0 or j < 0 or i >= nx or j >= ny:
                return np.zeros((0, 3))
            if n + 2 > ts.size:
                ts = np.concatenate((ts, np.empty(ts.size)))
                zs = np.concatenate((zs, np.empty(zs.size)))
            z = floor_k[i, j] - 0.5 + 1e-6
            ts[n] = t0
            zs[n] = z
            ts[n + 1] = t1
            zs[n + 1] = z
            n += 2
        if t > 1.0 + 1e-9:
            break
        for a in range(2):
            if tmax[a] <= t + 1e-9:
                idx[a] += step[a]
                tmax[a] += tdelta[a]
        t_in = t
    # Upper convex hull of p, the profile and q in the (t * horizontal length, z) plane.
    length_h = np.hypot(d[0], d[1])
    hs = np.empty(n + 2)
    hz = np.empty(n + 2)
    m = 0
    for k in range(n + 2):
        if k == 0:
            s_k = 0.0
            z_k = p[2]
        elif k == n + 1:
            s_k = length_h
            z_k = q[2]
        else:
            s_k = ts[k - 1] * length_h
            z_k = zs[k - 1]
            if z_k <= -0.5 + 2e-6:
                continue  # nothing occupied below this column inside the grid
        while m >= 2:
            cross = (hs[m - 1] - hs[m - 2]) * (z_k - hz[m - 2]) - (hz[m - 1] - hz[m - 2]) * (
                s_k - hs[m - 2]
            )
            if cross >= 0.0:
                m -= 1
            else:
                break
        hs[m] = s_k
        hz[m] = z_k
        m += 1
    out = np.empty((m, 3))
    for k in range(m):
        t = hs[k] / length_h
        out[k, 0] = p[0] + t * d[0]
        out[k, 1] = p[1] + t * d[1]
        out[k, 2] = hz[k]
    out[0, 2] = p[2]
    out[m - 1, 2] = q[2]
    return out


@dataclass(frozen=True, slots=True, kw_only=True)
class LegCosts:
    """lengths_m: (n, n) symmetric path lengths (m), 0 on the diagonal, inf where no path;
    direct: (n, n) True where the two points see each other; paths_enu: for i < j the (k, 3)
    ENU polyline from point i to point j (None when unreachable)."""

    points_enu: FloatArray
    lengths_m: FloatArray
    direct: npt.NDArray[np.bool_]
    paths_enu: dict[tuple[int, int], FloatArray | None]
    searches: int
    expansions: int
    plane_pairs: int = 0
    time_s: float

    def __post_init__(self) -> None:
        n = len(self.points_enu)
        if self.lengths_m.shape != (n, n) or self.direct.shape != (n, n):
            raise PathError(f"cost matrix must be {n} x {n}, got {self.lengths_m.shape}")
        if np.isnan(self.lengths_m).any():
            raise PathError("cost matrix has NaN lengths")

    @property
    def n(self) -> int:
        return len(self.points_enu)

    def path(self, i: int, j: int) -> FloatArray:
        """(k, 3) ENU polyline from point i to point j. PathError when unreachable."""
        if i == j:
            return self.points_enu[[i, i]]
        p = self.paths_enu[(min(i, j), max(i, j))]
        if p is None:
            raise PathError(f"no safe path between point {i} and point {j}")
        return p if i < j else p[::-1].copy()

    def unreachable_from(self, i: int) -> list[int]:
        """Indices of the points with no path from point i."""
        return [int(j) for j in np.nonzero(~np.isfinite(self.lengths_m[i]))[0]]


def _components(grid: VoxelGrid, idx: npt.NDArray[np.int64]) -> npt.NDArray[np.int64] | None:
    labels = grid.components()
    if labels is None:
        return None
    return np.asarray(labels[idx[:, 0], idx[:, 1], idx[:, 2]], dtype=np.int64)


def _floors(grid: VoxelGrid) -> npt.NDArray[np.int64]:
    """(nx, ny) index of the first free voxel above each column's occupied floor (nz if none)."""
    free = ~grid.occupied
    first = np.argmax(free, axis=2)
    return np.where(free.any(axis=2), first, grid.shape[2]).astype(np.int64)


def _plane_candidate(
    grid: VoxelGrid, floor_k: npt.NDArray[np.int64], a: FloatArray, b: FloatArray
) -> FloatArray | None:
    """The vertical-plane path from a to b (ENU), verified segment by segment in the grid."""
    pa = grid.to_index_coords(a)
    pb = grid.to_index_coords(b)
    hull = plane_path(floor_k, pa, pb)
    if len(hull) < 2:
        return None
    for u, w in itertools.pairwise(hull):
        if not segment_free(grid.occupied, *u, *w):
            return None  # e.g. it would cross the ceiling or an overhang
    out = grid.origin_enu + hull * grid.voxel_m
    out[0] = a
    out[-1] = b
    return drop_collinear(out)


@dataclass(frozen=True, slots=True)
class BlockedLeg:
    """The exact path of a pair that does not see each other (None when there is none).
    by_plane: taken over the vertical plane without searching."""

    path: FloatArray | None
    searched: int
    expansions: int
    by_plane: bool
    status: str

    @property
    def length_m(self) -> float:
        return math.inf if self.path is None else polyline_length(self.path)


def blocked_leg(
    grid: VoxelGrid,
    floor_k: npt.NDArray[np.int64],
    a: FloatArray,
    b: FloatArray,
    a_idx: npt.NDArray[np.int64],
    b_idx: npt.NDArray[np.int64],
    *,
    method: str,
    plane_tolerance: float,
    workspace: Workspace | None,
    precheck: bool,
    may_search: bool = True,
    pool: WorkspacePool | None = None,
    **options: Any,
) -> BlockedLeg | None:
    """The path from a to b (ENU; voxels a_idx, b_idx), which do not see each other: the
    vertical-plane path when it is within plane_tolerance of straight, else the shorter of it
    and the searched path (string-pulled, exact ends). workspace None searches a window of the
    grid around the pair (planner.search_window, its buffers lent by pool), for grids too big
    for a whole workspace.
    may_search=False: None where a search would be needed."""
    plane = _plane_candidate(grid, floor_k, a, b)
    straight = float(np.linalg.norm(b - a))
    if plane is not None and polyline_length(plane) <= (1 + plane_tolerance) * straight:
        return BlockedLeg(plane, 0, 0, True, "plane")
    if (a_idx == b_idx).all():
        return BlockedLeg(np.array([a, b]), 0, 0, False, "same voxel")
    if not may_search:
        return None
    if workspace is None:
        res = search_window(
            grid.occupied, a_idx, b_idx, method=method, precheck=precheck, pool=pool, **options
        )
    else:
        res = search(
            grid.occupied,
            a_idx,
            b_idx,
            method=method,
            workspace=workspace,
            precheck=precheck,
            **options,
        )
    if res.path is None:
        return BlockedLeg(plane, 1, res.expansions, False, res.status)
    centres = grid.centre_of(res.path)
    found = drop_collinear(string_pull(grid, attach_ends(grid, centres, a, b)))
    if plane is not None and polyline_length(plane) <= polyline_length(found):
        return BlockedLeg(plane, 1, res.expansions, False, "plane")
    return BlockedLeg(found, 1, res.expansions, False, res.status)


def checked_points(
    grid: VoxelGrid,
    points_enu: npt.ArrayLike,
    names: Sequence[str] | None,
    plane_tolerance: float,
) -> tuple[FloatArray, list[str]]:
    """The points (n, 3) as floats and their names, or a PathError naming what is wrong: a
    bad tolerance, a bad shape, points outside the grid or inside the clearance."""
    if not (math.isfinite(plane_tolerance) and plane_tolerance >= 0):
        raise PathError(f"plane_tolerance must be >= 0, got {plane_tolerance}")
    pts = np.asarray(points_enu, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
        raise PathError(f"points must be finite (n, 3) ENU coordinates, got shape {pts.shape}")
    labels = list(names) if names is not None else [f"point {i}" for i in range(len(pts))]
    free = grid.is_free(pts)
    if not free.all():
        bad = [labels[int(i)] for i in np.nonzero(~free)[0]]
        raise PathError(
            f"{', '.join(bad[:5])} {'is' if len(bad) == 1 else 'are'} outside the planning grid "
            "or within the safety clearance of the terrain or an obstacle"
        )
    return pts, labels


def leg_cost_matrix(
    grid: VoxelGrid,
    points_enu: npt.ArrayLike,
    *,
    method: str = "theta",
    names: Sequence[str] | None = None,
    plane_tolerance: float = PLANE_TOLERANCE,
    **options: Any,
) -> LegCosts:
    """Path lengths (m) and paths between all pairs of points_enu (n, 3).

    method and options (alpha, no_vertical, max_expansions) go to planner.search.search.
    A pair out of sight first gets its vertical-plane path (straight over what blocks it,
    exact in that plane); when that is within plane_tolerance (relative) of the straight
    distance, no 3-D detour can save more, and the pair is not searched. Otherwise the shorter
    of the searched and the vertical-plane path is kept. plane_tolerance=0 searches them all.
    """
    t0 = time.perf_counter()
    pts, labels = checked_points(grid, points_enu, names, plane_tolerance)
    n = len(pts)
    lengths = np.zeros((n, n))
    direct = np.zeros((n, n), dtype=bool)
    paths: dict[tuple[int, int], FloatArray | None] = {}
    iu, ju = np.triu_indices(n, k=1)
    pairs = np.stack([iu, ju], axis=1).astype(np.int64)
    visible = segments_free_pairs(grid.occupied, grid.to_index_coords(pts), pairs)
    for i, j, v in zip(iu, ju, visible, strict=True):
        if v:
            d = float(np.linalg.norm(pts[j] - pts[i]))
            lengths[i, j] = lengths[j, i] = d
            direct[i, j] = direct[j, i] = True
            paths[(int(i), int(j))] = pts[[i, j]]
    idx = grid.index_of(pts)
    comp = _components(grid, idx) if not visible.all() else None
    searches = 0
    expansions = 0
    scale = grid.voxel_m
    ws = Workspace(grid.shape) if not visible.all() else None
    floor_k = _floors(grid) if not visible.all() else None
    planes = 0
    for i, j, v in zip(iu, ju, visible, strict=True):
        if v:
            continue
        key = (int(i), int(j))
        if comp is not None and comp[i] != comp[j]:
            lengths[i, j] = lengths[j, i] = math.inf
            paths[key] = None
            continue
        assert floor_k is not None and ws is not None
        leg = blocked_leg(
            grid,
            floor_k,
            pts[i],
            pts[j],
            idx[i],
            idx[j],
            method=method,
            plane_tolerance=plane_tolerance,
            workspace=ws,
            precheck=comp is None,
            **options,
        )
        assert leg is not None  # it searches
        searches += leg.searched
        expansions += leg.expansions
        planes += leg.by_plane
        if leg.path is None:
            log.info("no path between %s and %s (%s)", labels[key[0]], labels[key[1]], leg.status)
        paths[key] = leg.path
        lengths[i, j] = lengths[j, i] = leg.length_m
    log.info(
        "cost matrix %d x %d: %d direct pairs, %d over the vertical plane, %d searches "
        "(%d expansions) in %.2f s (voxel %.2f m)",
        n,
        n,
        int(visible.sum()),
        planes,
        searches,
        expansions,
        time.perf_counter() - t0,
        scale,
    )
    return LegCosts(
        points_enu=pts,
        lengths_m=lengths,
        direct=direct,
        paths_enu=paths,
        searches=searches,
        plane_pairs=planes,
        expansions=expansions,
        time_s=time.perf_counter() - t0,
    )


leg_costs = leg_cost_matrix
