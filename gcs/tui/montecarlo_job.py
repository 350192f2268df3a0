"""The TUI's Monte-Carlo validation (issue 13), as plain functions (no Textual).

`monte_carlo_request` reads the operator's fields (runs, forecast wind, gusts) into a
`McRequest`; `fly_runs` flies its seeds one after the other in this process on the fast path
(gcs.validate.montecarlo.run_seeds, the same records as `gcs validate --runs N --serial`),
checking `cancel` between two runs so a cancel keeps the runs done; `summary_lines` and
`headline` turn gcs.validate.montecarlo.summarise's report into the panel's lines and the event
log's one line. The replay command is the one `gcs validate` prints for its worst runs.
"""

from __future__ import annotations

import shlex
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcs.errors import GcsError
from gcs.mission.items import Mission

if TYPE_CHECKING:
    from gcs.validate.montecarlo_flight import FastProblem
    from sim.scenario import Scenario

#: progress(runs done, runs asked), from the worker thread
Progress = Callable[[int, int], None]

MAX_RUNS = 10_000
GUSTS = ("none", "light", "moderate", "severe")
#: the panel's short names of gcs.validate.montecarlo.LIMITS, in its order
LIMIT_NAMES = {
    "completion": "completion",
    "cross_track": "cross-track",
    "terrain_clearance": "terrain",
    "obstacle_clearance": "obstacles",
    "battery_reserve": "battery",
    "fence": "fence",
}
WORST_SHOWN = 3


@dataclass(frozen=True, slots=True, kw_only=True)
class McRequest:
    """What the operator asked for: runs, the forecast as typed (CLI syntax), the gusts."""

    runs: int
    wind_speed: str  # "3-7" (m/s, uniform) or "5"
    wind_from: str  # "270+-20" (deg, uniform) or "270"
    gusts: str  # none / light / moderate / severe
    first_seed: int = 0

    def scenario(self) -> Scenario:
        """The sim.scenario.Scenario of these fields (as `gcs validate` builds it)."""
        from gcs.commands._montecarlo import parse_bearing, parse_range
        from gcs.validate.montecarlo_errors import MonteCarloError
        from sim.scenario import Dist, Scenario, ScenarioError

        try:
            mean, half = parse_range(self.wind_speed)
            deg, spread = parse_bearing(self.wind_from)
            return Scenario(
                wind_speed_m_s=Dist(kind="uniform" if half else "fixed", mean=mean, spread=half),
                wind_from_deg=Dist(kind="uniform" if spread else "fixed", mean=deg,
                                   spread=spread),
                gusts=self.gusts,
            )  # fmt: skip
        except (MonteCarloError, ScenarioError) as exc:
            raise GcsError(f"monte-carlo: {exc}") from None

    def seeds(self) -> list[int]:
        return list(range(self.first_seed, self.first_seed + self.runs))

    def scenario_text(self) -> str:
        """The scenario in one line, e.g. 'wind 3-7 m/s from 270±20°, light gusts, seeds 0-19'."""
        speed = self.wind_speed.replace(" ", "")
        bearing = self.wind_from.replace(" ", "").replace("+/-", "±").replace("+-", "±")
        gusts = "no gusts" if self.gusts == "none" else f"{self.gusts} gusts"
        last = self.first_seed + self.runs - 1
        seeds = f"seed {last}" if self.runs == 1 else f"seeds {self.first_seed}-{last}"
        return f"wind {speed} m/s from {bearing}°, {gusts}, {seeds}"

    def cli_args(self) -> list[str]:
        """The scenario as `gcs validate` options (for the replay command)."""
        return ["--wind-speed", self.wind_speed.replace(" ", ""),
                "--wind-from", self.wind_from.replace(" ", ""), "--gusts", self.gusts]  # fmt: skip


def monte_carlo_request(runs: str, wind_speed: str, wind_from: str, gusts: str) -> McRequest:
    """The operator's fields, checked (one-line GcsError). Blank wind fields: calm, from 270."""
    try:
        count = int(runs.strip())
    except ValueError:
        raise GcsError(f"monte-carlo runs: {runs!r} is not a whole number") from None
    if not 1 <= count <= MAX_RUNS:
        raise GcsError(f"monte-carlo runs: choose 1..{MAX_RUNS}, got {count}")
    gust = gusts.strip().lower() or "none"
    if gust not in GUSTS:
        raise GcsError(f"monte-carlo gusts: {gusts!r}, use one of {', '.join(GUSTS)}")
    request = McRequest(runs=count, wind_speed=wind_speed.strip() or "0",
                        wind_from=wind_from.strip() or "270", gusts=gust)  # fmt: skip
    request.scenario()  # the wind fields are checked now, on the UI thread
    return request


@dataclass(frozen=True, slots=True, kw_only=True)
class McOutcome:
    """The summary report (gcs.validate.montecarlo.summarise), what was asked, how it went."""

    report: dict[str, Any]
    request: McRequest
    drone: int
    cancelled: bool
    elapsed_s: float
    replay_base: tuple[str, ...]  # `gcs validate MISSION --dem DEM ...` without --seed

    def replay(self, seed: int) -> str:
        return shlex.join([*self.replay_base, "--seed", str(seed), "--plots", f"replay-{seed}"])


