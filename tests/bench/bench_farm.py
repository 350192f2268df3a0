"""Farm-scale planning benchmark (issue #11): `gcs plan` on vineyards of 1-25 ha with 100-5000
plants, time and peak memory, the growth exponent in the plants, and the lazy leg costs'
tour against the full all-pairs matrix where that can still run.

Run: ``.venv/bin/python tests/bench/bench_farm.py``; writes ``bench-out/farm.json``.
Each case runs in its own process (planner.vineyard scenario files written once into
bench-out/farm/), so the peak resident memory (VmHWM) is that case's alone, imports included;
the time is `gcs.mission.planning.plan` alone, warm (numba caches compiled by a first small case).
Defaults everywhere: the sprayer airframe's tank and battery, so farm fields are many sorties.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "bench-out" / "farm.json"
FIELDS = ROOT / "bench-out" / "farm"

# name, side (m), relief (m), slope length (m), plants, leg costs, tall trees (14 m poplars
# between the rows: legs the vertical plane cannot settle, so they are searched)
Case = tuple[str, float, float, float, int, str, int]
CASES: tuple[Case, ...] = (
    ("1 ha steep", 100.0, 26.0, 50.0, 100, "lazy", 0),
    ("1 ha steep", 100.0, 26.0, 50.0, 100, "full", 0),
    ("1 ha poplars", 100.0, 10.0, 100.0, 100, "lazy", 40),
    ("1 ha poplars", 100.0, 10.0, 100.0, 100, "full", 40),
    ("3 ha rolling", 173.0, 20.0, 173.0, 300, "lazy", 0),
    ("3 ha rolling", 173.0, 20.0, 173.0, 300, "full", 0),
    ("10 ha rolling", 316.0, 30.0, 316.0, 1000, "lazy", 0),
    ("10 ha poplars", 316.0, 30.0, 316.0, 1000, "lazy", 400),
    ("25 ha", 500.0, 40.0, 500.0, 1000, "lazy", 0),
    ("25 ha", 500.0, 40.0, 500.0, 2000, "lazy", 0),
    ("25 ha", 500.0, 40.0, 500.0, 5000, "lazy", 0),
)
GOALS = {("1 ha steep", 100): (3.0, None), ("10 ha rolling", 1000): (10.0, 1.0)}
GOALS[("25 ha", 5000)] = (60.0, 2.0)
PAPER = "paper: 30 plants on 50 m x 50 m, MATLAB, no timing for the cost matrix"
ANCHOR = "before #11 (all pairs): 100 steep 58 s; 1000 on 9 ha 128 s, 1.25 GB; 2000 > 240 s"


def _peak_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def one(
    side_m: float, relief_m: float, slope_m: float, plants: int, leg_costs: str, trees: int
) -> None:
    """Plan one case in this process and print its measurements as one JSON line."""
    sys.path.insert(0, str(ROOT))
    import dataclasses

    import gcs.mission.planning as planning
    from planner.route import plan_route
    from planner.vineyard import write_vineyard

    folder = FIELDS / f"{int(side_m)}m_{int(relief_m)}r_{int(slope_m)}s_{plants}p_{trees}t"
    files = write_vineyard(
        folder,
        n_targets=plants,
        seed=1,
        size_m=side_m,
        relief_m=relief_m,
        hill_length_m=slope_m,
        tall_trees=trees,
    )

    def routed(*args: Any, **kwargs: Any) -> Any:
        options = dataclasses.replace(args[3], leg_costs=leg_costs)
        return plan_route(*args[:3], options, **kwargs)

    planning.plan_route = routed  # type: ignore[assignment]
    request = planning.PlanRequest(
        dem=files.dem,
        targets=files.targets,
        obstacles=files.obstacles,
        home=(files.home_lat_deg, files.home_lon_deg),
    )
    t0 = time.perf_counter()
    result = planning.plan(request)
    elapsed = time.perf_counter() - t0
    route = result.route
    print(
        json.dumps(
            {
                "time_s": elapsed,
                "peak_mb": _peak_mb(),
                "path_m": route.path_length_m,
                "sorties": len(route.sorties),
                "path_time_s": route.path_time_s,
                "tsp_time_s": route.tsp_time_s,
                "solver": route.solver,
                "detoured_legs": route.detoured_legs,
            }
        )
    )


def _run(case: Case, timeout_s: float) -> dict[str, Any]:
    name, side, relief, slope, plants, costs, trees = case
    args = [str(side), str(relief), str(slope), str(plants), costs, str(trees)]
    cmd = [sys.executable, __file__, "--one", *args]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, cwd=ROOT)
    except subprocess.TimeoutExpired:
        return {"error": f"did not finish in {timeout_s:.0f} s"}
    if done.returncode != 0:
        return {"error": done.stderr.strip().splitlines()[-1] if done.stderr else "failed"}
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def main() -> dict[str, Any]:
    _run(("warm-up", 60.0, 10.0, 50.0, 20, "lazy", 3), 600.0)  # compile the caches
    rows: list[dict[str, Any]] = []
    header = (
        f"{'field':>14} {'plants':>6} {'costs':>5} {'time s':>7} {'peak MB':>8} "
        f"{'path m':>9} {'sorties':>7} {'vs full':>8} {'goal':>12}"
    )
    print(header)
    for case in CASES:
        name, side, relief, slope, plants, costs, trees = case
        got = _run(case, 900.0)
        row = {"field": name, "ha": round(side * side / 1e4, 1), "plants": plants, "trees": trees}
        row |= {"leg_costs": costs, **got}
        if costs == "full":  # the lazy case of the same field ran just before
            lazy = next(r for r in rows if r["field"] == name and r["plants"] == plants)
            if "path_m" in row and "path_m" in lazy:
                lazy["vs_full_pct"] = 100.0 * (lazy["path_m"] / row["path_m"] - 1.0)
                lazy["speedup"] = row["time_s"] / lazy["time_s"]
        rows.append(row)
    for row in rows:
        goal = GOALS.get((row["field"], row["plants"]))
        if goal and row["leg_costs"] == "lazy" and "time_s" in row:
            ok = row["time_s"] <= goal[0] and (goal[1] is None or row["peak_mb"] <= goal[1] * 1024)
            row["goal"] = f"<={goal[0]:g} s" + (f", {goal[1]:g} GB" if goal[1] else "")
            row["goal_met"] = ok
        _print(row)
    big = [r for r in rows if r["field"] == "25 ha" and "time_s" in r]
    exponent = math.nan
    if len(big) >= 2:
        xs = [math.log(r["plants"]) for r in big]
        ys = [math.log(r["time_s"]) for r in big]
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        exponent = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum(
            (x - mx) ** 2 for x in xs
        )
    print(f"\ntime ~ plants^{exponent:.2f} on 25 ha (n log n from 1000 to 5000 would be ~1.2)")
    print(PAPER)
    print(ANCHOR)
    result = {"rows": rows, "exponent_25ha": exponent, "paper": PAPER, "anchor": ANCHOR}
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    return result


def _print(row: dict[str, Any]) -> None:
    if "error" in row:
        print(f"{row['field']:>14} {row['plants']:>6} {row['leg_costs']:>5} {row['error']}")
        return
    vs = f"{row['vs_full_pct']:+7.2f}%" if "vs_full_pct" in row else ""
    goal = ""
    if "goal" in row:
        goal = f"{row['goal']} {'ok' if row['goal_met'] else 'MISSED'}"
    print(
        f"{row['field']:>14} {row['plants']:>6} {row['leg_costs']:>5} {row['time_s']:7.1f} "
        f"{row['peak_mb']:8.0f} {row['path_m']:9.0f} {row['sorties']:7d} {vs:>8} {goal:>12}"
    )


if __name__ == "__main__":
    if len(sys.argv) > 1 and sys.argv[1] == "--one":
        a = sys.argv[2:]
        one(float(a[0]), float(a[1]), float(a[2]), int(a[3]), a[4], int(a[5]))
    else:
        main()
