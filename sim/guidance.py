"""Guidance: the paper's waypoint enrichment and selector, plus hover/spray at targets.

`build_path` turns a list of `Waypoint` (ENU) into a `GuidancePath`: the waypoints with a
vertical takeoff from the ground before them and a vertical landing after them, enriched by
linear interpolation at a fixed spacing (the paper's enrichment), and a speed profile along the
enriched points (each leg's speed limit, a climb/descent limit, and an acceleration limit that
brings the reference to rest at every stop waypoint: targets with a hover, sharp corners, the
first and the last).

Corners: the paper's rule (the default) stops at a turn sharper than `corner_stop_deg` and slows
linearly below it. With `fast_waypoints` the corners are flown as ArduCopter (4.1 and later)
flies a waypoint whose successor is known: it does not stop there. AC_WPNav
(set_wp_destination_next, advance_wp_target_along_track) and
SCurve::advance_target_along_track start the next leg's acceleration while the current leg
decelerates, once the mid point of that blend lies within WPNAV_RADIUS of the waypoint (and
its speed does not exceed the legs'); the waypoint counts as reached half way through the
blend. `corner_speed_m_s` is the speed at that mid point for constant-acceleration legs, and
the profile slows to it at the corner instead of stopping.

At run time `reference_update` (compiled) moves a reference point ("carrot") along the enriched
points at the profile speed and feeds it, with its velocity, to the position controller. The
selector is the paper's: the current waypoint counts as visited once the vehicle is inside its
acceptance radius, and only then does the index move on (after the waypoint's hover time, with
the pump running at spray_l / hold_s). Waypoints that are not stops are passed through, and their
closest approach is recorded. The carrot waits when the vehicle lags more than a leash length
behind it (wind, climbs), so the error fed to the PIDs stays small, as the paper intends.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.errors import SimulationError
from sim.state import FloatArray

# Guidance memory layout (float64 vector).
GS_S = 0  # carrot path distance (m)
GS_SEG = 1  # index of the enriched segment holding the carrot
GS_K = 2  # index of the next waypoint
GS_HOLD = 3  # hover time left at the current waypoint (s)
GS_PHASE = 4  # PHASE_FOLLOW or PHASE_HOLD or PHASE_DONE
N_GS = 5
PHASE_FOLLOW = 0.0
PHASE_HOLD = 1.0
PHASE_DONE = 2.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Waypoint:
    """One mission waypoint in the local ENU frame (metres): fly there at `speed_m_s`, count it
    visited inside `acceptance_m`, hover `hold_s` and spray `spray_l` litres there."""

    pos_enu: tuple[float, float, float]
    hold_s: float = 0.0
    acceptance_m: float = 0.5
    speed_m_s: float = 5.0
    spray_l: float = 0.0

    def __post_init__(self) -> None:
        pos = tuple(float(v) for v in self.pos_enu)
        if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
            raise SimulationError(f"waypoint position must be 3 finite numbers, got {pos}")
        object.__setattr__(self, "pos_enu", pos)
        if not (self.hold_s >= 0.0 and self.spray_l >= 0.0):
            raise SimulationError("waypoint hold_s and spray_l must be >= 0")
        if not (self.acceptance_m > 0.0 and self.speed_m_s > 0.0):
            raise SimulationError("waypoint acceptance_m and speed_m_s must be > 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class GuidanceConfig:
    """Guidance limits. Speeds m/s, accelerations m/s^2, distances m, angles degrees."""

    spacing_m: float = 0.5  # enrichment spacing
    accel_m_s2: float = 1.5  # along-path acceleration/deceleration of the reference
    climb_m_s: float = 2.5
    descent_m_s: float = 1.5
    takeoff_m_s: float = 1.5
    land_m_s: float = 0.7
    takeoff_alt_m: float = 2.0  # minimum climb above the start before flying to the first point
    corner_stop_deg: float = 30.0  # a turn sharper than this is a stop
    creep_m_s: float = 0.2  # the reference never crawls slower than this before a stop
    leash_m: float = 3.0
    pump_l_s: float = 0.05  # spray rate when a waypoint sprays without a hover time
    fast_waypoints: bool = False  # corners as ArduCopter's fast waypoints (corner_speed_m_s)

    def __post_init__(self) -> None:
        for name in ("spacing_m", "accel_m_s2", "climb_m_s", "descent_m_s", "takeoff_m_s"):
            if not getattr(self, name) > 0.0:
                raise SimulationError(f"guidance {name} must be > 0")
        if not (self.land_m_s > 0.0 and self.leash_m > 0.0 and self.creep_m_s > 0.0):
            raise SimulationError("guidance land_m_s, leash_m and creep_m_s must be > 0")


@dataclass(frozen=True, slots=True, kw_only=True)
class GuidancePath:
    """A flyable path in NED. m enriched points, n path waypoints (mission ones plus the
    internal takeoff and landing points; `mission_index` maps back, -1 for internal ones)."""

    points_ned: FloatArray  # (m, 3)
    s_m: FloatArray  # (m,) path distance of each enriched point
    speed_m_s: FloatArray  # (m,) reference speed at each enriched point
    wp_ned: FloatArray  # (n, 3)
    wp_s_m: FloatArray  # (n,)
    wp_accept_m: FloatArray  # (n,)
    wp_hold_s: FloatArray  # (n,)
    wp_spray_l_s: FloatArray  # (n,) pump rate while holding there
    wp_stop: npt.NDArray[np.bool_]  # (n,)
    wp_next_stop: npt.NDArray[np.int64]  # (n,) index of the first stop at or after each one
    mission_index: npt.NDArray[np.int64]  # (n,)
    lands: bool = True

    def __post_init__(self) -> None:
        m = self.points_ned.shape[0]
        n = self.wp_ned.shape[0]
        if m < 2 or self.points_ned.shape != (m, 3) or self.s_m.shape != (m,):
            raise SimulationError("a guidance path needs at least two enriched points")
        if self.speed_m_s.shape != (m,) or self.wp_ned.shape != (n, 3):
            raise SimulationError("guidance path arrays have inconsistent shapes")
        if not np.all(np.isfinite(self.points_ned)):
            raise SimulationError("guidance path has non-finite points")

    @property
    def length_m(self) -> float:
        return float(self.s_m[-1])


def enrich(points: npt.ArrayLike, spacing_m: float) -> tuple[FloatArray, npt.NDArray[np.int64]]:
    """The paper's enrichment: points (n, 3) -> (m, 3) with every segment cut into equal steps
    no longer than `spacing_m`; also the index (n,) of each original point in the result."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
        raise SimulationError("enrich needs an (n, 3) array of points")
    if not spacing_m > 0.0:
        raise SimulationError("enrichment spacing must be > 0")
    out = [pts[:1]]
    index = [0]
    for a, b in itertools.pairwise(pts):
        steps = max(1, math.ceil(float(np.linalg.norm(b - a)) / spacing_m))
        frac = np.arange(1, steps + 1, dtype=np.float64)[:, None] / steps
        seg = a + frac * (b - a)
        seg[-1] = b  # exactly the original point
        out.append(seg)
        index.append(index[-1] + steps)
    return np.concatenate(out), np.asarray(index, dtype=np.int64)


