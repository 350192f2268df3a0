"""The geofence of a planned flight: an inclusion polygon, building exclusions, a ceiling (ENU).

`plan_geofence(path_enu, ...)` takes every point the vehicle flies through (waypoints in order,
altitude above home) and the places it may have to reach off the plan (home, refill depots,
the field's corners) and returns a `Geofence`:

- the inclusion polygon is the convex hull of all of them grown by `margin_m` (a convex set
  holds every straight leg between its points, so the whole planned track is inside);
- each building footprint (obstacles of kind "building") becomes an exclusion polygon grown by
  the clearance, or by less, so that it stays `EXCLUSION_TOLERANCE_M` from the planned track
  and from the places kept inside (home, the pads, the depots: a landing drifts too). A
  building the track passes over or closer than the tolerance (ArduPilot's polygon fences are
  2-D: an exclusion forbids the column above the roof too) is left out and named in
  `Geofence.unfenced`;
- the ceiling is the highest planned point above home plus `alt_margin_m` (at least 10 m, the
  bottom of ArduCopter's FENCE_ALT_MAX range).

Default margin: `DEFAULT_MARGIN_M` = 6 m. A breach must never come from flying the plan as
planned: ArduCopter's WPNAV_RADIUS default 2 m (a fast waypoint turns before it), up to ~1.5 m
of cross-track in the SITL validations with wind, ~1.5 m of GNSS error without RTK, and the
polygon fence gives no tolerance of its own (FENCE_MARGIN only warns and limits avoidance).
`check_geofence` says which point or leg of a path would breach a fence.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.errors import PlanningError
from planner.geo import FloatArray
from planner.obstacles import Obstacles

__all__ = [
    "DEFAULT_ALT_MARGIN_M",
    "DEFAULT_MARGIN_M",
    "EXCLUSION_TOLERANCE_M",
    "FenceError",
    "Geofence",
    "check_geofence",
    "grow_convex",
    "inside_polygon",
    "plan_geofence",
    "polygon_distance",
    "segments_cross_polygon",
]

DEFAULT_MARGIN_M = 6.0
# an exclusion keeps this far from the track and the launch and refill places: the validation
# passes a flight that comes 0.5 m from an obstacle, and a landing overshoots by up to ~1 m
EXCLUSION_TOLERANCE_M = 1.0
DEFAULT_ALT_MARGIN_M = 10.0
MIN_ALT_MAX_M = 10.0  # FENCE_ALT_MAX range 10..1000 m (AC_Fence.cpp)
_ARC_STEP_RAD = math.radians(30.0)
_EPS_M = 1e-6


class FenceError(PlanningError):
    """A fence that would not hold the planned flight (a point outside, a leg through a
    building exclusion, a ceiling below the plan)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Geofence:
    """inclusion_enu (k, 2): a convex ring, counter-clockwise, not closed; exclusions_enu: rings
    (m, 2); alt_max_m: the ceiling above home; unfenced: buildings flown over (no exclusion)."""

    inclusion_enu: FloatArray
    exclusions_enu: tuple[FloatArray, ...] = ()
    alt_max_m: float = 100.0
    margin_m: float = DEFAULT_MARGIN_M
    unfenced: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        ring = np.asarray(self.inclusion_enu, dtype=np.float64)
        if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3 or not np.isfinite(ring).all():
            raise FenceError("the inclusion polygon needs at least 3 finite (x, y) vertices")
        object.__setattr__(self, "inclusion_enu", ring)
        rings = tuple(np.asarray(r, dtype=np.float64) for r in self.exclusions_enu)
        for r in rings:
            if r.ndim != 2 or r.shape[1] != 2 or len(r) < 3 or not np.isfinite(r).all():
                raise FenceError("an exclusion polygon needs at least 3 finite (x, y) vertices")
        object.__setattr__(self, "exclusions_enu", rings)
        if not math.isfinite(self.alt_max_m) or self.alt_max_m <= 0.0:
            raise FenceError(f"fence ceiling {self.alt_max_m} m is not a positive number")


