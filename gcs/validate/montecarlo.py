"""Monte-Carlo validation of a mission: N seeded flights in a Scenario's spread of conditions.

Run `seed` draws its conditions from the scenario (sim.scenario.Scenario.draw: the same seed
gives the same flight on any machine), flies the mission on the fast path
(gcs.validate.montecarlo_flight: the compiled 6-DoF model in-process, judged by
gcs.validate.judge) and gives a small record (`RunResult`): completed, pass/fail per limit,
the key metrics, the drawn conditions. `monte_carlo(...)` runs seeds `first_seed ..
first_seed + runs - 1` serially or on Dask (gcs.validate.montecarlo_dask) and summarises them
(`summarise`): the probability that a flight passes every limit, and each limit alone, with
Wilson 95 % intervals (gcs.validate.stats), the metric distributions, and the worst runs by
seed, each with the command that replays it.

Limits: completion (every waypoint reached, landed), cross_track (max <= max_cross_track_m),
terrain_clearance (min >= min_terrain_clearance_m), obstacle_clearance (min >=
min_obstacle_clearance_m), battery_reserve (left >= min_battery_left_pct), fence (never outside
the uploaded geofence or above its ceiling).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gcs.mission.items import Mission
from gcs.validate.judge import ValidationLimits
from gcs.validate.montecarlo_errors import MonteCarloError
from gcs.validate.montecarlo_flight import FastProblem, fly_run
from gcs.validate.stats import wilson
from sim.scenario import Scenario

__all__ = [
    "LIMITS",
    "METRICS",
    "MonteCarloError",
    "MonteCarloResult",
    "RunResult",
    "load_problem",
    "monte_carlo",
    "run_seeds",
    "summarise",
]

log = logging.getLogger(__name__)

LIMITS = (
    "completion",
    "cross_track",
    "terrain_clearance",
    "obstacle_clearance",
    "battery_reserve",
    "fence",
)
METRICS = (
    "max_cross_track_m",
    "rms_cross_track_m",
    "min_terrain_clearance_m",
    "min_obstacle_clearance_m",
    "battery_left_pct",
    "energy_wh",
    "flight_time_s",
    "distance_m",
    "max_fence_breach_m",
)


@dataclass(frozen=True, slots=True, kw_only=True)
class RunResult:
    """One run: its seed, whether it passed everything, each limit, metrics, conditions."""

    seed: int
    completed: bool
    passed: bool
    limits: dict[str, bool]
    metrics: dict[str, float | None]
    params: dict[str, object]
    exit_status: str
    problems: tuple[str, ...] = ()
    wall_s: float = 0.0

    def to_json(self) -> dict[str, object]:
        return {"seed": self.seed, "completed": self.completed, "passed": self.passed,
                "exit_status": self.exit_status, "limits": dict(self.limits),
                "metrics": dict(self.metrics), "params": dict(self.params),
                "problems": list(self.problems), "wall_s": round(self.wall_s, 4)}  # fmt: skip

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> RunResult:
        return cls(seed=int(data["seed"]), completed=bool(data["completed"]),
                   passed=bool(data["passed"]), limits=dict(data["limits"]),
                   metrics=dict(data["metrics"]), params=dict(data["params"]),
                   exit_status=str(data["exit_status"]), problems=tuple(data["problems"]),
                   wall_s=float(data["wall_s"]))  # fmt: skip

    def same_flight(self, other: RunResult) -> bool:
        """The same outcome and metrics (wall time aside): what reproducibility promises."""
        return (self.seed, self.completed, self.passed, self.limits, self.metrics,
                self.params, self.exit_status, self.problems) == (
                other.seed, other.completed, other.passed, other.limits, other.metrics,
                other.params, other.exit_status, other.problems)  # fmt: skip


def load_problem(
    mission: Mission,
    *,
    dem_path: str | Path,
    obstacles_path: str | Path | None = None,
    limits: ValidationLimits | None = None,
) -> FastProblem:
    """The terrain (anchored at the mission's home, as validate_mission reads it), the obstacle
    voxels and the limits every run shares."""
    from gcs.validate.run import _at_home, _solid_for, mission_area_enu
    from planner.obstacles import read_obstacles
    from planner.terrain import load_dem

    if not mission.items:
        raise MonteCarloError("the mission has no items: nothing to fly")
    home = (mission.home_lat_deg, mission.home_lon_deg)
    terrain = load_dem(dem_path, home_lat_lon=home, area_enu=mission_area_enu(mission))
    obstacles = read_obstacles(obstacles_path, terrain.origin) if obstacles_path else None
    terrain, obstacles = _at_home(terrain, obstacles, home)
    solid = _solid_for(terrain, None, obstacles)
    return FastProblem(mission=mission, terrain=terrain, solid=solid, obstacles=obstacles,
                       limits=limits or ValidationLimits())  # fmt: skip


def run_one(problem: FastProblem, scenario: Scenario, seed: int) -> RunResult:
    """Fly run `seed` on the fast path and reduce it to its record."""
    params = scenario.draw(seed)
    flown = fly_run(problem, params)
    r = flown.report
    metrics = {k: (None if r.get(k) is None else float(r[k])) for k in METRICS}
    total = int(r["waypoints_total"])
    metrics["waypoints_reached_frac"] = int(r["waypoints_reached"]) / total if total else 1.0
    return RunResult(
        seed=seed, completed=bool(r["completed"]), passed=all(flown.limits_passed.values()),
        limits=dict(flown.limits_passed), metrics=metrics, params=params.to_json(),
        exit_status=str(r["exit_status"]), problems=flown.problems,
        wall_s=float(r["wall_time_s"]),
    )  # fmt: skip


def run_seeds(
    problem: FastProblem, scenario: Scenario, seeds: Sequence[int]
) -> list[dict[str, object]]:
    """A batch of runs (a Dask task): their records as JSON-able dicts, in seed order. A run
    that raises becomes a failed record instead of failing the batch."""
    out = []
    for seed in seeds:
        try:
            out.append(run_one(problem, scenario, int(seed)).to_json())
        except Exception as exc:  # one bad run must not lose its batch
            log.exception("run %d failed", seed)
            out.append(_failed(int(seed), scenario, f"{type(exc).__name__}: {exc}").to_json())
    return out


def _failed(seed: int, scenario: Scenario, why: str) -> RunResult:
    return RunResult(seed=seed, completed=False, passed=False,
                     limits={k: False for k in LIMITS}, metrics={k: None for k in METRICS},
                     params=scenario.draw(seed).to_json(), exit_status="error",
                     problems=(why,))  # fmt: skip


def warm_up() -> float:
    """Load (or compile) the flight model in this process: a few simulated milliseconds.
    Returns the seconds it took (numba's on-disk cache makes it short after the first time)."""
    from sim.vehicle import make_vehicle

    t0 = time.perf_counter()
    make_vehicle().advance(0.002)
    return time.perf_counter() - t0


# --- summary ----------------------------------------------------------------------------


def _distribution(values: Iterable[float | None]) -> dict[str, object]:
    v = np.array([x for x in values if x is not None and math.isfinite(x)], dtype=np.float64)
    if not len(v):
        return {"n": 0}
    q = np.percentile(v, [1, 5, 25, 50, 75, 95, 99])
    keys = ("p01", "p05", "p25", "p50", "p75", "p95", "p99")
    return {"n": int(len(v)), "mean": round(float(v.mean()), 4), "std": round(float(v.std()), 4),
            "min": round(float(v.min()), 4), "max": round(float(v.max()), 4),
            **{k: round(float(x), 4) for k, x in zip(keys, q, strict=True)}}  # fmt: skip


def margin(result: RunResult, limits: ValidationLimits) -> float:
    """How close run came to its tightest limit, as a fraction (< 0: broken). A run that did not
    complete counts -1 less the share of waypoints it missed (an error -3), so those come first
    among the worst, the earliest stops first."""
    if result.exit_status == "error":
        return -3.0
    if not result.completed:
        frac = result.metrics.get("waypoints_reached_frac")
        return -1.0 - (1.0 - float(frac if frac is not None else 0.0))
    m = result.metrics
    margins = [1.0]
    if m.get("max_cross_track_m") is not None and limits.max_cross_track_m > 0:
        margins.append(1.0 - float(m["max_cross_track_m"] or 0.0) / limits.max_cross_track_m)
    if m.get("min_terrain_clearance_m") is not None and limits.min_terrain_clearance_m > 0:
        margins.append(float(m["min_terrain_clearance_m"] or 0.0)
                       / limits.min_terrain_clearance_m - 1.0)  # fmt: skip
    if m.get("min_obstacle_clearance_m") is not None and limits.min_obstacle_clearance_m > 0:
        margins.append(float(m["min_obstacle_clearance_m"] or 0.0)
                       / limits.min_obstacle_clearance_m - 1.0)  # fmt: skip
    if m.get("battery_left_pct") is not None and limits.min_battery_left_pct > 0:
        margins.append(float(m["battery_left_pct"] or 0.0) / limits.min_battery_left_pct - 1.0)
    if m.get("max_fence_breach_m") is not None:
        margins.append(min(1.0, -float(m["max_fence_breach_m"] or 0.0)))
    return float(min(margins))


def summarise(
    results: Sequence[RunResult],
    *,
    limits: ValidationLimits,
    confidence: float = 0.95,
    worst: int = 5,
    replay: Callable[[int], str] | None = None,
) -> dict[str, object]:
    """Success probabilities (overall and per limit, Wilson intervals), metric distributions
    and the worst runs (tightest margin first), from records in any order."""
    ordered = sorted(results, key=lambda r: r.seed)
    n = len(ordered)
    overall = wilson(sum(r.passed for r in ordered), n, confidence)
    per_limit = {k: wilson(sum(bool(r.limits.get(k)) for r in ordered), n, confidence).to_json()
                 for k in LIMITS}  # fmt: skip
    distributions = {k: _distribution(r.metrics.get(k) for r in ordered) for k in METRICS}
    ranked = sorted(ordered, key=lambda r: (margin(r, limits), r.seed))[:worst]
    worst_runs = []
    for r in ranked:
        entry: dict[str, object] = {"seed": r.seed, "margin": round(margin(r, limits), 4),
                                    "passed": r.passed, "exit_status": r.exit_status,
                                    "broken": [k for k in LIMITS if not r.limits.get(k)],
                                    "metrics": r.metrics, "params": r.params,
                                    "problems": list(r.problems)}  # fmt: skip
        if replay is not None:
            entry["replay"] = replay(r.seed)
        worst_runs.append(entry)
    return {
        "runs": n,
        "success": overall.to_json(),
        "limits": per_limit,
        "distributions": distributions,
        "worst_runs": worst_runs,
        "exit_status": {s: sum(r.exit_status == s for r in ordered)
                        for s in sorted({r.exit_status for r in ordered})},
    }


# --- the whole validation ------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class MonteCarloResult:
    """The report (JSON-able), the records by seed, and how the runs were executed."""

    report: dict[str, Any]
    results: tuple[RunResult, ...]
    stopped_early: bool = False
    sample: tuple[dict[str, Any], ...] = field(default=())


def seeds_for(runs: int, first_seed: int) -> list[int]:
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
        raise MonteCarloError(f"the number of runs must be a whole number >= 1, got {runs!r}")
    if isinstance(first_seed, bool) or not isinstance(first_seed, int) or first_seed < 0:
        raise MonteCarloError(f"the first seed must be a whole number >= 0, got {first_seed!r}")
    return list(range(first_seed, first_seed + runs))


def run_serial(
    problem: FastProblem,
    scenario: Scenario,
    seeds: Sequence[int],
    *,
    max_runtime_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[dict[int, RunResult], bool]:
    """The single-process loop (the reference the Dask runner must match)."""
    out: dict[int, RunResult] = {}
    t0 = time.monotonic()
    for k, seed in enumerate(seeds):
        if max_runtime_s is not None and time.monotonic() - t0 > max_runtime_s:
            return out, True
        (record,) = run_seeds(problem, scenario, [seed])
        out[seed] = RunResult.from_json(record)
        if progress is not None:
            progress(k + 1, len(seeds))
    return out, False


def monte_carlo(
    problem: FastProblem,
    scenario: Scenario,
    *,
    runs: int,
    first_seed: int = 0,
    serial: bool = False,
    scheduler: str | None = None,
    workers: int | None = None,
    max_runtime_s: float | None = None,
    batch_size: int | None = None,
    progress: Callable[[int, int], None] | None = None,
    replay: Callable[[int], str] | None = None,
) -> MonteCarloResult:
    """Fly `runs` seeded runs and summarise them (see the module docstring)."""
    seeds = seeds_for(runs, first_seed)
    if max_runtime_s is not None and not (math.isfinite(max_runtime_s) and max_runtime_s > 0):
        raise MonteCarloError(f"--max-runtime must be a positive number of seconds, got "
                              f"{max_runtime_s}")  # fmt: skip
    t0 = time.perf_counter()
    execution: dict[str, object]
    if serial:
        warm_up()
        done, stopped = run_serial(problem, scenario, seeds, max_runtime_s=max_runtime_s,
                                   progress=progress)  # fmt: skip
        execution = {"mode": "serial", "workers": 1}
    else:
        from gcs.validate.montecarlo_dask import run_dask

        outcome = run_dask(problem, scenario, seeds, scheduler=scheduler, workers=workers,
                           max_runtime_s=max_runtime_s, batch_size=batch_size,
                           progress=progress)  # fmt: skip
        done, stopped = outcome.results, outcome.stopped_early
        execution = {"mode": "dask", "scheduler": outcome.scheduler, "workers": outcome.workers,
                     "batch_size": outcome.batch_size, "tasks": outcome.tasks,
                     "failed_tasks": outcome.failed_tasks,
                     "duplicates_discarded": outcome.duplicates}  # fmt: skip
    wall = time.perf_counter() - t0
    results = tuple(done[s] for s in seeds if s in done)
    report = summarise(results, limits=problem.limits, replay=replay)
    report.update({
        "requested_runs": runs,
        "first_seed": first_seed,
        "stopped_early": stopped,
        "missing_seeds": len(seeds) - len(results),
        "wall_time_s": round(wall, 3),
        "runs_per_s": round(len(results) / wall, 3) if wall > 0 else None,
        "execution": execution,
        "scenario": scenario.to_json(),
        "limits_used": {k: getattr(problem.limits, k)
                        for k in ValidationLimits.__dataclass_fields__},
        "flight_model": "fast path: sim.vehicle compiled 6-DoF model in-process",
    })  # fmt: skip
    if stopped:
        report["note"] = (f"stopped by --max-runtime after {len(results)} of {runs} runs; the "
                          "numbers are over the runs that finished")  # fmt: skip
    return MonteCarloResult(report=report, results=results, stopped_early=stopped)
