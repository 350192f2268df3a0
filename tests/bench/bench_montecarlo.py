"""Benchmark: Monte-Carlo runs per second on this machine, the single-process loop against Dask
LocalClusters of 1 and 2 worker processes (1 thread each), on the demo vineyard mission
(missions/vineyard: 67 waypoints, ~5.5 min flight, 3-7 m/s from 270 +- 20 deg, light gusts,
GNSS/baro errors). The same seeds in every configuration, and the records are checked equal.

Cluster start-up and worker warm-up are timed apart from the runs (they are paid once per
validation). The CPU seconds per run (this process for the loop, the workers' for Dask) tell
whether a worker does the same work as the loop: runs/s can only scale with the free cores (the
load average before the bench is printed). `main()` prints a table and writes
bench-out/montecarlo.json.

`farm(...)` (run by `main()`, `--farm-runs N` alone runs only it) measures what a user with a
real field gets: the 10 ha, 1000-plant vineyard (planner.vineyard, seed 1, 316 m, 20 m relief
over 300 m), planned with the defaults and split by `--max-items 650` into mission parts at
its refill landings; part 1 (three sorties, ~22 min) flown N times on 2 Dask workers in an
afternoon forecast (3-7 m/s from 270 +- 20 deg, moderate gusts, non-RTK GNSS 1 m, baro 0.5 m,
mass sd 3 %, battery sd 5 %, 20 % reserve): success per limit with Wilson intervals, and runs/s
against the loop on the first seeds (the records checked equal). Written under "farm".
"""

from __future__ import annotations

import json
import logging
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from gcs.mission.files import read_mission  # noqa: E402
from gcs.validate.montecarlo import load_problem, run_serial, warm_up  # noqa: E402
from gcs.validate.montecarlo_dask import run_dask  # noqa: E402
from sim.scenario import Dist, Scenario  # noqa: E402

RUNS = 24
FARM_RUNS = 60
FARM_SERIAL_RUNS = 12
FARM = ROOT / "bench-out" / "montecarlo-farm"


def farm_scenario() -> Scenario:
    """The afternoon forecast of the farm case (see the module docstring)."""
    from sim.params import AIRFRAMES

    base = AIRFRAMES["sprayer"]
    return Scenario(
        wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0),
        wind_from_deg=Dist(kind="uniform", mean=270.0, spread=20.0), gusts="moderate",
        gnss_h_m=1.0, baro_m=0.5,
        dry_mass_kg=Dist(kind="normal", mean=base.dry_mass_kg, spread=0.03 * base.dry_mass_kg),
        battery_wh=Dist(kind="normal", mean=base.battery_wh, spread=0.05 * base.battery_wh),
    )  # fmt: skip


def farm_plan() -> Path:
    """The vineyard's files and its mission parts (written once into bench-out/)."""
    import subprocess

    part1 = FARM / "plan" / "vineyard-part1.plan"
    if part1.exists():
        return FARM
    from planner.vineyard import write_vineyard

    write_vineyard(FARM / "field", n_targets=1000, seed=1, size_m=316, relief_m=20,
                   hill_length_m=300)  # fmt: skip
    (FARM / "plan").mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(FARM / "field" / "dem.tif"),
         "--targets", str(FARM / "field" / "targets.csv"),
         "--obstacles", str(FARM / "field" / "rows.geojson"), "--max-items", "650",
         "-o", str(FARM / "plan" / "vineyard.plan"), "--report",
         str(FARM / "plan" / "plan.json"), "--no-progress"],
        check=True, cwd=ROOT, stdout=subprocess.DEVNULL,
    )  # fmt: skip
    return FARM


