"""From a voxel path to flyable ENU waypoints, checked against the terrain itself.

plan_leg(grid, start_enu, goal_enu, terrain=..., obstacles=...) does the whole job for one leg:
no search when the exact end points see each other through the grid; otherwise Theta* (or the
method asked for) between their voxels, the exact end points re-attached, string pulling through
the grid, collinear points dropped; then flyable_path: points lifted where a segment dips into
the clearance of the real terrain (the grid measures clearance from voxel centres, so a segment
can cut a corner by up to about half a voxel), long segments split, and every final segment
checked by dense sampling of terrain.height_at and the obstacle footprints (not the grid). A leg
that still fails the check raises PathError naming the segment and the shortfall.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from planner.errors import PathError, UnreachableTargetError
from planner.geo import FloatArray, GeoOrigin, enu_to_geodetic
from planner.los import segment_free
from planner.obstacles import Obstacle, Obstacles
from planner.search import IntArray, search
from planner.terrain import Terrain
from planner.voxels import VoxelGrid

DEFAULT_MAX_SEGMENT_M = 30.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Leg:
    """One flight leg. points_enu: (k, 3), k >= 2, from start to goal; direct when no search
    was needed; expansions of the search that made it (0 when direct)."""

    points_enu: FloatArray
    length_m: float
    direct: bool
    expansions: int = 0

    def __post_init__(self) -> None:
        pts = np.asarray(self.points_enu, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
            raise PathError(f"a leg needs (k >= 2, 3) points, got shape {pts.shape}")
        if not np.isfinite(pts).all():
            raise PathError("a leg has non-finite coordinates")
        pts.setflags(write=False)
        object.__setattr__(self, "points_enu", pts)

    def geodetic(self, origin: GeoOrigin) -> FloatArray:
        """(k, 3) latitude (deg), longitude (deg), altitude (m, same datum as origin.alt_m)."""
        lat, lon, alt = enu_to_geodetic(origin, self.points_enu)
        return np.stack([lat, lon, alt], axis=-1)


def polyline_length(points: npt.ArrayLike) -> float:
    p = np.asarray(points, dtype=np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0


@njit(cache=True)
def _keep_mask(p: FloatArray, tol: float) -> npt.NDArray[np.bool_]:
    n = p.shape[0]
    keep = np.zeros(n, np.bool_)
    keep[0] = True
    keep[n - 1] = True
    last = 0
    for i in range(1, n - 1):
        ax = p[i, 0] - p[last, 0]
        ay = p[i, 1] - p[last, 1]
        az = p[i, 2] - p[last, 2]
        if ax * ax + ay * ay + az * az <= tol * tol:
            continue  # a repeated point
        cx = p[i + 1, 0] - p[last, 0]
        cy = p[i + 1, 1] - p[last, 1]
        cz = p[i + 1, 2] - p[last, 2]
        cc = cx * cx + cy * cy + cz * cz
        if cc > 0.0:
            # Distance of point i from the line last -> i+1, and where it falls along it.
            kx = ay * cz - az * cy
            ky = az * cx - ax * cz
            kz = ax * cy - ay * cx
            off2 = (kx * kx + ky * ky + kz * kz) / cc
            along = (ax * cx + ay * cy + az * cz) / cc
            if off2 <= tol * tol and 0.0 <= along <= 1.0:
                continue
        keep[i] = True
        last = i
    return keep


def drop_collinear(points: npt.ArrayLike, *, tol_m: float = 1e-6) -> FloatArray:
    """Remove interior points within tol_m of the line through their kept neighbours, and
    repeated points. (k, 3) -> (k', 3) with the same ends."""
    p = np.ascontiguousarray(points, dtype=np.float64)
    if len(p) <= 2:
        return p.copy()
    keep: npt.NDArray[np.bool_] = _keep_mask(p, float(tol_m))
    return p[keep]


def split_long_segments(points: npt.ArrayLike, max_segment_m: float) -> FloatArray:
    """Insert evenly spaced points so no segment is longer than max_segment_m."""
    if not max_segment_m > 0:
        raise PathError(f"maximum segment length must be positive, got {max_segment_m}")
    p = np.asarray(points, dtype=np.float64)
    out = [p[0]]
    for a, b in itertools.pairwise(p):
        n = max(1, math.ceil(float(np.linalg.norm(b - a)) / max_segment_m - 1e-9))
        for k in range(1, n + 1):
            out.append(a + (b - a) * (k / n))
    return np.array(out)


def _free(grid: VoxelGrid, a_enu: FloatArray, b_enu: FloatArray) -> bool:
    pa = grid.to_index_coords(a_enu)
    pb = grid.to_index_coords(b_enu)
    return bool(segment_free(grid.occupied, *pa, *pb))


def string_pull(grid: VoxelGrid, points: npt.ArrayLike) -> FloatArray:
    """Greedy shortcut: from each kept point jump to the farthest later point in sight."""
    p = np.asarray(points, dtype=np.float64)
    out = [p[0]]
    i = 0
    while i < len(p) - 1:
        j = len(p) - 1
        while j > i + 1 and not _free(grid, p[i], p[j]):
            j -= 1
        out.append(p[j])
        i = j
    return np.array(out)


def _ring(clearance_h_m: float) -> tuple[FloatArray, FloatArray]:
    """Horizontal offsets (m, 2) sampling the clearance disc and their radii (m,)."""
    offs = [np.zeros(2)]
    if clearance_h_m > 0:
        for frac, count in ((0.5, 8), (1.0, 16)):
            ang = np.linspace(0.0, 2 * math.pi, count, endpoint=False)
            r = frac * clearance_h_m
            offs.extend(np.stack([r * np.cos(ang), r * np.sin(ang)], axis=-1))
    o = np.array(offs)
    return o, np.hypot(o[:, 0], o[:, 1])


class ClearanceProbe:
    """Vertical margin of segments above the clearance the terrain and obstacles demand."""

    def __init__(
        self,
        terrain: Terrain,
        obstacles: Obstacles | None,
        clearance_h_m: float,
        clearance_v_m: float,
        step_m: float | None,
    ) -> None:
        self.terrain = terrain
        self.items = obstacles.items if obstacles is not None else ()
        self.ch = clearance_h_m
        self.cv = clearance_v_m
        self.step = step_m if step_m is not None else min(0.25, terrain.cell_m / 2)
        self.offs, radii = _ring(clearance_h_m)
        self.need = (
            clearance_v_m * np.sqrt(np.clip(1.0 - (radii / clearance_h_m) ** 2, 0.0, 1.0))
            if clearance_h_m > 0
            else np.full(radii.shape, clearance_v_m)
        )
        self.roofs: dict[int, float] = {}
        self.boxes = np.array([item.bbox() for item in self.items], dtype=np.float64).reshape(-1, 4)

    def same_as(
        self,
        terrain: Terrain,
        obstacles: Obstacles | None,
        clearance_h_m: float,
        clearance_v_m: float,
        step_m: float | None,
    ) -> bool:
        items = obstacles.items if obstacles is not None else ()
        step = step_m if step_m is not None else min(0.25, terrain.cell_m / 2)
        return (
            terrain is self.terrain
            and len(items) == len(self.items)
            and all(a is b for a, b in zip(items, self.items, strict=True))
            and (clearance_h_m, clearance_v_m, step) == (self.ch, self.cv, self.step)
        )

    def segment(self, a: FloatArray, b: FloatArray) -> tuple[float, FloatArray]:
        """(smallest margin (m), the sample (3,) where it occurs) along the segment a-b."""
        n = max(2, math.ceil(float(np.linalg.norm(b - a)) / self.step) + 1)
        q = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]  # (n, 3)
        ground = self.terrain.height_at(q[:, None, :2] + self.offs[None, :, :])  # (n, m)
        if np.isnan(ground).any():
            raise PathError(
                f"the leg passes where the terrain has no data (near E {q[0, 0]:.1f} m, "
                f"N {q[0, 1]:.1f} m)"
            )
        margin = (q[:, 2:3] - ground - self.need[None, :]).min(axis=1)
        r = self.ch
        lo = np.minimum(a[:2], b[:2]) - r
        hi = np.maximum(a[:2], b[:2]) + r
        bx = self.boxes
        touching = np.nonzero(
            (bx[:, 0] <= hi[0]) & (bx[:, 2] >= lo[0]) & (bx[:, 1] <= hi[1]) & (bx[:, 3] >= lo[1])
        )[0]
        for k in touching:
            item = self.items[int(k)]
            nearest, d = item.nearest(q[:, :2])
            near = d < r if r > 0 else d <= 0.0
            if not near.any():
                continue
            d = d[near]
            frac = np.sqrt(np.clip(1.0 - (d / r) ** 2, 0.0, 1.0)) if r > 0 else np.ones_like(d)
            top = _obstacle_top(item, self.terrain, q[near, :2], nearest[near], self.roofs)
            margin[near] = np.minimum(margin[near], q[near, 2] - top - self.cv * frac)
        worst = int(np.argmin(margin))
        return float(margin[worst]), q[worst]


