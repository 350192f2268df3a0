"""Validation-report metrics of a simulated flight (the keys of DESIGN.md's validation report).

* cross-track error: distance of each logged position, between the first and the last mission
  waypoint, to the planned polyline (the nearest of its segments);
* terrain clearance: height above the terrain over the same rows (takeoff and landing excluded);
* obstacle clearance: distance from every logged airborne position to the nearest obstacle voxel
  of the VoxelGrid's `solid` (voxels above the ground of their column; the ground itself is the
  terrain clearance), measured to the voxel's box (centre distance minus half a voxel, >= 0).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from scipy import ndimage
from scipy.spatial import cKDTree

from sim.errors import SimulationError
from sim.loop import Flight
from sim.state import FloatArray

if TYPE_CHECKING:
    from planner.terrain import Terrain
    from planner.voxels import VoxelGrid

KEYS = (
    "completed",
    "exit_status",
    "waypoints_reached",
    "waypoints_total",
    "flight_time_s",
    "distance_m",
    "energy_wh",
    "battery_left_pct",
    "max_cross_track_m",
    "rms_cross_track_m",
    "min_terrain_clearance_m",
    "min_obstacle_clearance_m",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
    "wind",
)


def distance_to_polyline(points: npt.ArrayLike, polyline: npt.ArrayLike) -> FloatArray:
    """Distance (k,) from each point (k, 3) to the nearest segment of polyline (n, 3)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    line = np.asarray(polyline, dtype=np.float64).reshape(-1, 3)
    if len(line) == 0:
        raise SimulationError("the planned polyline is empty")
    if len(line) == 1:
        out: FloatArray = np.linalg.norm(p - line[0], axis=1)
        return out
    a = line[:-1]
    ab = line[1:] - a
    len2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    best = np.full(len(p), np.inf)
    for start in range(0, len(p), 4096):  # chunks keep the (chunk, segments, 3) array small
        q = p[start : start + 4096, None, :]
        t = np.clip(np.einsum("ksj,sj->ks", q - a[None], ab) / len2[None], 0.0, 1.0)
        closest = a[None] + t[..., None] * ab[None]
        d = np.linalg.norm(q - closest, axis=2).min(axis=1)
        best[start : start + 4096] = d
    return best


def cross_track_m(flight: Flight) -> FloatArray:
    """Cross-track error (rows,) over the mission part of the flight."""
    rows = flight.mission_rows
    if not np.any(rows):
        return np.zeros(0)
    return distance_to_polyline(flight.pos_enu[rows], flight.planned_enu)


def obstacle_voxels_enu(solid: VoxelGrid, terrain: Terrain | None) -> FloatArray:
    """Centres (m, 3) of the surface voxels of `solid` that stand above the ground (obstacles)."""
    grid = np.asarray(solid.solid)
    v = float(solid.voxel_m)
    origin = np.asarray(solid.origin_enu, dtype=np.float64)
    nx, ny, nz = grid.shape
    if terrain is None:
        ground_top = np.full((nx, ny), -math.inf)
    else:
        xs = origin[0] + (np.arange(nx + 1) - 0.5) * v
        ys = origin[1] + (np.arange(ny + 1) - 0.5) * v
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        corners = terrain.height_at(np.stack([gx, gy], axis=-1))
        corners = np.where(np.isnan(corners), np.inf, corners)  # beyond the DEM: not obstacles
        ground_top = np.maximum.reduce(
            [corners[:-1, :-1], corners[1:, :-1], corners[:-1, 1:], corners[1:, 1:]]
        )
    bottoms = origin[2] + (np.arange(nz) - 0.5) * v
    above = bottoms[None, None, :] >= ground_top[:, :, None] - 1e-6
    obstacle = grid & above
    surface = obstacle & ~ndimage.binary_erosion(obstacle, border_value=0)
    idx = np.argwhere(surface)
    return origin + idx * v


def min_obstacle_clearance_m(
    positions_enu: npt.ArrayLike, solid: VoxelGrid | None, terrain: Terrain | None
) -> float | None:
    """Closest approach of positions (k, 3) to an obstacle voxel; None when there is none."""
    if solid is None:
        return None
    centres = obstacle_voxels_enu(solid, terrain)
    pts = np.asarray(positions_enu, dtype=np.float64).reshape(-1, 3)
    if len(centres) == 0 or len(pts) == 0:
        return None
    d, _ = cKDTree(centres).query(pts, k=1)
    return float(max(np.min(d) - 0.5 * float(solid.voxel_m), 0.0))


def energy_by_leg_wh(flight: Flight) -> dict[str, object]:
    """Energy (Wh) split by phase: `takeoff_wh` (to the first waypoint), `legs_wh` (n-1 values:
    flying to waypoint i+1 and hovering there), `landing_wh` (after the last waypoint)."""
    e = flight.energy_wh
    if len(e) == 0:
        return {"takeoff_wh": 0.0, "legs_wh": [], "landing_wh": 0.0}
    de = np.diff(np.concatenate([[0.0], e]))
    target = flight.path.mission_index[np.clip(flight.path_index, 0, len(flight.path.wp_ned) - 1)]
    # rows heading to an internal point: before the first waypoint it is takeoff, after it landing
    first = int(np.flatnonzero(flight.path.mission_index >= 0)[0])
    takeoff = (target < 0) & (flight.path_index <= first)
    landing = (target < 0) & ~takeoff
    n = len(flight.waypoints)
    legs = np.bincount(np.clip(target, 0, None)[target >= 0], weights=de[target >= 0], minlength=n)
    return {
        "takeoff_wh": float(de[takeoff].sum() + legs[0]),
        "legs_wh": [float(v) for v in legs[1:]],
        "landing_wh": float(de[landing].sum()),
    }


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def validation_metrics(
    flight: Flight, *, terrain: Terrain | None = None, solid: VoxelGrid | None = None
) -> dict[str, object]:
    """The validation report's metrics (JSON-ready: NaN/inf become None)."""
    xt = cross_track_m(flight)
    rows = flight.mission_rows
    agl = flight.agl_m[rows] if np.any(rows) else np.zeros(0)
    airborne = flight.agl_m > 0.05
    return {
        "completed": flight.completed,
        "exit_status": flight.exit_status.value,
        "waypoints_reached": flight.waypoints_reached,
        "waypoints_total": flight.waypoints_total,
        "flight_time_s": round(flight.flight_time_s, 3),
        "distance_m": round(flight.distance_m, 3),
        "energy_wh": round(flight.energy_used_wh, 4),
        "battery_left_pct": round(flight.battery_left_pct, 3),
        "max_cross_track_m": _finite(float(np.max(xt))) if len(xt) else None,
        "rms_cross_track_m": _finite(float(np.sqrt(np.mean(xt**2)))) if len(xt) else None,
        "min_terrain_clearance_m": _finite(float(np.min(agl))) if len(agl) else None,
        "min_obstacle_clearance_m": min_obstacle_clearance_m(
            flight.pos_enu[airborne], solid, terrain
        ),
        "sim_time_s": round(flight.sim_time_s, 3),
        "wall_time_s": round(flight.wall_time_s, 4),
        "real_time_factor": _finite(round(flight.real_time_factor, 1)),
        "wind": flight.wind,
    }