def farm(runs: int = FARM_RUNS, serial_runs: int = FARM_SERIAL_RUNS) -> dict[str, object]:
    """The farm case (see the module docstring)."""
    from dask.distributed import Client, LocalCluster

    from gcs.validate.judge import ValidationLimits
    from gcs.validate.montecarlo import summarise

    folder = farm_plan()
    parts = sorted((folder / "plan").glob("vineyard-part*.plan"))
    mission = read_mission(folder / "plan" / "vineyard-part1.plan")
    problem = load_problem(mission, dem_path=folder / "field" / "dem.tif",
                           obstacles_path=folder / "field" / "rows.geojson",
                           limits=ValidationLimits(min_battery_left_pct=20.0))  # fmt: skip
    scenario = farm_scenario()
    load_before = os.getloadavg()
    warm_up()
    seeds = list(range(serial_runs))
    t0 = time.perf_counter()
    serial, _ = run_serial(problem, scenario, seeds)
    serial_s = time.perf_counter() - t0
    cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                           dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip
    client = Client(cluster)
    client.run(warm_up)
    t0 = time.perf_counter()
    outcome = run_dask(problem, scenario, list(range(runs)), client=client)
    dask_s = time.perf_counter() - t0
    client.close()
    cluster.close()
    results = [outcome.results[s] for s in sorted(outcome.results)]
    report = summarise(results, limits=problem.limits, worst=3)
    flight_s = [r.metrics["flight_time_s"] or 0.0 for r in results]
    out: dict[str, object] = {
        "field": "10 ha vineyard, 1000 plants (write_vineyard seed 1, 316 m, relief 20 m over "
                 "300 m), gcs plan defaults, --max-items 650",
        "mission_parts": len(parts),
        "part": "part 1",
        "part_items": len(mission.items),
        "scenario": scenario.to_json(),
        "min_battery_left_pct": 20.0,
        "runs": len(results),
        "mean_flight_time_s": round(sum(flight_s) / max(len(flight_s), 1), 1),
        "success": report["success"],
        "limits": report["limits"],
        "battery_left_pct": report["distributions"]["battery_left_pct"],  # type: ignore[index]
        "min_obstacle_clearance_m":
            report["distributions"]["min_obstacle_clearance_m"],  # type: ignore[index]
        "worst_runs": [{k: w[k] for k in ("seed", "broken", "problems")}
                       for w in report["worst_runs"]],  # type: ignore[attr-defined]
        "serial": {"runs": serial_runs, "wall_s": round(serial_s, 2),
                   "runs_per_s": round(serial_runs / serial_s, 3)},
        "dask_2_workers": {"runs": runs, "wall_s": round(dask_s, 2),
                           "runs_per_s": round(runs / dask_s, 3),
                           "batch_size": outcome.batch_size},
        "records_equal_to_serial": all(outcome.results[s].same_flight(serial[s]) for s in seeds),
        "cpus": os.cpu_count(),
        "load_average_1min_before": round(load_before[0], 2),
        "load_average_1min_after": round(os.getloadavg()[0], 2),
    }  # fmt: skip
    out["speedup_2_workers_vs_serial"] = round(
        out["dask_2_workers"]["runs_per_s"] / out["serial"]["runs_per_s"], 3)  # type: ignore[index]
    print(f"farm: part 1 of {len(parts)}, {len(results)} runs: success "
          f"{100 * report['success']['p']:.1f}% "  # type: ignore[index]
          f"({100 * report['success']['low']:.1f}-{100 * report['success']['high']:.1f}%); "  # type: ignore[index]
          f"serial {out['serial']['runs_per_s']} runs/s, 2 workers "  # type: ignore[index]
          f"{out['dask_2_workers']['runs_per_s']} runs/s; load {out['load_average_1min_before']}"  # type: ignore[index]
          f" -> {out['load_average_1min_after']}")  # fmt: skip
    return out
SCENARIO = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0),
                    wind_from_deg=Dist(kind="uniform", mean=270.0, spread=20.0),
                    gusts="light", gnss_h_m=0.5, baro_m=0.3)  # fmt: skip


