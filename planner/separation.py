"""How close several drones come to each other in the air when they fly their planned sorties,
and the start delay that keeps them apart.

Each drone's plan becomes a timeline: from its pad on the ground, a climb to the first
waypoint (CLIMB_RATE_M_S), every leg at the cruise speed, the hover over each plant, a descent
at the end of each trip and REFILL_S on the ground between trips. The timelines are sampled
together every STEP_S; a drone that has finished stays on its pad. This is the planner's
kinematic model (the flight brakes and turns, so real times run a few per cent longer): a
margin, not a guarantee; `gcs validate` flies each mission for the real thing.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from planner.geo import FloatArray
from planner.route import CLIMB_RATE_M_S, Route

STEP_S = 0.25
REFILL_S = 60.0  # on the ground at a depot between two trips (refill and battery swap)
MAX_DELAY_S = 600.0
DELAY_STEP_S = 5.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Separation:
    """The closest approach of two drones (1-based) in the air: distance, when, and where."""

    distance_m: float
    t_s: float
    drones: tuple[int, int]


def timeline(route: Route, drone: int) -> tuple[FloatArray, FloatArray]:
    """(t (m,), position (m, 3)) of one drone's planned flight, from its pad at t = 0."""
    pad = route.launch_of(drone)
    times = [0.0]
    points = [np.asarray(pad, dtype=np.float64)]
    speed = route.speed_m_s

    def go(to: FloatArray, duration_s: float) -> None:
        times.append(times[-1] + max(duration_s, 0.0))
        points.append(np.asarray(to, dtype=np.float64))

    sorties = route.sorties_of(drone)
    for k, sortie in enumerate(sorties):
        track = sortie.legs[0].path_enu
        go(track[0], abs(float(track[0][2] - points[-1][2])) / CLIMB_RATE_M_S)
        for j, leg in enumerate(sortie.legs):
            for a, b in itertools.pairwise(leg.path_enu):
                go(b, float(np.linalg.norm(b - a)) / speed)
            if j < len(sortie.target_index):
                go(points[-1], float(route.hover_s[sortie.target_index[j]]))
        if sortie.end_depot == 0:
            ground = np.asarray(pad, dtype=np.float64)
        else:  # a refill depot: its waypoint is takeoff_alt_m above its ground
            depot = route.depots_enu[sortie.end_depot]
            ground = np.array([depot[0], depot[1], depot[2] - route.takeoff_alt_m])
        go(ground, abs(float(points[-1][2] - ground[2])) / CLIMB_RATE_M_S)
        if k < len(sorties) - 1:
            go(ground, REFILL_S)
    return np.array(times), np.vstack(points)


def _sample(t: FloatArray, pos: FloatArray, at: FloatArray) -> FloatArray:
    return np.column_stack([np.interp(at, t, pos[:, i]) for i in range(3)])


def closest_approach(route: Route, delays_s: dict[int, float] | None = None) -> Separation | None:
    """The closest two drones come while at least one is in the air (None with one drone);
    delays_s: a start delay (s) per drone (1-based), drone 1 first."""
    drones = sorted({s.drone for s in route.sorties})
    if len(drones) < 2:
        return None
    delays = delays_s or {}
    lines = {d: timeline(route, d) for d in drones}
    end = max(float(t[-1]) + delays.get(d, 0.0) for d, (t, _) in lines.items())
    at = np.arange(0.0, end + STEP_S, STEP_S)
    where = {d: _sample(t + delays.get(d, 0.0), p, at) for d, (t, p) in lines.items()}
    pads = {d: route.launch_of(d) for d in drones}
    best: Separation | None = None
    for a, b in itertools.combinations(drones, 2):
        gap = np.linalg.norm(where[a] - where[b], axis=1)
        flying = (np.linalg.norm(where[a] - pads[a], axis=1) > 0.5) | (
            np.linalg.norm(where[b] - pads[b], axis=1) > 0.5
        )
        if not flying.any():
            continue
        gap = np.where(flying, gap, np.inf)
        k = int(np.argmin(gap))
        if best is None or gap[k] < best.distance_m:
            best = Separation(distance_m=float(gap[k]), t_s=float(at[k]), drones=(a, b))
    return best


def stagger(route: Route, separation_m: float) -> dict[int, float] | None:
    """Start delays (s) for drones 2..K, in steps of DELAY_STEP_S, each the smallest that keeps
    every pair at least separation_m apart given the earlier ones; None when no delay up to
    MAX_DELAY_S does (then only separate areas would)."""
    drones = sorted({s.drone for s in route.sorties})
    delays: dict[int, float] = {}
    for d in drones[1:]:
        for delay in np.arange(0.0, MAX_DELAY_S + DELAY_STEP_S, DELAY_STEP_S):
            trial = {**delays, d: float(delay)}
            sub = _subset(route, [x for x in drones if x <= d])
            sep = closest_approach(sub, trial)
            if sep is None or sep.distance_m >= separation_m:
                delays[d] = float(delay)
                break
        else:
            return None
    return delays


def _subset(route: Route, drones: list[int]) -> Route:
    from dataclasses import replace

    return replace(route, sorties=tuple(s for s in route.sorties if s.drone in drones))
