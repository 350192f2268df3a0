"""Shared scenarios for the simulator tests: the paper's hillside vineyard (through the real
GeoTIFF writer and reader) with a 30-target route 4 m above the plants, and a lawn-mower grid."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np

from planner.targets import locate_targets, read_targets
from planner.terrain import Terrain, load_dem
from planner.vineyard import write_grid_field, write_vineyard
from sim.guidance import Waypoint

AGL_M = 4.0


def nn_order(points: np.ndarray, start: np.ndarray) -> list[int]:
    """Nearest-neighbour visiting order of points (n, 2) from start (2,)."""
    left = list(range(len(points)))
    here = start
    order = []
    while left:
        d = [float(np.hypot(*(points[i] - here))) for i in left]
        k = left.pop(int(np.argmin(d)))
        order.append(k)
        here = points[k]
    return order


def terrain_following(
    terrain: Terrain, xy: np.ndarray, agl_m: float, step_m: float = 4.0
) -> list[np.ndarray]:
    """Points at agl_m over the ground through the xy (n, 2) stops, with intermediate points
    every step_m so that straight segments keep the height over a curved hillside."""
    pts: list[np.ndarray] = []
    for a, b in itertools.pairwise(xy):
        n = max(1, int(np.ceil(np.hypot(*(b - a)) / step_m)))
        for f in np.arange(n) / n:
            p = a + f * (b - a)
            pts.append(np.array([p[0], p[1], float(terrain.height_at(p)) + agl_m]))
    last = xy[-1]
    pts.append(np.array([last[0], last[1], float(terrain.height_at(last)) + agl_m]))
    return pts


def vineyard(tmp: Path, *, n_targets: int = 30, speed_m_s: float = 5.0, hold_s: float = 2.0,
             spray_l: float = 0.0) -> tuple[Terrain, list[Waypoint]]:  # fmt: skip
    """The vineyard terrain and a route: home -> the targets in NN order -> home, 4 m AGL;
    each target is a stop with a hover of hold_s."""
    files = write_vineyard(tmp, n_targets=n_targets, seed=0)
    terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
    targets = locate_targets(read_targets(files.targets), terrain)
    xy = targets.points_enu[:, :2]
    order = nn_order(xy, np.zeros(2))
    stops = np.vstack([[0.0, 0.0], xy[order], [0.0, 0.0]])
    is_target = [False] + [True] * len(order) + [False]
    waypoints: list[Waypoint] = []
    for i, (a, b) in enumerate(itertools.pairwise(stops)):
        leg = terrain_following(terrain, np.vstack([a, b]), AGL_M)
        if i == 0:
            waypoints.append(Waypoint(pos_enu=tuple(leg[0]), speed_m_s=speed_m_s))
        for p in leg[1:-1]:
            waypoints.append(Waypoint(pos_enu=tuple(p), speed_m_s=speed_m_s))
        hold = hold_s if is_target[i + 1] else 0.0
        spray = spray_l if is_target[i + 1] else 0.0
        waypoints.append(Waypoint(pos_enu=tuple(leg[-1]), speed_m_s=speed_m_s, hold_s=hold,
                                  spray_l=spray))  # fmt: skip
    return terrain, waypoints


def grid(tmp: Path, *, speed_m_s: float = 5.0, lanes: int = 5) -> tuple[Terrain, list[Waypoint]]:
    """A lawn-mower pattern over the grid field (gentle slope) 4 m above the ground."""
    files = write_grid_field(tmp)
    terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
    xmin, ymin, xmax, ymax = terrain.bounds
    x0, x1 = xmin + 12.0, xmax - 12.0
    ys = np.linspace(ymin + 12.0, ymax - 12.0, lanes)
    xy = []
    for i, y in enumerate(ys):
        xy += [[x0, y], [x1, y]] if i % 2 == 0 else [[x1, y], [x0, y]]
    pts = terrain_following(terrain, np.array(xy), AGL_M, step_m=1e9)
    return terrain, [Waypoint(pos_enu=tuple(p), speed_m_s=speed_m_s) for p in pts]
