"""`gcs validate MISSION.plan --dem DEM --runs N ...`: Monte-Carlo validation, and the replay of
one run (`--seed K` without --runs).

    gcs validate M.plan --dem D [--obstacles G] --runs N
        [--scenario FILE.json | --wind-speed LO-HI --wind-from DEG+-SPREAD
         --gusts none|light|moderate|severe --gnss-h M --gnss-v M --baro M
         --height-source baro|gnss
         --mass-spread PCT --battery-spread PCT]
        [--scheduler tcp://HOST:8786] [--workers K] [--serial] [--max-runtime S] [--seed K]
        [--sitl-sample M] [--min-battery PCT] [--report R.json] [--plots DIR]

Exit 0 when every finished run passed, 1 when some broke a limit, 2 on bad input (one line).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from pathlib import Path
from typing import Any

from gcs.validate.montecarlo_errors import MonteCarloError

__all__ = ["add_arguments", "run", "scenario_from_args", "wanted"]

_DIST_ARGS = ("wind_speed", "wind_from", "gusts", "gnss_h", "gnss_v", "height_source", "baro",
              "mass_spread", "battery_spread")  # fmt: skip


_OPTIONS = (
    ("--runs", "N", "number of seeded flights (enables the Monte-Carlo)"),
    ("--scenario", "FILE.json", "scenario JSON (sim.scenario.Scenario keys, 'limits')"),
    ("--wind-speed", "LO-HI", "wind speed range LO-HI m/s (uniform), or one value"),
    ("--wind-from", "DEG+-SPREAD", "wind direction DEG+-SPREAD (uniform), e.g. 270+-20"),
    ("--gusts", "INTENSITY", "Dryden gusts: none, light, moderate, severe"),
    ("--gnss-h", "M", "GNSS horizontal error sd, m"),
    ("--gnss-v", "M", "GNSS vertical error sd, m (the height with --height-source gnss)"),
    ("--height-source", "SOURCE", "the EKF's height source: baro (default) or gnss"),
    ("--baro", "M", "barometer height error sd, m"),
    ("--mass-spread", "PCT", "dry mass sd, percent of the airframe's"),
    ("--battery-spread", "PCT", "battery capacity sd, percent of the airframe's"),
    ("--min-battery", "PCT", "battery reserve limit, percent left (15)"),
    ("--scheduler", "URL", "Dask scheduler address, e.g. tcp://HOST:8786"),
    ("--workers", "K", "LocalCluster workers (default: one per core)"),
    ("--max-runtime", "S", "stop after S seconds and report what finished"),
    ("--seed", "K", "first seed (with --runs; default 0), or the run to replay"),
    ("--sitl-sample", "M", "runs also flown in the SITL over MAVLink (default 3)"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The Monte-Carlo options of `gcs validate` (strings, checked in `run` for one-line errors)."""
    g = parser.add_argument_group("Monte-Carlo validation (with --runs N; --seed K alone replays)")
    for flag, metavar, text in _OPTIONS:
        g.add_argument(flag, metavar=metavar, help=text)
    g.add_argument("--serial", action="store_true", help="one process, no Dask")
    g.add_argument("--batch-size", help=argparse.SUPPRESS)


def wanted(args: argparse.Namespace) -> bool:
    """Monte-Carlo or replay requested."""
    return args.runs is not None or args.seed is not None


def _int(text: str | None, what: str, *, low: int, default: int) -> int:
    if text is None:
        return default
    try:
        value = int(str(text).strip())
    except ValueError:
        raise MonteCarloError(f"{what} must be a whole number, got {text!r}") from None
    if value < low:
        raise MonteCarloError(f"{what} must be >= {low}, got {value}")
    return value


def _float(text: str | None, what: str, *, positive: bool = False) -> float | None:
    if text is None:
        return None
    try:
        value = float(str(text).strip())
    except ValueError:
        raise MonteCarloError(f"{what} must be a number, got {text!r}") from None
    if not math.isfinite(value) or value < 0.0 or (positive and value == 0.0):
        raise MonteCarloError(f"{what} must be a {'positive' if positive else '>= 0'} number, "
                              f"got {text!r}")  # fmt: skip
    return value


_NUM = r"\s*([-+]?\d+(?:\.\d*)?|[-+]?\.\d+)\s*"


