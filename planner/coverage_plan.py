"""plan_coverage: a field polygon -> a Route that sprays it lane by lane (the paper's V-A grid).

Boustrophedon lanes (planner.coverage) are flown at the spray height above the ground,
following the terrain: each lane is sampled every `lane_step_m`, samples inside the clearance of
an obstacle (a wall across the field) are left out, and consecutive samples are joined by the
path planner, so a lane that meets a wall goes around or over it like the paper's red dashed
line. Before joining, each unbroken run of samples keeps only the points the terrain needs
(`terrain_following_points`: the height above the ground stays within `agl_tolerance_m` of the
spray height between them), so a lane is a few mission items, not one every `lane_step_m`:
an autopilot flies a long straight leg at its cruise speed, where closely spaced items each cost
a slow-down. Transits between lanes and from and to home are planned legs too. Lane legs carry
`spray=True`; the mission builder switches the sprayer on and off around them.
"""

from __future__ import annotations

import itertools
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from planner.coverage import boustrophedon_lanes, coverage_route
from planner.errors import InputFileError, PlanningError
from planner.geo import FloatArray, GeoOrigin, geodetic_to_enu
from planner.geojson import feature_label, iter_parts, to_lon_lat
from planner.obstacles import Obstacles
from planner.paths import flyable_path, plan_leg
from planner.route import Leg, Route, RouteOptions, RouteSortie, grid_for
from planner.terrain import Terrain
from planner.vector_io import load_features_any
from planner.voxels import VoxelGrid


def _lifted(terrain: Terrain, xy: FloatArray, height_m: float) -> FloatArray:
    ground = terrain.height_at(xy)
    if not np.isfinite(ground).all():
        raise PlanningError("the field reaches outside the DEM")
    return np.column_stack([xy, ground + height_m])


