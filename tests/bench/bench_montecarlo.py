"""Benchmark: Monte-Carlo runs per second on this machine, the single-process loop against Dask
LocalClusters of 1 and 2 worker processes (1 thread each), on the demo vineyard mission
(missions/vineyard: 67 waypoints, ~5.5 min flight, 3-7 m/s from 270 +- 20 deg, light gusts,
GNSS/baro errors). The same seeds in every configuration, and the records are checked equal.

Cluster start-up and worker warm-up are timed apart from the runs (they are paid once per
validation). The CPU seconds per run (this process for the loop, the workers' for Dask) tell
whether a worker does the same work as the loop: runs/s can only scale with the free cores (the
load average before the bench is printed). `main()` prints a table and writes
bench-out/montecarlo.json.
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
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    (out / "montecarlo.json").write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    return result


if __name__ == "__main__":
    main()
