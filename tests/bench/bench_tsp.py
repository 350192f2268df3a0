"""TSP benchmark: the paper's Table I (NN+GA and GA alone, 20/100/500 cities in a 100 m cube)
beside our reproduction, the default solver and the best-known (LKH-3) lengths.

Run: ``.venv/bin/python tests/bench/bench_tsp.py``; writes ``bench-out/tsp.json``.
Instances: ``numpy.random.default_rng(seed).random((n, 3)) * 100.0``, seeds 0-4, closed tours.
"""

from __future__ import annotations

import json
import platform
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from planner import tsp
from planner.sorties import solve_sorties
from planner.sorties_problem import SortieProblem

ROOT = Path(__file__).resolve().parents[2]
REFERENCE = ROOT / "tests" / "data" / "cube_best_known.json"
OUT = ROOT / "bench-out" / "tsp.json"
SEEDS = range(5)


def cube(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).random((n, 3)) * 100.0


def table_one(ref: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for n in (20, 100, 500):
        paper = ref["paper_table_I"][str(n)]
        row: dict[str, Any] = {"n": n, "paper": paper}
        best = [ref["best_known_m"][f"n{n}_seed{s}"] for s in SEEDS]
        row["best_known_mean_m"] = statistics.mean(best)
        for method in ("nn", "nn+ga", "ga", "auto"):
            tours = [tsp.solve(cube(n, s), method=method, seed=s) for s in SEEDS]
            row[method] = {
                "mean_m": statistics.mean(t.length for t in tours),
                "mean_s": statistics.mean(t.time_s for t in tours),
                "mean_gap_pct": statistics.mean(
                    100.0 * (t.length / b - 1.0) for t, b in zip(tours, best, strict=True)
                ),
            }
        rows.append(row)
    return rows


def default_solver(ref: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for n in (20, 100, 500, 1000):
        for s in SEEDS:
            best = ref["best_known_m"][f"n{n}_seed{s}"]
            tour = tsp.solve(cube(n, s))
            rows.append(
                {
                    "n": n,
                    "seed": s,
                    "method": tour.method,
                    "length_m": tour.length,
                    "best_known_m": best,
                    "gap_pct": 100.0 * (tour.length / best - 1.0),
                    "time_s": tour.time_s,
                }
            )
    return rows


def sorties_table() -> list[dict[str, Any]]:
    """Tank (4 l) + battery (250 s) sorties in a 300 m field: the split alone vs with PyVRP."""
    rows = []
    for n in (50, 100, 300):
        for s in range(3):
            rng = np.random.default_rng(s)
            pts = np.vstack(([[0.0, 0.0, 0.0]], rng.random((n, 3)) * [300.0, 300.0, 10.0]))
            cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
            problem = SortieProblem(
                cost_m=cost,
                demand_l=rng.uniform(0.2, 1.0, n),
                tank_l=4.0,
                service_s=2.0,
                max_sortie_s=250.0,
            )
            row: dict[str, Any] = {"n": n, "seed": s}
            for name, use in (("split", False), ("best", True)):
                t0 = time.perf_counter()
                plan = solve_sorties(problem, seed=s, time_limit_s=1.0, use_pyvrp=use)
                row[name] = {
                    "length_m": plan.length_m,
                    "sorties": len(plan.sorties),
                    "solver": plan.solver,
                    "time_s": time.perf_counter() - t0,
                }
            rows.append(row)
    return rows


def main() -> dict[str, Any]:
    ref = json.loads(REFERENCE.read_text())
    tsp.solve(cube(50, 0))  # compile / load the numba caches outside the timings
    tsp.solve(cube(20, 0), method="nn+ga")
    table = table_one(ref)
    auto = default_solver(ref)
    print("Table I (paper: one instance, MATLAB; ours: mean of seeds 0-4, numba)")
    print(
        f"{'n':>5} {'paper NN+GA':>17} {'paper GA':>17} {'NN+GA':>17} {'GA':>17} "
        f"{'auto':>17} {'best known':>10}"
    )
    for r in table:
        p = r["paper"]
        cells = [
            f"{p['nn_ga_m']:8.1f} {p['nn_ga_s']:7.3f}s",
            f"{p['ga_m']:8.1f} {p['ga_s']:7.3f}s",
            *(f"{r[m]['mean_m']:8.1f} {r[m]['mean_s']:7.3f}s" for m in ("nn+ga", "ga", "auto")),
        ]
        print(
            f"{r['n']:>5} "
            + " ".join(f"{c:>17}" for c in cells)
            + f" {r['best_known_mean_m']:10.1f}"
        )
    print("\nDefault solver (auto) vs best known, seeds 0-4")
    print(f"{'n':>5} {'mean gap %':>10} {'max gap %':>10} {'mean s':>8} {'max s':>8}")
    summary = []
    for n in (20, 100, 500, 1000):
        rows = [r for r in auto if r["n"] == n]
        gaps = [r["gap_pct"] for r in rows]
        times = [r["time_s"] for r in rows]
        item = {
            "n": n,
            "mean_gap_pct": statistics.mean(gaps),
            "max_gap_pct": max(gaps),
            "mean_time_s": statistics.mean(times),
            "max_time_s": max(times),
        }
        summary.append(item)
        print(
            f"{n:>5} {item['mean_gap_pct']:10.3f} {item['max_gap_pct']:10.3f} "
            f"{item['mean_time_s']:8.3f} {item['max_time_s']:8.3f}"
        )
    sorties = sorties_table()
    print("\nSorties (tank 4 l, battery 250 s, 300 m field): split vs split + PyVRP (1 s)")
    print(
        f"{'n':>5} {'seed':>4} {'split m':>9} {'#':>3} {'best m':>9} {'#':>3} "
        f"{'gain %':>7} {'s':>6}"
    )
    for r in sorties:
        a, b = r["split"], r["best"]
        gain = 100.0 * (1.0 - b["length_m"] / a["length_m"])
        print(
            f"{r['n']:>5} {r['seed']:>4} {a['length_m']:9.1f} {a['sorties']:>3} "
            f"{b['length_m']:9.1f} {b['sorties']:>3} {gain:7.2f} {b['time_s']:6.2f}"
        )
    result = {
        "machine": platform.processor() or platform.machine(),
        "table_I": table,
        "auto": auto,
        "auto_summary": summary,
        "sorties": sorties,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    tmp = OUT.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=1))
    tmp.replace(OUT)
    return result


if __name__ == "__main__":
    main()
