"""The Monte-Carlo sample flown both ways: the fast path and the full SITL over MAVLink.

`sample_seeds(seeds, k)` picks k seeds evenly spread over the finished ones (the same list gives
the same sample). For each, `compare(...)` flies

- the fast path with the run's full draw (what the Monte-Carlo counted),
- the fast path with the run's wind only (nominal mass and battery, no navigation error),
- the SITL (gcs.validate.run.validate_mission: upload, arm, AUTO over loopback MAVLink) with
  the run's wind: validate_mission takes no airframe or sensor errors, so the like-for-like
  comparison is with the second,

and reports the differences SITL - fast (wind only) of the key metrics.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable, Sequence
from typing import Any

from gcs.validate.montecarlo import METRICS, run_one
from gcs.validate.montecarlo_flight import FastProblem, fly_run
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
    """Each sampled seed flown both ways (see the module docstring)."""
    from gcs.validate.run import validate_mission

    out = []
    for k, seed in enumerate(seeds):
        params = scenario.draw(seed)
        full = run_one(problem, scenario, seed)
        base = scenario.draw(seed)
        nominal = dataclasses.replace(
            base, dry_mass_kg=_base_mass(scenario), battery_wh=_base_battery(scenario),
            nav_sigma_m=(0.0, 0.0, 0.0),
        )  # fmt: skip
        wind_only = fly_run(problem, nominal).report
        sitl = validate_mission(
            problem.mission, terrain=problem.terrain, obstacles=problem.obstacles,
            wind=params.wind(problem.mission.cruise_speed_m_s), speedup=speedup,
            limits=problem.limits,
        ).report  # fmt: skip
        diff = {}
        for key in _COMPARED:
            a, b = sitl.get(key), wind_only.get(key)
            diff[key] = None if a is None or b is None else round(float(a) - float(b), 3)
        out.append({
            "seed": seed,
            "fast": {"completed": full.completed,
                     **{m: full.metrics.get(m) for m in METRICS if m in _COMPARED}},
            "fast_wind_only": _pick(wind_only),
            "sitl": {**_pick(sitl), "passed": sitl.get("passed"),
                     "real_time_factor": sitl.get("real_time_factor")},
            "sitl_minus_fast": diff,
            "agree_completion": bool(sitl.get("completed")) == bool(wind_only.get("completed")),
        })  # fmt: skip
        if progress is not None:
            progress(k + 1, len(seeds))
    return out


def _base_mass(scenario: Scenario) -> float:
    from sim.params import AIRFRAMES

    return AIRFRAMES[scenario.airframe].dry_mass_kg


def _base_battery(scenario: Scenario) -> float:
    from sim.params import AIRFRAMES

    return AIRFRAMES[scenario.airframe].battery_wh