def _probe(
    terrain: Terrain,
    obstacles: Obstacles | None,
    clearance_h_m: float,
    clearance_v_m: float,
    step_m: float | None,
    reuse: ClearanceProbe | None,
) -> ClearanceProbe:
    if reuse is not None and reuse.same_as(
        terrain, obstacles, clearance_h_m, clearance_v_m, step_m
    ):
        return reuse
    return ClearanceProbe(terrain, obstacles, clearance_h_m, clearance_v_m, step_m)


def check_clearance(
    points_enu: npt.ArrayLike,
    terrain: Terrain,
    obstacles: Obstacles | None = None,
    *,
    clearance_h_m: float,
    clearance_v_m: float,
    step_m: float | None = None,
    tol_m: float = 1e-3,
    reuse: ClearanceProbe | None = None,
) -> float:
    """Check every segment of a polyline against the terrain and obstacle footprints.

    Samples each segment every step_m (default: half the DEM cell, at most 0.25 m); at each
    sample the ground is read on a disc of radius clearance_h_m; a ground point at horizontal
    distance r must lie at least clearance_v_m * sqrt(1 - (r / clearance_h_m)^2) below the
    sample (the clearance ellipsoid). An obstacle at horizontal distance d < clearance_h_m
    counts with its top at its nearest footprint point (ground there + height; flat roofs:
    highest ground under the footprint + height). Returns the smallest vertical margin above the
    required clearance (m); raises PathError when a segment is more than tol_m too close.
    """
    p = np.asarray(points_enu, dtype=np.float64)
    probe = _probe(terrain, obstacles, clearance_h_m, clearance_v_m, step_m, reuse)
    worst = math.inf
    for s, (a, b) in enumerate(itertools.pairwise(p)):
        low, at = probe.segment(a, b)
        worst = min(worst, low)
        if low < -tol_m:
            raise PathError(
                f"segment {s + 1} of the leg comes {-low:.2f} m too close to the terrain or an "
                f"obstacle near E {at[0]:.1f} m, N {at[1]:.1f} m, up {at[2]:.1f} m"
            )
    return worst