def _samples(a: FloatArray, b: FloatArray, step_m: float) -> FloatArray:
    n = max(1, int(np.ceil(np.linalg.norm(b - a) / step_m)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return np.asarray(a + t * (b - a), dtype=np.float64)


def terrain_following_points(
    terrain: Terrain, points_enu: FloatArray, height_m: float, tolerance_m: float, step_m: float
) -> FloatArray:
    """The fewest of `points_enu` (k, 3), ends kept, such that along every straight segment
    between kept points (checked every `step_m` on the ground, not only at the samples) the
    height above the ground is within `tolerance_m` of `height_m`: a Douglas-Peucker split at
    the sample whose height is furthest off the chord."""
    n = len(points_enu)
    if n <= 2:
        return points_enu.copy()
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = points_enu[i], points_enu[j]
        count = max(2, int(np.ceil(np.linalg.norm(b[:2] - a[:2]) / step_m)) + 1)
        t = np.linspace(0.0, 1.0, count)[:, None]
        line = a + t * (b - a)
        agl = line[:, 2] - terrain.height_at(line[:, :2])
        if np.all(np.abs(agl - height_m) <= tolerance_m):
            continue
        inner = points_enu[i + 1 : j]
        frac = np.linalg.norm(inner[:, :2] - a[:2], axis=1) / max(
            float(np.linalg.norm(b[:2] - a[:2])), 1e-9
        )
        chord_z = a[2] + frac * (b[2] - a[2])
        k = i + 1 + int(np.argmax(np.abs(inner[:, 2] - chord_z)))
        keep[k] = True
        stack += [(i, k), (k, j)]
    return points_enu[keep]


def _runs(free: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) index of every run of consecutive True values."""
    runs: list[tuple[int, int]] = []
    start = -1
    for k, ok in enumerate(free):
        if ok and start < 0:
            start = k
        if not ok and start >= 0:
            runs.append((start, k - 1))
            start = -1
    if start >= 0:
        runs.append((start, len(free) - 1))
    return runs


def _join(
    grid: VoxelGrid,
    terrain: Terrain,
    obstacles: Obstacles,
    points: FloatArray,
    options: RouteOptions,
    name: str,
) -> tuple[FloatArray, bool]:
    """Chain points with planned legs; returns the polyline and whether any leg detoured."""
    parts = [points[:1]]
    detoured = False
    for a, b in itertools.pairwise(points):
        leg = plan_leg(
            grid,
            a,
            b,
            terrain=terrain,
            obstacles=obstacles,
            method=options.search,
            max_segment_m=options.max_segment_m,
            name=name,
        )
        parts.append(leg.points_enu[1:])
        detoured |= not leg.direct
    path = np.vstack(parts)
    return flyable_path(
        path,
        terrain=terrain,
        grid=grid,
        obstacles=obstacles,
        clearance_m=options.clearance_m,
        max_segment_m=options.max_segment_m,
    ), detoured


def plan_coverage(
    terrain: Terrain,
    field_enu: npt.ArrayLike,
    obstacles: Obstacles,
    options: RouteOptions,
    *,
    spacing_m: float,
    angle_deg: float | None = None,
    margin_m: float = 0.0,
    lane_step_m: float = 2.0,
    agl_tolerance_m: float = 0.5,
    home_enu: npt.ArrayLike = (0.0, 0.0),
) -> Route:
    """Plan the coverage of the field polygon (k, 2) ENU; angle None picks the best heading.
    Along a lane the height above the ground stays within `agl_tolerance_m` of the spray
    height (the points between are left out of the mission)."""
    t0 = time.perf_counter()
    polygon = np.asarray(field_enu, dtype=np.float64)
    if angle_deg is None:
        angle_deg = longest_edge_angle(polygon)
    lanes = boustrophedon_lanes(
        polygon, spacing_m=spacing_m, angle_deg=angle_deg, margin_m=margin_m
    )
    if len(lanes) == 0:
        raise PlanningError("the field is too small for a single lane inside its margin")
    home_xy = np.asarray(home_enu, dtype=np.float64).reshape(-1)[:2]
    order = coverage_route(lanes, home_xy)  # home, lane ends in flying order, home
    h = options.spray_height_m
    home = _lifted(terrain, home_xy[None], 0.0)[0]
    ends = _lifted(terrain, order, h)
    grid = grid_for(
        np.vstack([ends, polygon_corners(terrain, polygon, h)]), terrain, obstacles, options
    )
    free = grid.is_free(ends)
    t_tsp = time.perf_counter() - t0
    legs: list[Leg] = []
    names = (
        ["home"]
        + [f"lane {k // 2 + 1} {'start' if k % 2 == 0 else 'end'}" for k in range(2 * len(lanes))]
        + ["home"]
    )
    for k in range(len(order) - 1):
        lane = k % 2 == 1
        a_xy, b_xy = order[k], order[k + 1]
        samples = _lifted(terrain, _samples(a_xy, b_xy, lane_step_m if lane else 1e9), h)
        if lane:
            runs = _runs(grid.is_free(samples))
            samples = np.vstack(
                [np.zeros((0, 3))]
                + [
                    terrain_following_points(
                        terrain, samples[i : j + 1], h, agl_tolerance_m, 0.5 * lane_step_m
                    )
                    for i, j in runs
                ]
            )
            if len(samples) < 2:
                continue
        elif not (free[k] and free[k + 1]):
            raise PlanningError(
                f"{names[k]} or {names[k + 1]} is within the clearance of an "
                "obstacle: add a margin or move the field boundary"
            )
        path, detoured = _join(grid, terrain, obstacles, samples, options, names[k + 1])
        legs.append(
            Leg(start=names[k], end=names[k + 1], path_enu=path, detoured=detoured, spray=lane)
        )
    lane_legs = [leg for leg in legs if leg.spray]
    lane_time = np.array([leg.length_m / options.speed_m_s for leg in lane_legs])
    litres = lane_time * options.pump_l_s
    length = sum(leg.length_m for leg in legs)
    sortie = RouteSortie(
        drone=1,
        trip=1,
        target_ids=tuple(f"lane {k + 1}" for k in range(len(lane_legs))),
        target_index=tuple(range(len(lane_legs))),
        litres=float(litres.sum()),
        legs=tuple(legs),
        flight_time_s=length / options.speed_m_s + 2 * h / 1.5,
    )
    starts = np.array([leg.path_enu[0] for leg in lane_legs]).reshape(-1, 3)
    return Route(
        origin=terrain.origin,
        home_enu=home,
        target_ids=sortie.target_ids,
        spray_points_enu=starts,
        hover_s=np.zeros(len(lane_legs)),
        dose_l=litres,
        depots_enu=np.array([home + np.array([0.0, 0.0, h])]),
        sorties=(sortie,),
        solver=f"coverage (lanes at {angle_deg:.0f} deg, {spacing_m:g} m apart)",
        tour_length_m=float(np.linalg.norm(np.diff(ends, axis=0), axis=1).sum()),
        tsp_time_s=t_tsp,
        path_time_s=time.perf_counter() - t0 - t_tsp,
        planning_time_s=time.perf_counter() - t0,
        clearance_m=options.clearance_m,
        speed_m_s=options.speed_m_s,
        takeoff_alt_m=h,
        kind="lanes",
        grid=grid,
    )


def longest_edge_angle(polygon: FloatArray) -> float:
    """Heading (deg from east, [0, 180)) of the polygon's longest edge: lanes along it give
    the fewest turns on the usual, roughly rectangular, field."""
    ring = np.vstack([polygon, polygon[:1]])
    edges = np.diff(ring, axis=0)
    k = int(np.argmax(np.hypot(edges[:, 0], edges[:, 1])))
    return float(np.degrees(np.arctan2(edges[k, 1], edges[k, 0])) % 180.0)


def read_field_lon_lat(path: str | Path) -> FloatArray:
    """The first Polygon of a GeoJSON file (or Shapefile, GeoPackage, KML/KMZ): its outer ring
    as (k, 2) longitude, latitude."""
    file = Path(path)
    features, crs_name = load_features_any(file, geometry="polygon")
    for index, feature in enumerate(features):
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict):
            continue
        try:
            parts = list(iter_parts(geometry))
        except ValueError:
            continue
        for simple, coords in parts:
            if simple == "Polygon":
                try:
                    ring = np.asarray(coords[0], dtype=np.float64)[:, :2]
                except (TypeError, ValueError, IndexError, KeyError) as exc:
                    label = feature_label(feature, index)
                    raise InputFileError(file, f"{label}: malformed polygon") from exc
                try:
                    return to_lon_lat(ring, crs_name)
                except ValueError as exc:
                    raise InputFileError(file, f"{feature_label(feature, index)}: {exc}") from None
    raise InputFileError(file, "no Polygon feature: the field boundary must be a polygon")


def read_field(path: str | Path, origin: GeoOrigin) -> FloatArray:
    """The field boundary as an ENU ring (k, 2) at origin."""
    lonlat = read_field_lon_lat(path)
    enu = geodetic_to_enu(origin, lonlat[:, 1], lonlat[:, 0], origin.alt_m)
    return np.asarray(enu[:, :2], dtype=np.float64)


def polygon_corners(terrain: Terrain, polygon: FloatArray, height_m: float) -> FloatArray:
    """The field's vertices lifted to the spray height (they bound the planning grid)."""
    return _lifted(terrain, polygon[:, :2], height_m)