def _turn_deg(a: FloatArray, b: FloatArray, c: FloatArray) -> float:
    u = b - a
    v = c - b
    nu = float(np.linalg.norm(u))
    nv = float(np.linalg.norm(v))
    if nu < 1e-9 or nv < 1e-9:
        return 0.0
    cosang = float(np.clip(np.dot(u, v) / (nu * nv), -1.0, 1.0))
    return math.degrees(math.acos(cosang))


# A waypoint stopped at (not flown through) counts as arrived, and its hold starts, within
# ARRIVE_M of it or under ARRIVE_M_S: ArduCopter starts the hold once the S-curve to it has
# finished (AC_WPNav::advance_wp_target_along_track), i.e. with the vehicle all but stopped
# there, not as soon as it enters WPNAV_RADIUS
ARRIVE_M = 0.5
ARRIVE_M_S = 1.0


def corner_speed_m_s(
    turn_deg: float, radius_m: float, accel_m_s2: float, speed_m_s: float
) -> float:
    """Speed (m/s) through a corner turning by `turn_deg` (0: straight on), flown as ArduCopter
    blends two legs (SCurve::advance_target_along_track): the vehicle decelerates along the
    incoming leg while it accelerates along the outgoing one, both at `accel_m_s2`. Started when
    each leg has d metres and v = sqrt(2 a d) of speed left to lose / gain, the blend's mid point
    is 2 d sin(turn / 2) from the waypoint and moves at 2 v cos(turn / 2); the blend starts as
    early as that point stays within `radius_m` (WPNAV_RADIUS) and no faster than the leg speed.
    Straight on: the leg speed; a full reversal: 0 (a stop)."""
    half = math.radians(min(max(turn_deg, 0.0), 180.0)) / 2.0
    if half < 1e-6:
        return speed_m_s
    # the blend starts at the leg speed at the latest: v <= speed, and within the radius
    v = min(speed_m_s, math.sqrt(accel_m_s2 * radius_m / math.sin(half)))
    return min(speed_m_s, 2.0 * v * math.cos(half))