def parse_range(text: str) -> tuple[float, float]:
    """'3-7' -> (mean 5, half-width 2); '5' -> (5, 0)."""
    m = re.fullmatch(_NUM + r"(?:-" + _NUM + r")?", text)
    if not m:
        raise MonteCarloError(f"--wind-speed must be LO-HI in m/s (e.g. 3-7), got {text!r}")
    lo = float(m.group(1))
    hi = float(m.group(2)) if m.group(2) is not None else lo
    if lo < 0 or hi < lo:
        raise MonteCarloError(f"--wind-speed {text!r}: need 0 <= LO <= HI")
    return (lo + hi) / 2.0, (hi - lo) / 2.0


def parse_bearing(text: str) -> tuple[float, float]:
    """'270+-20' or '270±20' -> (270, 20); '270' -> (270, 0)."""
    m = re.fullmatch(_NUM + r"(?:(?:\+-|±|\+/-)" + _NUM + r")?", text)
    if not m:
        raise MonteCarloError(f"--wind-from must be DEG+-SPREAD (e.g. 270+-20), got {text!r}")
    deg = float(m.group(1))
    spread = float(m.group(2)) if m.group(2) is not None else 0.0
    if not (-360.0 <= deg <= 360.0 and 0.0 <= spread <= 180.0):
        raise MonteCarloError(f"--wind-from {text!r}: a bearing and a spread of 0..180 deg")
    return deg, spread


def scenario_from_args(args: argparse.Namespace) -> tuple[Any, dict[str, float]]:
    """(Scenario, limit overrides from the scenario file). Any problem: MonteCarloError."""
    from sim.params import AIRFRAMES
    from sim.scenario import Dist, Scenario, ScenarioError

    try:
        if args.scenario:
            if any(getattr(args, a, None) is not None for a in _DIST_ARGS):
                raise MonteCarloError("give either --scenario or the --wind-speed/--gusts/... "
                                      "options, not both")  # fmt: skip
            try:
                text = Path(args.scenario).read_text()
            except (OSError, UnicodeDecodeError) as exc:
                raise MonteCarloError(f"cannot read the scenario {args.scenario}: {exc}") from None
            scenario = Scenario.from_json(text)
            data = json.loads(text)
            limits = data.get("limits", {}) if isinstance(data, dict) else {}
            if not isinstance(limits, dict) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in limits.values()
            ):
                raise MonteCarloError("the scenario's 'limits' must map names to numbers")
            return scenario, {str(k): float(v) for k, v in limits.items()}
        kwargs: dict[str, Any] = {}
        if args.wind_speed is not None:
            mean, half = parse_range(args.wind_speed)
            kwargs["wind_speed_m_s"] = Dist(kind="uniform" if half else "fixed", mean=mean,
                                            spread=half)  # fmt: skip
        elif getattr(args, "wind", None):
            from gcs.commands._args import parse_wind

            wind: Any = parse_wind(args.wind)
            kwargs["wind_speed_m_s"] = Dist(mean=wind.speed_m_s)
            kwargs["wind_from_deg"] = Dist(mean=wind.from_deg)
        if args.wind_from is not None:
            deg, spread = parse_bearing(args.wind_from)
            kwargs["wind_from_deg"] = Dist(kind="uniform" if spread else "fixed", mean=deg,
                                           spread=spread)  # fmt: skip
        if args.gusts is not None:
            kwargs["gusts"] = args.gusts
        if args.height_source is not None:
            kwargs["height_source"] = args.height_source
        for arg, key in (("gnss_h", "gnss_h_m"), ("gnss_v", "gnss_v_m"), ("baro", "baro_m")):
            value = _float(getattr(args, arg), f"--{arg.replace('_', '-')}")
            if value is not None:
                kwargs[key] = value
        base = AIRFRAMES["sprayer"]
        mass = _float(args.mass_spread, "--mass-spread")
        if mass:
            kwargs["dry_mass_kg"] = Dist(kind="normal", mean=base.dry_mass_kg,
                                         spread=base.dry_mass_kg * mass / 100.0)  # fmt: skip
        battery = _float(args.battery_spread, "--battery-spread")
        if battery:
            kwargs["battery_wh"] = Dist(kind="normal", mean=base.battery_wh,
                                        spread=base.battery_wh * battery / 100.0)  # fmt: skip
        return Scenario(**kwargs), {}
    except ScenarioError as exc:
        raise MonteCarloError(f"scenario: {exc}") from None