def lift_to_clearance(
    points_enu: npt.ArrayLike,
    terrain: Terrain,
    obstacles: Obstacles | None = None,
    *,
    clearance_h_m: float,
    clearance_v_m: float,
    step_m: float | None = None,
    spare_m: float = 0.05,
    max_inserts: int = 64,
    reuse: ClearanceProbe | None = None,
) -> FloatArray:
    """Insert lifted points where a segment dips into the clearance (k, 3) -> (k', 3).

    The worst sample of a failing segment becomes a new waypoint raised by the deficit plus
    spare_m. Everything solid is a height field, so lifting part of a path never brings it
    closer to anything; the end points are never moved. Segments that pass are kept as they
    are. Stops after max_inserts insertions (check_clearance then reports what is left).
    """
    probe = _probe(terrain, obstacles, clearance_h_m, clearance_v_m, step_m, reuse)
    return _lift(np.asarray(points_enu, dtype=np.float64), probe, spare_m, max_inserts)[0]


def _lift(
    points_enu: FloatArray, probe: ClearanceProbe, spare_m: float, max_inserts: int
) -> tuple[FloatArray, bool]:
    """lift_to_clearance with its probe; also says whether every segment passed."""
    p = [np.asarray(x, dtype=np.float64) for x in points_enu]
    inserts = 0
    i = 0
    while i < len(p) - 1 and inserts < max_inserts:
        low, at = probe.segment(p[i], p[i + 1])
        if low >= 0.0:
            i += 1
            continue
        lifted = at.copy()
        lifted[2] += -low + spare_m
        p.insert(i + 1, lifted)
        inserts += 1
    return np.array(p), i >= len(p) - 1