def build_path(
    waypoints: Sequence[Waypoint],
    *,
    start_enu: npt.ArrayLike | None,
    land_ground_up_m: float | None,
    config: GuidanceConfig = GuidanceConfig(),
    start_speed_m_s: float | None = None,
    initial_speed_m_s: float = 0.0,
) -> GuidancePath:
    """A GuidancePath (NED) for `waypoints`.

    start_enu: where the vehicle stands (on the ground) before takeoff; it climbs vertically to
    the first waypoint's height (at least config.takeoff_alt_m), then flies the waypoints. None:
    the path starts at the first waypoint (the vehicle is already there, e.g. in flight).
    land_ground_up_m: the ground height (ENU up) below the last waypoint; the path ends with a
    vertical descent to 1 m below it, so the vehicle touches down. None: no landing.
    start_speed_m_s: the takeoff climb speed (default config.takeoff_m_s).
    initial_speed_m_s: the vehicle is already moving along the first leg at this speed (a new
    target given in flight): the reference starts at it instead of from rest.
    """
    if len(waypoints) < 1:
        raise SimulationError("a mission needs at least one waypoint")
    pos = [np.asarray(w.pos_enu, dtype=np.float64) for w in waypoints]
    speed = [w.speed_m_s for w in waypoints]
    accept = [w.acceptance_m for w in waypoints]
    hold = [w.hold_s for w in waypoints]
    spray = [w.spray_l for w in waypoints]
    index = list(range(len(waypoints)))
    if start_enu is not None:
        start = np.asarray(start_enu, dtype=np.float64)
        top = start.copy()
        top[2] = max(pos[0][2], start[2] + config.takeoff_alt_m)
        pre = [start, top] if np.linalg.norm(top - pos[0]) > 1e-6 else [start]
        pos = pre + pos
        v0 = config.takeoff_m_s if start_speed_m_s is None else start_speed_m_s
        speed = [v0] * len(pre) + speed
        accept = [0.5] * len(pre) + accept
        hold = [0.0] * len(pre) + hold
        spray = [0.0] * len(pre) + spray
        index = [-1] * len(pre) + index
    if land_ground_up_m is not None:
        last = pos[-1].copy()
        last[2] = land_ground_up_m - 1.0
        pos.append(last)
        speed.append(config.land_m_s)
        accept.append(0.3)
        hold.append(0.0)
        spray.append(0.0)
        index.append(-1)
    # drop zero-length repeats (keep the later one's mission index)
    keep = [0]
    for i in range(1, len(pos)):
        if np.linalg.norm(pos[i] - pos[keep[-1]]) > 1e-6:
            keep.append(i)
        elif index[i] >= 0:
            keep[-1] = i
    if len(keep) < 2:
        raise SimulationError("the mission has no distance to fly: all waypoints coincide")
    wp_enu = np.array([pos[i] for i in keep])
    wp_ned = np.stack([wp_enu[:, 1], wp_enu[:, 0], -wp_enu[:, 2]], axis=-1)
    n = len(keep)
    wp_speed = np.array([speed[i] for i in keep])
    wp_hold = np.array([hold[i] for i in keep])
    wp_spray = np.array([spray[i] for i in keep])
    spray_rate = np.zeros(n)
    for i in range(n):
        if wp_spray[i] > 0.0:
            if wp_hold[i] <= 0.0:
                wp_hold[i] = wp_spray[i] / config.pump_l_s
            spray_rate[i] = wp_spray[i] / wp_hold[i]
    stop = np.zeros(n, dtype=np.bool_)
    corner_v = np.full(n, np.inf)
    stop[0] = stop[-1] = True
    if initial_speed_m_s > 0.0:
        stop[0] = False
    wp_accept = np.array([accept[i] for i in keep], dtype=np.float64)
    for i in range(1, n - 1):
        turn = _turn_deg(wp_ned[i - 1], wp_ned[i], wp_ned[i + 1])
        leg_v = max(wp_speed[i], wp_speed[i + 1])
        if config.fast_waypoints and wp_hold[i] <= 0.0:
            corner_v[i] = corner_speed_m_s(turn, wp_accept[i], config.accel_m_s2, leg_v)
            stop[i] = bool(corner_v[i] < config.creep_m_s)
        elif wp_hold[i] > 0.0 or turn > config.corner_stop_deg:
            stop[i] = True
        else:
            corner_v[i] = leg_v * (1.0 - turn / config.corner_stop_deg)
    points, wp_idx = enrich(wp_ned, config.spacing_m)
    seg_len = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg_len)])
    # per enriched segment: the speed of the leg it belongs to, limited vertically
    leg_of_seg = np.searchsorted(wp_idx, np.arange(1, len(points)), side="left")
    v_seg = wp_speed[leg_of_seg].astype(np.float64)
    tz = np.diff(points[:, 2]) / np.maximum(seg_len, 1e-12)
    up = tz < -1e-9
    down = tz > 1e-9
    v_seg[up] = np.minimum(v_seg[up], config.climb_m_s / -tz[up])
    v_seg[down] = np.minimum(v_seg[down], config.descent_m_s / tz[down])
    v = np.empty(len(points))
    v[0] = v_seg[0]
    v[1:] = v_seg
    v[1:-1] = np.minimum(v_seg[:-1], v_seg[1:])
    for i in range(n):
        j = wp_idx[i]
        v[j] = 0.0 if stop[i] else min(v[j], corner_v[i])
    if initial_speed_m_s > 0.0:
        v[0] = min(v[0], initial_speed_m_s)
    a = config.accel_m_s2
    for i in range(1, len(v)):  # accelerate out of stops
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * a * seg_len[i - 1]))
    for i in range(len(v) - 2, -1, -1):  # decelerate into stops
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * a * seg_len[i]))
    next_stop = np.empty(n, dtype=np.int64)
    nxt = n - 1
    for i in range(n - 1, -1, -1):
        if stop[i]:
            nxt = i
        next_stop[i] = nxt
    return GuidancePath(
        points_ned=points,
        s_m=s,
        speed_m_s=v,
        wp_ned=wp_ned,
        wp_s_m=s[wp_idx],
        wp_accept_m=wp_accept,
        wp_hold_s=wp_hold,
        wp_spray_l_s=spray_rate,
        wp_stop=stop,
        wp_next_stop=next_stop,
        mission_index=np.array([index[i] for i in keep], dtype=np.int64),
        lands=land_ground_up_m is not None,
    )