def _limits(args: argparse.Namespace, overrides: dict[str, float]) -> Any:
    from gcs.errors import GcsError
    from gcs.validate.judge import ValidationLimits

    values: dict[str, float] = {
        "max_cross_track_m": args.max_cross_track,
        "min_terrain_clearance_m": args.min_clearance,
    }
    battery = _float(args.min_battery, "--min-battery")
    if battery is not None:
        values["min_battery_left_pct"] = battery
    unknown = set(overrides) - set(ValidationLimits.__dataclass_fields__)
    if unknown:
        raise MonteCarloError(f"unknown limits in the scenario: {sorted(unknown)}")
    values.update(overrides)
    try:
        return ValidationLimits(**values)
    except GcsError as exc:
        raise MonteCarloError(str(exc)) from None


def _replay_command(args: argparse.Namespace) -> Any:
    parts = ["gcs", "validate", args.mission, "--dem", args.dem]
    if args.obstacles:
        parts += ["--obstacles", args.obstacles]
    if args.scenario:
        parts += ["--scenario", args.scenario]
    for name in _DIST_ARGS:
        value = getattr(args, name, None)
        if value is not None:
            parts += [f"--{name.replace('_', '-')}", str(value)]
    if getattr(args, "wind", None) and not args.wind_speed:
        parts += ["--wind", args.wind]
    if args.min_battery is not None:
        parts += ["--min-battery", str(args.min_battery)]
    if args.max_cross_track != 3.0:
        parts += ["--max-cross-track", f"{args.max_cross_track:g}"]
    if args.min_clearance != 1.0:
        parts += ["--min-clearance", f"{args.min_clearance:g}"]

    def command(seed: int) -> str:
        return " ".join([*parts, "--seed", str(seed), "--plots", f"replay-{seed}"])

    return command


def run(args: argparse.Namespace) -> int:
    """The command body (dispatched from gcs.commands.validate when `wanted(args)`)."""
    from gcs.errors import MissionFileError
    from gcs.mission.files import read_mission
    from gcs.outputs import check_distinct_outputs, check_output_file, check_output_folder
    from gcs.validate.montecarlo import load_problem

    runs = _int(args.runs, "--runs", low=1, default=0) if args.runs is not None else None
    seed = _int(args.seed, "--seed", low=0, default=0)
    workers = _int(args.workers, "--workers", low=1, default=0) or None
    sample = _int(args.sitl_sample, "--sitl-sample", low=0, default=3)
    batch = _int(args.batch_size, "--batch-size", low=1, default=0) or None
    max_runtime = _float(args.max_runtime, "--max-runtime", positive=True)
    if args.scheduler is not None and not re.fullmatch(r"(tcp|tls|inproc|ucx)://\S+",
                                                       args.scheduler):  # fmt: skip
        raise MonteCarloError(f"--scheduler must be an address like tcp://HOST:8786, got "
                              f"{args.scheduler!r}")  # fmt: skip
    scenario, overrides = scenario_from_args(args)
    limits = _limits(args, overrides)
    mission = read_mission(args.mission)
    if not mission.items:
        raise MissionFileError(args.mission, "the mission has no items: nothing to fly")
    inputs = [("mission file", args.mission), ("DEM (--dem)", args.dem),
              ("obstacles file (--obstacles)", args.obstacles),
              ("scenario (--scenario)", args.scenario)]  # fmt: skip
    outputs = [("report (--report)", args.report)]
    check_distinct_outputs(inputs, outputs)
    if args.report:
        check_output_file(args.report)
    if args.plots:
        check_output_folder(args.plots)
    problem = load_problem(mission, dem_path=args.dem, obstacles_path=args.obstacles,
                           limits=limits)  # fmt: skip
    if runs is None:
        return _replay(args, problem, scenario, seed)
    return _monte_carlo(args, problem, scenario, runs, seed, workers, sample, batch, max_runtime)


def _replay(args: argparse.Namespace, problem: Any, scenario: Any, seed: int) -> int:
    from gcs.validate.montecarlo_flight import fly_run
    from gcs.validate.plots import write_validation_plots
    from gcs.validate.run import write_report

    params = scenario.draw(seed)
    flown = fly_run(problem, params)
    report = {**flown.report, "seed": seed, "params": params.to_json(),
              "limits_passed": flown.limits_passed}  # fmt: skip
    if args.plots:
        Path(args.plots).mkdir(parents=True, exist_ok=True)
        write_validation_plots(flown.flight, problem.terrain, args.plots, name="flight.png")
    if args.report:
        write_report(report, args.report)
    r = flown.report
    print(f"run {seed}: {'PASSED' if not flown.problems else 'FAILED'}: {r['exit_status']}, "
          f"wind {params.wind_speed_m_s:.1f} m/s from {params.wind_from_deg:.0f} deg, "
          f"max cross-track {r['max_cross_track_m']} m, min clearance "
          f"{r['min_terrain_clearance_m']} m, battery {r['battery_left_pct']:.1f}%")  # fmt: skip
    for problem_text in flown.problems:
        print(f"  - {problem_text}", file=sys.stderr)
    return 0 if not flown.problems else 1