def _hull(points: FloatArray) -> FloatArray:
    """Convex hull (counter-clockwise, no repeated end) of (n, 2) points (monotone chain)."""
    pts = np.unique(np.round(points, 6), axis=0)
    if len(pts) < 3:
        return pts
    order = np.lexsort((pts[:, 1], pts[:, 0]))
    pts = pts[order]

    def half(seq: npt.NDArray[np.float64]) -> list[npt.NDArray[np.float64]]:
        out: list[npt.NDArray[np.float64]] = []
        for p in seq:
            while len(out) >= 2:
                a, b = out[-2], out[-1]
                if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 1e-9:
                    break
                out.pop()
            out.append(p)
        return out

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def grow_convex(points: npt.ArrayLike, margin_m: float) -> FloatArray:
    """A convex polygon (counter-clockwise) holding every point within `margin_m` of the convex
    hull of `points` (n, 2): each corner is rounded by arc points at most 30 degrees apart, put
    at margin / cos(15 deg) so the chords stay outside the true rounded offset."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(pts) == 0 or not np.isfinite(pts).all():
        raise FenceError("no finite points to fence")
    if margin_m <= 0.0:
        raise FenceError(f"fence margin {margin_m} m must be > 0")
    hull = _hull(pts)
    if len(hull) < 3:  # one point or a line: fence the disc around each end
        angles = np.arange(0.0, 2.0 * math.pi, _ARC_STEP_RAD)
        r = margin_m / math.cos(_ARC_STEP_RAD / 2.0)
        ring = np.concatenate(
            [p + r * np.column_stack([np.cos(angles), np.sin(angles)]) for p in hull]
        )
        return _hull(ring)
    out: list[FloatArray] = []
    n = len(hull)
    for i in range(n):
        prev, here, nxt = hull[i - 1], hull[i], hull[(i + 1) % n]
        d_in, d_out = here - prev, nxt - here
        a_in = math.atan2(d_in[1], d_in[0]) - math.pi / 2.0  # outward normal of the edge in
        a_out = math.atan2(d_out[1], d_out[0]) - math.pi / 2.0
        turn = (a_out - a_in) % (2.0 * math.pi)
        steps = max(1, math.ceil(turn / _ARC_STEP_RAD))
        step = turn / steps
        r = margin_m / math.cos(step / 2.0)
        # the two edge-offset points at exactly `margin`, the arc between them pushed out
        out.append(here + margin_m * np.array([math.cos(a_in), math.sin(a_in)]))
        for k in range(steps):
            a = a_in + (k + 0.5) * step
            out.append(here + r * np.array([math.cos(a), math.sin(a)]))
        out.append(here + margin_m * np.array([math.cos(a_out), math.sin(a_out)]))
    return _hull(np.array(out))


def inside_polygon(ring: npt.ArrayLike, xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
    """True for each point of xy (..., 2) strictly inside the ring (k, 2) (even-odd rule)."""
    poly = np.asarray(ring, dtype=np.float64)
    p = np.asarray(xy, dtype=np.float64)
    flat = p.reshape(-1, 2)
    x, y = flat[:, 0:1], flat[:, 1:2]
    a, b = poly, np.roll(poly, -1, axis=0)
    straddles = (a[:, 1] > y) != (b[:, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[:, 0] + (y - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    crossings = np.sum(straddles & (x < x_cross), axis=1)
    return np.asarray((crossings % 2) == 1).reshape(p.shape[:-1])


def _cross(o: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(
        (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1])
        - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])
    )


def segments_cross_polygon(
    ring: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike
) -> npt.NDArray[np.bool_]:
    """True for each segment a[i] -> b[i] ((n, 2) each) that enters the ring's interior: an end
    inside it, or a crossing of one of its edges."""
    poly = np.asarray(ring, dtype=np.float64)
    p = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    hit = inside_polygon(poly, p) | inside_polygon(poly, q) | inside_polygon(poly, (p + q) / 2)
    c, d = poly[None, :, :], np.roll(poly, -1, axis=0)[None, :, :]
    p3, q3 = p[:, None, :], q[:, None, :]
    d1, d2 = _cross(c, d, p3), _cross(c, d, q3)
    d3, d4 = _cross(p3, q3, c), _cross(p3, q3, d)
    proper = (d1 * d2 < 0.0) & (d3 * d4 < 0.0)
    return np.asarray(hit | proper.any(axis=1))


def polygon_distance(
    ring: npt.ArrayLike, points: npt.ArrayLike, a: npt.ArrayLike, b: npt.ArrayLike
) -> float:
    """Least distance (m) from the ring's boundary to the points (n, 2) and to the segments
    a[i] -> b[i] ((s, 2) each); the caller checks first that none of them enters the ring."""
    poly = np.asarray(ring, dtype=np.float64)
    c, d = poly, np.roll(poly, -1, axis=0)
    best = float(_point_segment_m(np.asarray(points, float).reshape(-1, 2), c, d).min())
    p = np.asarray(a, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(b, dtype=np.float64).reshape(-1, 2)
    if len(p):
        best = min(best, float(_point_segment_m(poly, p, q).min()))
    return best


def _point_segment_m(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """(n, s) distances from each point to each segment a[j] -> b[j]."""
    ab = b - a
    rel = points[:, None, :] - a[None, :, :]
    length2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    t = np.clip(np.einsum("nsj,sj->ns", rel, ab) / length2, 0.0, 1.0)
    nearest = a[None, :, :] + t[..., None] * ab[None, :, :]
    return np.asarray(np.hypot(*(points[:, None, :] - nearest).transpose(2, 0, 1)))


def _path_xy(path_enu: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    path = np.asarray(path_enu, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0 or not np.isfinite(path).all():
        raise FenceError("the path to fence must be a non-empty (n, 3) array of finite ENU points")
    return path, path[:, :2]


def plan_geofence(
    path_enu: npt.ArrayLike,
    *,
    keep_inside_xy: npt.ArrayLike | None = None,
    obstacles: Obstacles | None = None,
    clearance_m: float = 1.0,
    margin_m: float = DEFAULT_MARGIN_M,
    alt_margin_m: float = DEFAULT_ALT_MARGIN_M,
) -> Geofence:
    """The fence of a flight along `path_enu` (n, 3: x, y, up above home, flown in order);
    `keep_inside_xy` (m, 2): other places inside the fence (home, refill depots, field corners).
    Raises FenceError when the result would not hold the path (see `check_geofence`)."""
    path, xy = _path_xy(path_enu)
    extra = np.zeros((0, 2)) if keep_inside_xy is None else np.asarray(keep_inside_xy, float)
    inclusion = grow_convex(np.vstack([xy, extra.reshape(-1, 2)]), margin_m)
    exclusions: list[FloatArray] = []
    unfenced: list[str] = []
    a, b = xy[:-1], xy[1:]
    places = np.vstack([xy, extra.reshape(-1, 2)])
    for item in obstacles.items if obstacles is not None else ():
        if item.kind != "building" or item.polygon_enu is None:
            continue
        footprint = np.asarray(item.polygon_enu, dtype=np.float64)
        crossed = inside_polygon(footprint, places).any() or (
            len(a) > 0 and bool(segments_cross_polygon(footprint, a, b).any())
        )
        room_m = -1.0 if crossed else polygon_distance(footprint, places, a, b)
        grow_m = min(clearance_m, room_m - EXCLUSION_TOLERANCE_M)
        if grow_m < 0.0:
            unfenced.append(item.name or "building")
        else:
            exclusions.append(grow_convex(footprint, grow_m) if grow_m > 0.0 else footprint)
    top = float(path[:, 2].max())
    fence = Geofence(
        inclusion_enu=inclusion,
        exclusions_enu=tuple(exclusions),
        alt_max_m=max(top + alt_margin_m, MIN_ALT_MAX_M),
        margin_m=margin_m,
        unfenced=tuple(unfenced),
    )
    problems = check_geofence(fence, path)
    if problems:
        raise FenceError("the planned fence would not hold the flight: " + "; ".join(problems[:3]))
    return fence


def check_geofence(fence: Geofence, path_enu: npt.ArrayLike, *, limit: int = 10) -> list[str]:
    """Why the flight along `path_enu` (n, 3) would breach `fence` (empty when it would not):
    a point outside the inclusion polygon or above the ceiling, a leg through an exclusion."""
    path, xy = _path_xy(path_enu)
    problems: list[str] = []
    outside = np.flatnonzero(~inside_polygon(fence.inclusion_enu, xy))
    problems += [f"point {i + 1} ({xy[i, 0]:.1f}, {xy[i, 1]:.1f}) m is outside the fence"
                 for i in outside[:limit]]  # fmt: skip
    high = np.flatnonzero(path[:, 2] >= fence.alt_max_m)
    problems += [f"point {i + 1} at {path[i, 2]:.1f} m is above the {fence.alt_max_m:.1f} m "
                 "ceiling" for i in high[:limit]]  # fmt: skip
    for k, ring in enumerate(fence.exclusions_enu):
        crossing = np.flatnonzero(segments_cross_polygon(ring, xy[:-1], xy[1:])) if len(xy) > 1 \
            else np.flatnonzero(inside_polygon(ring, xy))  # fmt: skip
        problems += [f"leg {i + 1} enters exclusion zone {k + 1}" for i in crossing[:limit]]
    return problems[:limit]


def fence_vertices(fence: Geofence) -> Sequence[FloatArray]:
    """The inclusion ring then each exclusion ring (for writers)."""
    return (fence.inclusion_enu, *fence.exclusions_enu)
