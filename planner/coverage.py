"""Grid coverage of a field (the paper's Section V-A): boustrophedon lanes over a polygon.

Lanes are parallel lines ``spacing_m`` apart at heading ``angle_deg`` (degrees counter-clockwise
from east, the ENU x axis), clipped to the polygon shrunk by ``margin_m`` (exactly: the points
at least ``margin_m`` from the boundary), so a non-convex field gives several lanes on one
line. ``coverage_route`` then flies them in the order and directions that make the turns and
transits short.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt

from planner import tsp
from planner.errors import PlanningError

FloatArray = npt.NDArray[np.float64]
MIN_LANE_M = 1e-6


def polygon_area(polygon_enu: npt.ArrayLike) -> float:
    """Area (m^2) of a simple polygon (k, 2) (shoelace formula, any orientation)."""
    p = np.asarray(polygon_enu, dtype=np.float64)
    x, y = p[:, 0], p[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def boustrophedon_lanes(
    polygon_enu: npt.ArrayLike,
    *,
    spacing_m: float,
    angle_deg: float,
    margin_m: float = 0.0,
    holes_enu: Sequence[npt.ArrayLike] = (),
) -> FloatArray:
    """(m, 2, 2) lanes [lane, start/end, x/y] inside ``polygon_enu`` (k, 2) and outside every
    hole (h, 2) of ``holes_enu`` (buildings, ponds: areas not to spray), in sweep order, each
    running along ``angle_deg``. A closing vertex equal to the first is allowed. The margin
    keeps lanes ``margin_m`` from the outer boundary and from the holes' boundaries."""
    poly = _check_polygon(polygon_enu)
    holes = [_check_polygon(h) for h in holes_enu]
    if not spacing_m > 0.0 or not math.isfinite(spacing_m):
        raise PlanningError(f"lane spacing must be > 0 m, got {spacing_m}")
    if not margin_m >= 0.0 or not math.isfinite(margin_m):
        raise PlanningError(f"field margin must be >= 0 m, got {margin_m}")
    if not math.isfinite(angle_deg):
        raise PlanningError(f"lane angle must be a finite number, got {angle_deg}")
    theta = math.radians(angle_deg)
    rot = np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]])
    local = poly @ rot  # coordinates along (u) and across (v) the lanes
    v_min, v_max = local[:, 1].min() + margin_m, local[:, 1].max() - margin_m
    span = v_max - v_min
    if span <= 0.0:
        return np.empty((0, 2, 2))
    count = max(1, math.ceil(span / spacing_m - 1e-9))
    first = v_min + 0.5 * (span - (count - 1) * spacing_m)
    rings = [local] + [h @ rot for h in holes]
    edges = np.concatenate([np.stack((r, np.roll(r, -1, axis=0)), axis=1) for r in rings])
    lanes: list[tuple[float, float, float]] = []
    for i in range(count):
        v = first + i * spacing_m
        for u0, u1 in _subtract(_inside(edges, v), _near_boundary(edges, v, margin_m)):
            if u1 - u0 > MIN_LANE_M:
                lanes.append((u0, u1, v))
    if not lanes:
        return np.empty((0, 2, 2))
    arr = np.array(lanes)
    ends_local = np.stack(
        (np.stack((arr[:, 0], arr[:, 2]), axis=1), np.stack((arr[:, 1], arr[:, 2]), axis=1)),
        axis=1,
    )
    return np.asarray(ends_local @ rot.T, dtype=np.float64)


def best_lane_angle(
    polygon_enu: npt.ArrayLike,
    *,
    spacing_m: float,
    margin_m: float = 0.0,
    holes_enu: Sequence[npt.ArrayLike] = (),
    step_deg: float = 1.0,
) -> float:
    """The lane heading in [0, 180) degrees with the fewest lanes (so the fewest turns, the
    objective of Fields2Cover's swath generators), ties broken by the shorter transits."""
    if not 0.0 < step_deg <= 90.0:
        raise PlanningError(f"angle step must be in (0, 90] degrees, got {step_deg}")
    best: tuple[int, float, float] | None = None
    for angle in np.arange(0.0, 180.0, step_deg):
        lanes = boustrophedon_lanes(
            polygon_enu,
            spacing_m=spacing_m,
            angle_deg=float(angle),
            margin_m=margin_m,
            holes_enu=holes_enu,
        )
        if lanes.shape[0] == 0:
            continue
        hops = np.linalg.norm(lanes[1:, 0] - lanes[:-1, 1], axis=1).sum() if len(lanes) > 1 else 0
        key = (int(lanes.shape[0]), float(hops), float(angle))
        if best is None or key < best:
            best = key
    if best is None:
        raise PlanningError("the field is too small for a single lane inside its margin")
    return best[2]