@njit(cache=True, inline="always", error_model="numpy")
def reference_update(
    points: FloatArray,
    s_m: FloatArray,
    speed_m_s: FloatArray,
    wp_ned: FloatArray,
    wp_s_m: FloatArray,
    wp_accept_m: FloatArray,
    wp_hold_s: FloatArray,
    wp_spray_l_s: FloatArray,
    wp_stop: npt.NDArray[np.bool_],
    wp_next_stop: npt.NDArray[np.int64],
    wp_min_dist_m: FloatArray,
    gs: FloatArray,
    pos_ned: FloatArray,
    dt_s: float,
    creep_m_s: float,
    leash_m: float,
    pos_ref_out: FloatArray,
    vel_ref_out: FloatArray,
    acc_ref_out: FloatArray,
) -> float:
    """Advance the reference by dt_s; write its position, velocity and along-path acceleration
    (the speed profile's slope times the speed); return the pump rate
    (l/s) wanted now. `gs` (N_GS,) is the guidance memory, `wp_min_dist_m` (n,) the closest
    approach so far to each waypoint (updated here)."""
    n = wp_ned.shape[0]
    k = int(gs[GS_K])
    for i in range(max(k - 1, 0), min(k + 1, n)):
        d = math.sqrt(
            (pos_ned[0] - wp_ned[i, 0]) ** 2
            + (pos_ned[1] - wp_ned[i, 1]) ** 2
            + (pos_ned[2] - wp_ned[i, 2]) ** 2
        )
        if d < wp_min_dist_m[i]:
            wp_min_dist_m[i] = d
    if gs[GS_PHASE] == PHASE_DONE:
        for c in range(3):
            pos_ref_out[c] = wp_ned[n - 1, c]
            vel_ref_out[c] = 0.0
            acc_ref_out[c] = 0.0
        return 0.0
    if gs[GS_PHASE] == PHASE_HOLD:
        for c in range(3):
            pos_ref_out[c] = wp_ned[k, c]
            vel_ref_out[c] = 0.0
            acc_ref_out[c] = 0.0
        gs[GS_HOLD] -= dt_s
        rate = wp_spray_l_s[k]
        if gs[GS_HOLD] <= 1e-9:
            if k >= n - 1:
                gs[GS_PHASE] = PHASE_DONE
            else:
                gs[GS_K] = k + 1
                gs[GS_PHASE] = PHASE_FOLLOW
        return float(rate)
    s = gs[GS_S]
    j = int(gs[GS_SEG])
    m = points.shape[0]
    s_lim = wp_s_m[wp_next_stop[k]]
    # reference speed at the carrot, interpolated on its segment
    seg = s_m[j + 1] - s_m[j]
    f = (s - s_m[j]) / seg if seg > 0.0 else 0.0
    v = speed_m_s[j] + f * (speed_m_s[j + 1] - speed_m_s[j])
    if v < creep_m_s:
        v = creep_m_s
    # leash: slow the carrot when the vehicle lags behind it
    cx = points[j, 0] + f * (points[j + 1, 0] - points[j, 0])
    cy = points[j, 1] + f * (points[j + 1, 1] - points[j, 1])
    cz = points[j, 2] + f * (points[j + 1, 2] - points[j, 2])
    lag = math.sqrt((cx - pos_ned[0]) ** 2 + (cy - pos_ned[1]) ** 2 + (cz - pos_ned[2]) ** 2)
    fade = (leash_m - lag) / (0.5 * leash_m)
    fade = 0.0 if fade < 0.0 else (1.0 if fade > 1.0 else fade)
    v *= fade
    s_new = s + v * dt_s
    at_stop = False
    if s_new >= s_lim:
        s_new = s_lim
        at_stop = True
    while j < m - 2 and s_m[j + 1] <= s_new:
        j += 1
    seg = s_m[j + 1] - s_m[j]
    f = (s_new - s_m[j]) / seg if seg > 0.0 else 0.0
    if f > 1.0:
        f = 1.0
    # along-path acceleration of the profile (dv/ds * v), only while the carrot runs freely
    acc = 0.0
    if seg > 0.0 and not at_stop and fade >= 1.0:
        acc = v * (speed_m_s[j + 1] - speed_m_s[j]) / seg
    for c in range(3):
        d = points[j + 1, c] - points[j, c]
        pos_ref_out[c] = points[j, c] + f * d
        vel_ref_out[c] = 0.0 if at_stop or seg <= 0.0 else v * d / seg
        acc_ref_out[c] = acc * d / seg if seg > 0.0 else 0.0
    gs[GS_S] = s_new
    gs[GS_SEG] = j
    # the selector: pass through non-stop waypoints, stop ones need the acceptance radius
    while k < n - 1 and not wp_stop[k] and s_new >= wp_s_m[k]:
        k += 1
    gs[GS_K] = k
    if at_stop and k == wp_next_stop[k]:
        d = math.sqrt(
            (pos_ned[0] - wp_ned[k, 0]) ** 2
            + (pos_ned[1] - wp_ned[k, 1]) ** 2
            + (pos_ned[2] - wp_ned[k, 2]) ** 2
        )
        if d <= wp_accept_m[k]:
            gs[GS_PHASE] = PHASE_HOLD
            gs[GS_HOLD] = wp_hold_s[k]
    return 0.0