def _monte_carlo(
    args: argparse.Namespace, problem: Any, scenario: Any, runs: int, seed: int,
    workers: int | None, sample: int, batch: int | None, max_runtime: float | None,
) -> int:  # fmt: skip
    import logging

    import distributed  # noqa: F401 - importing it sets its loggers up: quieten them after
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeElapsedColumn

    from gcs.validate.montecarlo import monte_carlo
    from gcs.validate.montecarlo_sitl import compare, sample_seeds
    from gcs.validate.run import write_report

    logging.getLogger("distributed").setLevel(logging.WARNING)  # the cluster's chatter
    console = Console(stderr=True)
    bar = Progress("{task.description}", BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=console, transient=True, disable=not console.is_terminal)  # fmt: skip
    with bar:
        task = bar.add_task("flights", total=runs)
        result = monte_carlo(
            problem, scenario, runs=runs, first_seed=seed, serial=args.serial,
            scheduler=args.scheduler, workers=workers, max_runtime_s=max_runtime,
            batch_size=batch, replay=_replay_command(args),
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )  # fmt: skip
        report = dict(result.report)
        chosen = sample_seeds([r.seed for r in result.results], sample)
        if chosen:
            stask = bar.add_task("SITL sample", total=len(chosen))
            report["sitl_sample"] = compare(
                problem, scenario, chosen,
                progress=lambda done, total: bar.update(stask, completed=done, total=total),
            )  # fmt: skip
    if args.plots:
        _figures(args.plots, result, problem)
        report["figures"] = ["histograms.png", "worst_tracks.png"]
    if args.report:
        write_report(report, args.report)
    _print_summary(report)
    return 0 if report["success"]["passed"] == report["runs"] else 1


def _figures(folder: str, result: Any, problem: Any) -> None:
    from gcs.validate.montecarlo_flight import fly_run
    from gcs.validate.montecarlo_plots import write_histograms, write_worst_tracks

    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    write_histograms(result.results, problem.limits, out / "histograms.png")
    scenario_seeds = [w["seed"] for w in result.report["worst_runs"]][:3]
    from sim.scenario import Scenario

    scenario = Scenario.from_mapping(result.report["scenario"])
    flights = [(s, fly_run(problem, scenario.draw(s)).flight) for s in scenario_seeds]
    write_worst_tracks(flights, problem.terrain, out / "worst_tracks.png")


def _pct(p: dict[str, Any]) -> str:
    return (f"{100 * p['p']:.1f}% (95% interval {100 * p['low']:.1f}-{100 * p['high']:.1f}%, "
            f"{p['passed']}/{p['runs']})")  # fmt: skip


def _print_summary(report: dict[str, Any]) -> None:
    print(f"success: {_pct(report['success'])}")
    for name, p in report["limits"].items():
        print(f"  {name:<19} {_pct(p)}")
    ex = report["execution"]
    print(f"{report['runs']} runs in {report['wall_time_s']:.1f} s ({report['runs_per_s']} "
          f"runs/s, {ex['mode']}, {ex['workers']} worker(s))")  # fmt: skip
    if report.get("stopped_early"):
        print(f"NOTE: {report['note']}")
    for w in report["worst_runs"][:3]:
        broken = ", ".join(w["broken"]) or "none broken"
        print(f"  worst: seed {w['seed']} (margin {w['margin']:+.2f}, {broken}): "
              f"{w.get('replay', '')}")  # fmt: skip
    for s in report.get("sitl_sample", []):
        d = s["sitl_minus_fast"]
        print(f"  SITL vs fast, seed {s['seed']}: completion agrees {s['agree_completion']}, "
              f"d cross-track {d['max_cross_track_m']} m, d battery {d['battery_left_pct']}%, "
              f"d flight time {d['flight_time_s']} s")  # fmt: skip