def _short(path: Path) -> str:
    """The path relative to the working folder when it is under it (the operator's shell is
    there: a shorter command), else as given."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except (ValueError, OSError):
        return str(path)


def replay_base(
    mission_path: Path, dem: Path, obstacles: Path | None, request: McRequest
) -> tuple[str, ...]:
    parts = ["gcs", "validate", _short(mission_path), "--dem", _short(dem)]
    if obstacles is not None:
        parts += ["--obstacles", _short(obstacles)]
    return (*parts, *request.cli_args())


def load(mission: Mission, dem: Path, obstacles: Path | None) -> FastProblem:
    """The terrain, obstacles and limits every run shares, read as `gcs validate` reads them
    (the default limits: the same as `v` and as `gcs validate` without limit options)."""
    from gcs.validate.montecarlo import load_problem

    return load_problem(mission, dem_path=dem, obstacles_path=obstacles)


def fly_runs(
    problem: FastProblem,
    scenario: Scenario,
    seeds: list[int],
    *,
    cancel: threading.Event,
    progress: Progress,
) -> tuple[list[Any], bool]:
    """The runs in seed order, one at a time in this thread (the serial loop of
    gcs.validate.montecarlo.run_serial, plus a cancel between two runs); (RunResults,
    cancelled)."""
    from gcs.validate.montecarlo import RunResult, run_seeds, warm_up

    warm_up()
    done: list[Any] = []
    for k, seed in enumerate(seeds):
        if cancel.is_set():
            return done, True
        (record,) = run_seeds(problem, scenario, [seed])
        done.append(RunResult.from_json(record))
        progress(k + 1, len(seeds))
    return done, cancel.is_set() and len(done) < len(seeds)


def run_monte_carlo(
    mission: Mission,
    *,
    drone: int,
    dem: Path,
    obstacles: Path | None,
    mission_path: Path,
    request: McRequest,
    cancel: threading.Event,
    progress: Progress,
) -> McOutcome:
    """Load, fly and summarise (the worker's whole job)."""
    from gcs.validate.montecarlo import summarise

    t0 = time.monotonic()
    problem = load(mission, dem, obstacles)
    results, cancelled = fly_runs(problem, request.scenario(), request.seeds(), cancel=cancel,
                                  progress=progress)  # fmt: skip
    base = replay_base(mission_path, dem, obstacles, request)
    outcome = McOutcome(report={}, request=request, drone=drone, cancelled=cancelled,
                        elapsed_s=time.monotonic() - t0, replay_base=base)  # fmt: skip
    report = summarise(results, limits=problem.limits, replay=outcome.replay) if results else {}
    return McOutcome(report=report, request=request, drone=drone, cancelled=cancelled,
                     elapsed_s=outcome.elapsed_s, replay_base=base)  # fmt: skip


# --- the operator's lines -------------------------------------------------------------------


def pct(p: dict[str, Any]) -> str:
    """'95.0% (76.4-99.1%) 19/20' from a Wilson interval's JSON (gcs.validate.stats)."""
    return (f"{100 * p['p']:.1f}% ({100 * p['low']:.1f}-{100 * p['high']:.1f}%) "
            f"{p['passed']}/{p['runs']}")  # fmt: skip


def _worst(entry: dict[str, Any], seed_word: bool = True) -> str:
    broken = ",".join(LIMIT_NAMES.get(k, k) for k in entry["broken"]) or "passed"
    return f"{'seed ' if seed_word else ''}{entry['seed']} {broken} ({entry['margin']:+.2f})"


def headline(outcome: McOutcome) -> str:
    """The event log's line."""
    report = outcome.report
    what = f"drone {outcome.drone}"
    if not report:
        return f"{what}: cancelled before the first run ended"
    s = report["success"]
    text = (f"{what}: success {100 * s['p']:.1f}% (95% interval {100 * s['low']:.1f}-"
            f"{100 * s['high']:.1f}%, {s['passed']}/{s['runs']}), "
            f"{outcome.request.scenario_text()}")  # fmt: skip
    if outcome.cancelled:
        text += f", cancelled after {report['runs']} of {outcome.request.runs} runs"
    worst = report["worst_runs"]
    if worst and worst[0]["broken"]:
        text += f"; worst {_worst(worst[0])}"
    return text


def limit_lines(limits: dict[str, dict[str, Any]], width: int) -> list[str]:
    """Each limit's interval, two a line; without the passed/runs counts when two full cells
    do not fit `width` columns (the side panel shown beside the map), one a line below that."""
    for counts in (True, False):
        cells = [f"{LIMIT_NAMES.get(k, k):<11} {pct(p) if counts else pct(p).rsplit(' ', 1)[0]}"
                 for k, p in limits.items()]  # fmt: skip
        cell = max(len(c) for c in cells)
        if 2 * cell + 2 <= width:
            return ["  ".join(c.ljust(cell) for c in cells[k : k + 2]).rstrip()
                    for k in range(0, len(cells), 2)]  # fmt: skip
    return cells


def summary_lines(outcome: McOutcome, *, mission_saved: bool = True, width: int = 78) -> list[str]:
    """The summary panel: the headline numbers, the scenario, each limit (two a line in
    `width` columns), the worst seeds with the limit they broke (margin: how close to the
    tightest limit, < 0 broken), the replay command of the worst one."""
    report, request = outcome.report, outcome.request
    if not report:
        return [f"Monte-Carlo drone {outcome.drone}: cancelled before the first run ended",
                f"scenario: {request.scenario_text()}"]  # fmt: skip
    runs = report["runs"]
    stopped = f" (cancelled: {runs} of {request.runs})" if outcome.cancelled else ""
    lines = [
        f"Monte-Carlo drone {outcome.drone}: {runs} runs{stopped} in {outcome.elapsed_s:.1f} s"
        f", success {pct(report['success'])}",
        f"scenario: {request.scenario_text()}",
        *limit_lines(report["limits"], width),
    ]
    worst = report["worst_runs"][:WORST_SHOWN]
    lines.append("worst seeds: " + ", ".join(_worst(w, seed_word=False) for w in worst))
    if worst:
        note = "" if mission_saved else " (save it with s first)"
        lines.append(f"replay{note}: {worst[0]['replay']}")
    return lines