def main() -> dict[str, object]:
    from dask.distributed import Client, LocalCluster

    vineyard = ROOT / "missions" / "vineyard"
    mission = read_mission(vineyard / "mission.plan")
    problem = load_problem(mission, dem_path=vineyard / "dem.tif",
                           obstacles_path=vineyard / "rows.geojson")  # fmt: skip
    seeds = list(range(RUNS))
    warm_up()
    t0, c0 = time.perf_counter(), time.process_time()
    serial, _ = run_serial(problem, SCENARIO, seeds)
    serial_s = time.perf_counter() - t0
    rows: dict[str, dict[str, float]] = {
        "serial": {"workers": 1, "wall_s": round(serial_s, 3), "start_s": 0.0,
                   "runs_per_s": round(RUNS / serial_s, 3),
                   "cpu_s_per_run": round((time.process_time() - c0) / RUNS, 4)},
    }  # fmt: skip
    same = True
    for workers in (1, 2):
        s0 = time.perf_counter()
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=":0", silence_logs=logging.ERROR)  # fmt: skip
        client = Client(cluster)
        client.run(warm_up)
        start_s = time.perf_counter() - s0
        cpu0 = sum(client.run(time.process_time).values())
        t0 = time.perf_counter()
        outcome = run_dask(problem, SCENARIO, seeds, client=client)
        wall = time.perf_counter() - t0
        cpu = sum(client.run(time.process_time).values()) - cpu0
        client.close()
        cluster.close()
        same &= all(outcome.results[s].same_flight(serial[s]) for s in seeds)
        rows[f"dask {workers} worker{'s' if workers > 1 else ''}"] = {
            "workers": workers, "wall_s": round(wall, 3), "start_s": round(start_s, 3),
            "runs_per_s": round(RUNS / wall, 3), "batch_size": outcome.batch_size,
            "cpu_s_per_run": round(cpu / RUNS, 4),  # in the workers
        }  # fmt: skip
    base = rows["serial"]["runs_per_s"]
    for row in rows.values():
        row["speedup_vs_serial"] = round(row["runs_per_s"] / base, 3)
    sim_s = sum(r.metrics["flight_time_s"] or 0.0 for r in serial.values())
    result: dict[str, object] = {
        "mission": "missions/vineyard (67 waypoints), sprayer 25 kg, 1 kHz RK4, fast path",
        "runs": RUNS,
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "mean_flight_time_s": round(sim_s / RUNS, 1),
        "configs": rows,
        "scaling_2_vs_1_worker": round(rows["dask 2 workers"]["runs_per_s"]
                                       / rows["dask 1 worker"]["runs_per_s"], 3),
        "records_equal_to_serial": same,
    }
    print(f"{'config':16s} {'workers':>7s} {'start s':>8s} {'wall s':>8s} {'runs/s':>8s} "
          f"{'vs serial':>9s} {'cpu s/run':>9s}")  # fmt: skip
    for name, row in rows.items():
        print(f"{name:16s} {row['workers']:7d} {row['start_s']:8.2f} {row['wall_s']:8.2f} "
              f"{row['runs_per_s']:8.2f} {row['speedup_vs_serial']:9.2f} "
              f"{row['cpu_s_per_run']:9.3f}")  # fmt: skip
    print(f"scaling 2 vs 1 worker: {result['scaling_2_vs_1_worker']}; records equal to the "
          f"serial loop: {same}; load average {result['load_average_1min']}")  # fmt: skip
    result["farm"] = farm()
    _write(result)
    return result


def _write(result: dict[str, object]) -> None:
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    if "--farm-runs" in sys.argv:  # only the farm case, merged into the last bench's JSON
        n = int(sys.argv[sys.argv.index("--farm-runs") + 1])
        path = ROOT / "bench-out" / "montecarlo.json"
        last = json.loads(path.read_text(encoding="utf-8")) if path.exists() else {}
        last["farm"] = farm(n)
        _write(last)
    else:
        main()