def coverage_route(lanes: npt.ArrayLike, start_xy: npt.ArrayLike) -> FloatArray:
    """(2m + 2, 2) waypoints: ``start_xy``, both ends of every lane in flying order and
    direction, and ``start_xy`` again. The lane order is a small TSP over the lanes (cost: the
    shortest hop between their ends), the directions an exact dynamic programme for it."""
    arr = np.asarray(lanes, dtype=np.float64)
    start = np.asarray(start_xy, dtype=np.float64).reshape(2)
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise PlanningError(f"lanes must be an (m, 2, 2) array, got shape {arr.shape}")
    if arr.shape[0] == 0:
        return np.stack((start, start))
    m = arr.shape[0]
    ends = np.concatenate((start[None, None, :].repeat(2, axis=1), arr))  # (m + 1, 2, 2)
    hop = np.linalg.norm(ends[:, None, :, None, :] - ends[None, :, None, :, :], axis=-1)
    cost = hop.min(axis=(2, 3))
    order = tsp.solve(cost, is_cost=True).order[1:] - 1 if m > 1 else np.array([0])
    flipped = _orient(arr[order], start)
    seq = arr[order].copy()
    seq[flipped] = seq[flipped][:, ::-1]
    return np.concatenate((start[None], seq.reshape(-1, 2), start[None]))


def _orient(seq: FloatArray, start: FloatArray) -> npt.NDArray[np.bool_]:
    """Viterbi over lane directions: True where a lane is flown end -> start."""
    m = seq.shape[0]
    # state s: lane flown reversed (s = 1) or not; entry point seq[i, s], exit seq[i, 1 - s]
    best = np.array([np.linalg.norm(seq[0, s] - start) for s in (0, 1)])
    back = np.zeros((m, 2), dtype=np.int64)
    for i in range(1, m):
        new = np.empty(2)
        for s in (0, 1):
            options = [best[r] + np.linalg.norm(seq[i, s] - seq[i - 1, 1 - r]) for r in (0, 1)]
            back[i, s] = int(np.argmin(options))
            new[s] = min(options)
        best = new
    final = [best[s] + np.linalg.norm(seq[m - 1, 1 - s] - start) for s in (0, 1)]
    state = int(np.argmin(final))
    flipped = np.zeros(m, dtype=np.bool_)
    for i in range(m - 1, -1, -1):
        flipped[i] = state == 1
        state = int(back[i, state])
    return flipped


def _check_polygon(polygon_enu: npt.ArrayLike) -> FloatArray:
    poly = np.asarray(polygon_enu, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2:
        raise PlanningError(f"field polygon must be a (k, 2) array, got shape {poly.shape}")
    if poly.shape[0] > 1 and np.array_equal(poly[0], poly[-1]):
        poly = poly[:-1]
    if poly.shape[0] < 3:
        raise PlanningError(f"field polygon needs at least 3 vertices, got {poly.shape[0]}")
    bad = np.flatnonzero(~np.all(np.isfinite(poly), axis=1))
    if bad.size:
        raise PlanningError(f"field polygon vertex {bad[0]} is not finite: {poly[bad[0]]}")
    if polygon_area(poly) <= 0.0:
        raise PlanningError("field polygon has zero area")
    return poly


def _inside(edges: FloatArray, v: float) -> list[tuple[float, float]]:
    """Intervals of u where the line v = const is inside the polygon (even-odd rule)."""
    a, b = edges[:, 0], edges[:, 1]
    crosses = (a[:, 1] <= v) != (b[:, 1] <= v)
    a, b = a[crosses], b[crosses]
    u = a[:, 0] + (v - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
    u = np.sort(u)
    return [(float(u[i]), float(u[i + 1])) for i in range(0, u.shape[0] - 1, 2)]


def _near_boundary(edges: FloatArray, v: float, r: float) -> list[tuple[float, float]]:
    """Merged intervals of u where (u, v) is closer than r to some polygon edge."""
    if r <= 0.0:
        return []
    spans = []
    for (px, py), (qx, qy) in edges:
        dy = v - py
        if abs(dy) < r:  # disc around the vertex p (q is the next edge's p)
            h = math.sqrt(r * r - dy * dy)
            spans.append((px - h, px + h))
        length = math.hypot(qx - px, qy - py)
        if length == 0.0:
            continue
        ux, uy = (qx - px) / length, (qy - py) / length
        lo, hi = -math.inf, math.inf
        # 0 <= t = (x - px) ux + dy uy <= L  and  -r < c = (x - px) uy - dy ux < r
        for slope, offset, lower, upper in ((ux, dy * uy, 0.0, length), (uy, -dy * ux, -r, r)):
            if abs(slope) < 1e-12:
                if not lower <= offset <= upper:
                    lo, hi = 1.0, 0.0
                continue
            x1, x2 = (lower - offset) / slope, (upper - offset) / slope
            lo, hi = max(lo, min(x1, x2) + px), min(hi, max(x1, x2) + px)
        if lo < hi:
            spans.append((lo, hi))
    spans.sort()
    merged: list[tuple[float, float]] = []
    for lo, hi in spans:
        if merged and lo <= merged[-1][1]:
            merged[-1] = (merged[-1][0], max(merged[-1][1], hi))
        else:
            merged.append((lo, hi))
    return merged


def _subtract(
    keep: list[tuple[float, float]], cut: list[tuple[float, float]]
) -> list[tuple[float, float]]:
    out = []
    for lo, hi in keep:
        cur = lo
        for c_lo, c_hi in cut:
            if c_hi <= cur or c_lo >= hi:
                continue
            if c_lo > cur:
                out.append((cur, c_lo))
            cur = max(cur, c_hi)
        if cur < hi:
            out.append((cur, hi))
    return out