def _obstacle_top(
    item: Obstacle, terrain: Terrain, xy: FloatArray, nearest: FloatArray, roofs: dict[int, float]
) -> FloatArray:
    """(n,) top (ENU up) of an obstacle at its footprint point nearest (n, 2) to each xy."""
    if item.flat_roof:
        key = id(item)
        if key not in roofs:
            x0, y0, x1, y1 = item.bbox()
            step = min(0.25, terrain.cell_m / 2)
            xs = np.arange(x0, x1 + step, step)
            ys = np.arange(y0, y1 + step, step)
            mask = item.footprint_mask(xs, ys)
            gx, gy = np.meshgrid(xs, ys)
            under = terrain.height_at(np.stack([gx, gy], axis=-1))[mask]
            roofs[key] = (
                float(np.nanmax(under)) if under.size else float(np.nanmax(terrain.height_at(xy)))
            )
        return np.full(len(xy), roofs[key] + item.height_m)
    ground = terrain.height_at(nearest)
    ground = np.where(np.isnan(ground), terrain.height_at(xy), ground)
    return ground + item.height_m


def voxel_path_to_enu(grid: VoxelGrid, path: npt.ArrayLike) -> FloatArray:
    """(k, 3) voxel indices -> (k, 3) ENU voxel centres."""
    return grid.centre_of(np.asarray(path, dtype=np.int64))


def attach_ends(
    grid: VoxelGrid, centres: FloatArray, start_enu: FloatArray, goal_enu: FloatArray
) -> FloatArray:
    """Put the exact end points on a path through voxel centres: replace the end centres when
    the exact point sees the next one, else prepend / append it."""
    pts = [np.asarray(start_enu, dtype=np.float64)]
    inner = list(centres)
    if len(inner) >= 2 and _free(grid, pts[0], inner[1]):
        inner = inner[1:]
    goal = np.asarray(goal_enu, dtype=np.float64)
    if len(inner) >= 2 and _free(grid, inner[-2], goal):
        inner = inner[:-1]
    return np.array([*pts, *inner, goal])


