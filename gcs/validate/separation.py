"""The closest two airborne drones came, measured from their telemetry.

Each drone's GLOBAL_POSITION_INT rows (simulated time from `time_boot_ms`, WGS84, altitude
AMSL) are put in one ENU frame (the first drone's home), resampled on a common time grid by
linear interpolation (never across a telemetry gap longer than `max_gap_s`), and for every pair
the 3-D distance is taken at the instants when both are airborne (more than `airborne_agl_m`
above their own terrain). The result names the pair, the time and the distance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.geo import GeoOrigin, geodetic_to_enu

__all__ = ["Approach", "DroneTrack", "closest_airborne_approach"]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, kw_only=True)
class DroneTrack:
    """One drone's telemetry: time (s), WGS84 position and AMSL altitude, height above ground."""

    drone: int
    t_s: FloatArray
    lat_deg: FloatArray
    lon_deg: FloatArray
    alt_m: FloatArray
    agl_m: FloatArray


@dataclass(frozen=True, slots=True, kw_only=True)
class Approach:
    """The closest approach of two airborne drones."""

    distance_m: float
    t_s: float
    drones: tuple[int, int]

    def as_report(self, required_m: float) -> dict[str, object]:
        return {
            "min_separation_m": round(self.distance_m, 2),
            "at_s": round(self.t_s, 2),
            "drones": list(self.drones),
            "required_m": required_m,
        }


def _resample(
    t_s: FloatArray, values: FloatArray, grid: FloatArray, max_gap_s: float
) -> FloatArray:
    """`values` at `grid` (nan outside the rows' span and inside gaps longer than max_gap_s)."""
    out = np.full(grid.shape, np.nan)
    if len(t_s) < 2:
        return out
    inside = (grid >= t_s[0]) & (grid <= t_s[-1])
    out[inside] = np.interp(grid[inside], t_s, values)
    idx = np.clip(np.searchsorted(t_s, grid, side="right"), 1, len(t_s) - 1)
    gap = t_s[idx] - t_s[idx - 1]
    out[gap > max_gap_s] = np.nan
    return out


def closest_airborne_approach(
    tracks: Sequence[DroneTrack],
    *,
    step_s: float = 0.1,
    airborne_agl_m: float = 1.0,
    max_gap_s: float = 2.0,
) -> Approach | None:
    """The closest approach of any two drones both airborne (None: never two in the air)."""
    usable = [t for t in tracks if len(t.t_s) >= 2]
    if len(usable) < 2:
        return None
    first = usable[0]
    origin = GeoOrigin(
        lat_deg=float(first.lat_deg[0]), lon_deg=float(first.lon_deg[0]), alt_m=0.0
    )
    t0 = min(float(t.t_s[0]) for t in usable)
    t1 = max(float(t.t_s[-1]) for t in usable)
    grid = np.arange(t0, t1 + 0.5 * step_s, step_s)
    sampled: list[tuple[int, FloatArray]] = []
    for track in usable:
        order = np.argsort(track.t_s, kind="stable")
        t = np.asarray(track.t_s, dtype=np.float64)[order]
        t, unique = np.unique(t, return_index=True)
        enu = np.asarray(
            geodetic_to_enu(
                origin, track.lat_deg[order][unique], track.lon_deg[order][unique],
                track.alt_m[order][unique],
            ),
            dtype=np.float64,
        ).reshape(-1, 3)  # fmt: skip
        cols = [_resample(t, enu[:, k], grid, max_gap_s) for k in range(3)]
        agl = _resample(t, np.asarray(track.agl_m, dtype=np.float64)[order][unique], grid,
                        max_gap_s)  # fmt: skip
        pos = np.column_stack(cols)
        pos[~(agl > airborne_agl_m)] = np.nan  # on the ground (or unknown): not counted
        sampled.append((track.drone, pos))
    best: Approach | None = None
    for i in range(len(sampled)):
        for j in range(i + 1, len(sampled)):
            (a, pa), (b, pb) = sampled[i], sampled[j]
            dist = np.linalg.norm(pa - pb, axis=1)
            if not np.any(np.isfinite(dist)):
                continue
            k = int(np.nanargmin(dist))
            d = float(dist[k])
            if best is None or d < best.distance_m:
                best = Approach(distance_m=d, t_s=float(grid[k]), drones=(a, b))
    if best is not None and not math.isfinite(best.distance_m):
        return None
    return best
