"""The Monte-Carlo sample flown both ways: the fast path and the full SITL over MAVLink.

`sample_seeds(seeds, k)` picks k seeds evenly spread over the finished ones (the same list gives
the same sample). For each, `compare(...)` flies the run's whole draw (sim.scenario.RunParams)

- on the fast path (gcs.validate.montecarlo_flight.fly_run: what the Monte-Carlo counted),
- in the SITL (gcs.validate.run.validate_mission: upload, arm, AUTO over loopback MAVLink)
  with the same wind (mean and Dryden gusts, the same seed and airspeed scale), the run's
  airframe (dry mass, inertia, battery capacity) and its navigation error: the SITL has no
  estimator error of its own, so the mission it flies is moved by the error each waypoint
  had on the fast path (montecarlo_flight.nav_shifted_mission) and the flight is judged
  against the plan,

and reports both with the differences SITL - fast of the key metrics. What still differs:
the SITL's gusts run on from boot through every sortie (the fast path restarts them at each
takeoff), the SITL's AUTO logic (ArduCopter's S-curve arrival, takeoff, landing detection)
against sim.guidance's selector; see the README's Monte-Carlo section for the measured sizes.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from gcs.validate.montecarlo_flight import (
    FastProblem,
    fly_run,
    gust_airspeed_m_s,
    nav_shifted_mission,
)
from sim.scenario import Scenario

__all__ = ["compare", "sample_seeds"]

log = logging.getLogger(__name__)
_COMPARED = ("max_cross_track_m", "rms_cross_track_m", "min_terrain_clearance_m",
             "min_obstacle_clearance_m", "battery_left_pct", "energy_wh", "flight_time_s",
             "distance_m")  # fmt: skip


def sample_seeds(seeds: Sequence[int], k: int) -> list[int]:
    """k seeds evenly spread over sorted `seeds` (all of them when k >= len)."""
    ordered = sorted(set(seeds))
    if k <= 0 or not ordered:
        return []
    if k >= len(ordered):
        return ordered
    if k == 1:
        return [ordered[0]]
    return sorted({ordered[round(i * (len(ordered) - 1) / (k - 1))] for i in range(k)})


def _pick(report: dict[str, Any]) -> dict[str, Any]:
    return {"completed": report.get("completed"), "exit_status": report.get("exit_status"),
            **{k: report.get(k) for k in _COMPARED}}  # fmt: skip


def compare(
    problem: FastProblem,
    scenario: Scenario,
    seeds: Sequence[int],
    *,
    speedup: float = 1000.0,
    progress: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Each sampled seed flown both ways with its whole draw (see the module docstring)."""
    from gcs.validate.run import validate_mission

    out = []
    for k, seed in enumerate(seeds):
        params = scenario.draw(seed)
        fast = fly_run(problem, params)
        flown = nav_shifted_mission(problem.mission, problem.terrain, fast.nav_error_by_seq)
        sitl = validate_mission(
            problem.mission, terrain=problem.terrain, obstacles=problem.obstacles,
            wind=params.wind(gust_airspeed_m_s(problem.mission)), speedup=speedup,
            limits=problem.limits, airframe=params.airframe_params(),
            flown_mission=flown if flown is not problem.mission else None,
        ).report  # fmt: skip
        diff = {}
        for key in _COMPARED:
            a, b = sitl.get(key), fast.report.get(key)
            diff[key] = None if a is None or b is None else round(float(a) - float(b), 3)
        nav = list(fast.nav_error_by_seq.values())
        out.append({
            "seed": seed,
            "params": params.to_json(),
            "nav_error_max_m": round(max((float(np.hypot(e[0], e[1])) for e in nav),
                                         default=0.0), 3),
            "fast": {**_pick(fast.report), "passed": not fast.problems,
                     "limits": dict(fast.limits_passed)},
            "sitl": {**_pick(sitl), "passed": sitl.get("passed"),
                     "real_time_factor": sitl.get("real_time_factor"),
                     "flight_model": sitl.get("flight_model")},
            "sitl_minus_fast": diff,
            "agree_completion": bool(sitl.get("completed")) == bool(fast.report.get("completed")),
        })  # fmt: skip
        if progress is not None:
            progress(k + 1, len(seeds))
    return out