def plan_leg(
    grid: VoxelGrid,
    start_enu: npt.ArrayLike,
    goal_enu: npt.ArrayLike,
    *,
    terrain: Terrain | None = None,
    obstacles: Obstacles | None = None,
    method: str = "theta",
    max_segment_m: float = DEFAULT_MAX_SEGMENT_M,
    name: str = "",
    **options: Any,
) -> Leg:
    """Plan one leg from start_enu (3,) to goal_enu (3,); options go to planner.search.search.

    With terrain given, every final segment is checked against it (and the obstacles).
    Raises PathError when an end point is blocked or outside the grid, UnreachableTargetError
    when no path exists.
    """
    a = np.asarray(start_enu, dtype=np.float64).reshape(3)
    b = np.asarray(goal_enu, dtype=np.float64).reshape(3)
    label = f" to {name}" if name else ""
    for what, pt in (("start", a), ("goal", b)):
        if not bool(grid.is_free(pt)):
            raise PathError(
                f"leg{label}: the {what} point (E {pt[0]:.1f}, N {pt[1]:.1f}, up {pt[2]:.1f} m) "
                "is outside the planning grid or within the safety clearance of the terrain or "
                "an obstacle"
            )
    expansions = 0
    if _free(grid, a, b):
        pts = np.array([a, b])
        direct = True
    else:
        ia, ib = grid.index_of(a), grid.index_of(b)
        joined = grid.same_component(ia, ib)
        if joined is False:
            raise UnreachableTargetError(
                f"leg{label}: no path exists between E {a[0]:.1f}, N {a[1]:.1f} and "
                f"E {b[0]:.1f}, N {b[1]:.1f} keeping the safety clearance (sealed off)"
            )
        res = search(grid.occupied, ia, ib, method=method, precheck=joined is None, **options)
        if res.path is None:
            why = "the search budget ran out" if res.status == "budget" else "no path exists"
            raise UnreachableTargetError(
                f"leg{label}: {why} between E {a[0]:.1f}, N {a[1]:.1f} and "
                f"E {b[0]:.1f}, N {b[1]:.1f} keeping the safety clearance"
            )
        expansions = res.expansions
        path: IntArray = res.path
        pts = string_pull(grid, attach_ends(grid, voxel_path_to_enu(grid, path), a, b))
        direct = False
    if terrain is not None:
        pts = flyable_path(
            pts, terrain=terrain, grid=grid, obstacles=obstacles, max_segment_m=max_segment_m
        )
    else:
        pts = split_long_segments(drop_collinear(pts), max_segment_m)
    return Leg(points_enu=pts, length_m=polyline_length(pts), direct=direct, expansions=expansions)


def flyable_path(
    path_enu: npt.ArrayLike,
    *,
    terrain: Terrain,
    grid: VoxelGrid | None = None,
    obstacles: Obstacles | None = None,
    clearance_m: float | None = None,
    clearance_h_m: float | None = None,
    clearance_v_m: float | None = None,
    max_segment_m: float = DEFAULT_MAX_SEGMENT_M,
    reuse: ClearanceProbe | None = None,
) -> FloatArray:
    """A planned ENU polyline (k, 3) -> the waypoints to fly (k', 3): collinear points dropped,
    points lifted where a segment dips into the clearance of the real terrain (the grid is
    coarser than the DEM), segments split to max_segment_m, every segment checked against the
    terrain and obstacles.

    Clearances default to clearance_m, else to the grid's; PathError when a segment is unsafe.
    reuse: a ClearanceProbe of the same terrain, obstacles and clearances, kept across the legs
    of a route (it caches the obstacles' boxes and roofs).
    """
    ch = clearance_h_m if clearance_h_m is not None else clearance_m
    cv = clearance_v_m if clearance_v_m is not None else clearance_m
    if ch is None:
        ch = grid.clearance_h_m if grid is not None else 0.0
    if cv is None:
        cv = grid.clearance_v_m if grid is not None else 0.0
    p = np.asarray(path_enu, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise PathError(f"a path needs (k >= 2, 3) ENU points, got shape {p.shape}")
    pts = drop_collinear(p)
    probe = _probe(terrain, obstacles, ch, cv, None, reuse)
    pts, passed = _lift(pts, probe, 0.05, 64)
    if not passed:  # out of insertions: say where it is still too close
        check_clearance(pts, terrain, obstacles, clearance_h_m=ch, clearance_v_m=cv, reuse=probe)
    # every segment passed; dropping collinear points and splitting keep the same lines
    pts = split_long_segments(drop_collinear(pts), max_segment_m)
    return pts
