"""Benchmark of the 3-D planners: compiled A*, Theta*, Lazy Theta* against a pure-Python heapq
26-neighbour A*, path-length ratios on the paper's kind of map and on random 3-D grids, and the
obstacle-aware cost matrix on the demo vineyard. Fixed seeds. Prints tables and writes
bench-out/search.json. Run: .venv/bin/python tests/bench/bench_search.py
"""

from __future__ import annotations

import heapq
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from planner.geo import GeoOrigin, geodetic_to_enu  # noqa: E402
from planner.leg_costs import leg_cost_matrix  # noqa: E402
from planner.obstacles import Obstacle, Obstacles, read_obstacles  # noqa: E402
from planner.search import path_length, search  # noqa: E402
from planner.targets import read_targets  # noqa: E402
from planner.terrain import Terrain, load_dem  # noqa: E402
from planner.vineyard import write_vineyard  # noqa: E402
from planner.voxels import voxelize  # noqa: E402

METHODS = ("a_star", "theta", "lazy_theta")


def python_a_star(occ: np.ndarray, start: tuple, goal: tuple) -> tuple[list | None, int]:
    """A straightforward heapq 26-neighbour A* with dict state: the baseline. Same move rule as
    the compiled planners (a diagonal move needs the voxels around the crossed edge/corner)."""
    nx, ny, nz = occ.shape
    moves = [
        (dx, dy, dz)
        for dx in (-1, 0, 1)
        for dy in (-1, 0, 1)
        for dz in (-1, 0, 1)
        if (dx, dy, dz) != (0, 0, 0)
    ]
    cost = {m: math.sqrt(m[0] ** 2 + m[1] ** 2 + m[2] ** 2) for m in moves}
    extra = {}
    for m in moves:
        axes = [a for a in range(3) if m[a]]
        cells = []
        for mask in range(1, 2 ** len(axes) - 1):
            o = [0, 0, 0]
            for b, a in enumerate(axes):
                if mask >> b & 1:
                    o[a] = m[a]
            cells.append(tuple(o))
        extra[m] = cells

    def blocked(x: int, y: int, z: int) -> bool:
        return not (0 <= x < nx and 0 <= y < ny and 0 <= z < nz) or bool(occ[x, y, z])

    def h(c: tuple) -> float:
        return math.dist(c, goal)

    g = {start: 0.0}
    parent = {start: start}
    closed = set()
    heap = [(h(start), start)]
    expansions = 0
    while heap:
        _, s = heapq.heappop(heap)
        if s in closed:
            continue
        if s == goal:
            path = [s]
            while path[-1] != start:
                path.append(parent[path[-1]])
            return path[::-1], expansions
        closed.add(s)
        expansions += 1
        x, y, z = s
        for m in moves:
            t = (x + m[0], y + m[1], z + m[2])
            if t in closed or blocked(*t):
                continue
            if any(blocked(x + e[0], y + e[1], z + e[2]) for e in extra[m]):
                continue
            ng = g[s] + cost[m]
            if ng < g.get(t, math.inf):
                g[t] = ng
                parent[t] = s
                heapq.heappush(heap, (ng + h(t), t))
    return None, expansions


def terrain_map(seed: int = 0):
    """300 m x 300 m of hills with 40 flat-roofed buildings, voxelized at 1 m: ~300 x 300 x 60."""
    rng = np.random.default_rng(seed)
    x = np.arange(0.0, 300.0 + 1e-9, 2.0)
    gx, gy = np.meshgrid(x, x)
    h = 6.0 * np.sin(gx / 37.0) * np.cos(gy / 29.0) + 0.03 * gx
    terrain = Terrain(
        origin=GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0),
        x0_m=0.0,
        y0_m=0.0,
        cell_m=2.0,
        heights_m=h,
    )
    items = []
    for k in range(40):
        cx, cy = rng.uniform(20, 280, size=2)
        w, d = rng.uniform(8, 30, size=2)
        poly = np.array(
            [
                [cx - w / 2, cy - d / 2],
                [cx + w / 2, cy - d / 2],
                [cx + w / 2, cy + d / 2],
                [cx - w / 2, cy + d / 2],
            ]
        )
        items.append(
            Obstacle(
                kind="building",
                name=f"b{k}",
                height_m=float(rng.uniform(8, 30)),
                flat_roof=True,
                polygon_enu=poly,
            )
        )
    grid = voxelize(
        terrain,
        Obstacles(items=tuple(items)),
        voxel_m=1.0,
        clearance_h_m=1.0,
        clearance_v_m=1.0,
        area_enu=(0.0, 0.0, 300.0, 300.0),
        top_m=51.0,
    )
    return grid


def free_above_ground(occ: np.ndarray, xy: tuple[int, int], up: int) -> tuple[int, int, int]:
    k = int(np.argmax(~occ[xy[0], xy[1]]))
    return (xy[0], xy[1], min(occ.shape[2] - 1, k + up))


def paper_map(seed: int) -> tuple[np.ndarray, tuple, tuple]:
    """20 x 50 x 30 cells: a wall across the middle (with no gap) and random 'trees'."""
    rng = np.random.default_rng(seed)
    occ = np.zeros((20, 50, 30), bool)
    occ[:, 24:26, :18] = True
    for _ in range(25):
        x, y = int(rng.integers(0, 20)), int(rng.integers(3, 47))
        occ[x, y, : int(rng.integers(6, 26))] = True
    start, goal = (10, 1, 2), (10, 48, 2)
    occ[start] = occ[goal] = False
    return occ, start, goal


def row(name: str, method: str, r, ref_len: float) -> dict:
    return {
        "map": name,
        "method": method,
        "found": r.path is not None,
        "length": r.length,
        "ratio_to_a_star": r.length / ref_len if ref_len else math.nan,
        "expansions": r.expansions,
        "los_checks": r.los_checks,
        "time_s": r.time_s,
    }


def bench_terrain_map() -> dict:
    grid = terrain_map()
    occ = grid.occupied
    rng = np.random.default_rng(1)
    queries = []
    while len(queries) < 6:
        a = tuple(int(v) for v in rng.integers(5, 295, size=2))
        b = tuple(int(v) for v in rng.integers(5, 295, size=2))
        if math.dist(a, b) < 150:
            continue
        s, g = free_above_ground(occ, a, 2), free_above_ground(occ, b, 2)
        if search(occ, s, g, method="theta").status == "direct":
            continue
        queries.append((s, g))
    rows = []
    speed = []
    for s, g in queries:
        ref = search(occ, s, g, method="a_star")
        for m in METHODS:
            r = search(occ, s, g, method=m) if m != "a_star" else ref
            rows.append(row("terrain 300x300", m, r, ref.length))
        t0 = time.perf_counter()
        py_path, py_exp = python_a_star(occ, s, g)
        py_time = time.perf_counter() - t0
        theta = next(x for x in rows[::-1] if x["method"] == "theta")
        speed.append(
            {
                "query": [s, g],
                "python_a_star_s": py_time,
                "python_expansions": py_exp,
                "python_length": path_length(np.array(py_path)) if py_path else math.inf,
                "compiled_a_star_s": ref.time_s,
                "theta_s": theta["time_s"],
                "theta_speedup": py_time / theta["time_s"],
                "a_star_speedup": py_time / ref.time_s,
            }
        )
    return {
        "shape": list(occ.shape),
        "occupied_pct": 100 * float(occ.mean()),
        "rows": rows,
        "speed": speed,
    }


def bench_ratio_maps() -> dict:
    rows = []
    for seed in range(20):
        occ, s, g = paper_map(seed)
        ref = search(occ, s, g, method="a_star")
        for m in METHODS:
            r = search(occ, s, g, method=m) if m != "a_star" else ref
            rows.append(row("paper 20x50x30", m, r, ref.length))
    rng = np.random.default_rng(5)
    for density in (0.05, 0.10, 0.20):
        for _ in range(8):
            occ = rng.random((50, 50, 50)) < density
            s = tuple(int(v) for v in rng.integers(0, 50, size=3))
            g = tuple(int(v) for v in rng.integers(0, 50, size=3))
            occ[s] = occ[g] = False
            ref = search(occ, s, g, method="a_star")
            if ref.path is None:
                continue
            for m in METHODS:
                r = search(occ, s, g, method=m) if m != "a_star" else ref
                rows.append(row(f"random 50^3 {int(density * 100)}%", m, r, ref.length))
    return {"rows": rows}


def bench_cost_matrix() -> dict:
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (30, 100):
            files = write_vineyard(Path(tmp) / str(n), n_targets=n, seed=0)
            terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
            obstacles = read_obstacles(files.obstacles, terrain.origin)
            targets = read_targets(files.targets)
            xy = geodetic_to_enu(terrain.origin, targets.lat_deg, targets.lon_deg, np.zeros(n))[
                :, :2
            ]
            pts = np.column_stack([xy, terrain.height_at(xy) + 4.0])
            lo, hi = xy.min(axis=0) - 12, xy.max(axis=0) + 12
            t0 = time.perf_counter()
            grid = voxelize(
                terrain,
                obstacles,
                voxel_m=0.5,
                area_enu=(lo[0], lo[1], hi[0], hi[1]),
                top_m=float(pts[:, 2].max()) + 12,
            )
            t_vox = time.perf_counter() - t0
            for method in ("theta", "lazy_theta"):
                for tol in (0.02, 0.0):
                    c = leg_cost_matrix(grid, pts, method=method, plane_tolerance=tol)
                    out.append(
                        {
                            "targets": n,
                            "method": method,
                            "plane_tolerance": tol,
                            "grid": list(grid.shape),
                            "voxelize_s": t_vox,
                            "time_s": c.time_s,
                            "pairs": n * (n - 1) // 2,
                            "direct": int(c.direct.sum()) // 2,
                            "plane_pairs": c.plane_pairs,
                            "searches": c.searches,
                            "expansions": c.expansions,
                            "mean_length_m": float(c.lengths_m[np.triu_indices(n, 1)].mean()),
                        }
                    )
    return {"rows": out}


def summarise(rows: list[dict]) -> list[dict]:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        if r["found"]:
            groups.setdefault((r["map"], r["method"]), []).append(r)
    table = []
    for (name, method), rs in groups.items():
        table.append(
            {
                "map": name,
                "method": method,
                "queries": len(rs),
                "ratio_to_a_star": float(np.mean([r["ratio_to_a_star"] for r in rs])),
                "max_ratio": float(np.max([r["ratio_to_a_star"] for r in rs])),
                "expansions": float(np.mean([r["expansions"] for r in rs])),
                "los_checks": float(np.mean([r["los_checks"] for r in rs])),
                "time_ms": 1e3 * float(np.mean([r["time_s"] for r in rs])),
            }
        )
    return table


def main() -> dict:
    # Compile (or load the numba cache) before timing anything.
    occ, s, g = paper_map(0)
    for m in METHODS:
        search(occ, s, g, method=m)
    terrain = bench_terrain_map()
    ratios = bench_ratio_maps()
    costs = bench_cost_matrix()
    table = summarise(terrain["rows"] + ratios["rows"])
    print(f"\nterrain map {terrain['shape']} ({terrain['occupied_pct']:.0f}% occupied)")
    print(
        f"{'map':22} {'method':11} {'n':>3} {'len/A*':>7} {'max':>6} {'expans.':>9} "
        f"{'LOS':>9} {'ms':>9}"
    )
    for t in table:
        print(
            f"{t['map']:22} {t['method']:11} {t['queries']:3d} {t['ratio_to_a_star']:7.3f} "
            f"{t['max_ratio']:6.3f} {t['expansions']:9.0f} {t['los_checks']:9.0f} "
            f"{t['time_ms']:9.1f}"
        )
    print("\npure-Python heapq A* vs compiled, same terrain map and queries")
    print(
        f"{'python A* s':>12} {'py exp.':>8} {'A* s':>8} {'Theta* s':>9} {'Theta* x':>9} "
        f"{'A* x':>7}"
    )
    for q in terrain["speed"]:
        print(
            f"{q['python_a_star_s']:12.2f} {q['python_expansions']:8d} "
            f"{q['compiled_a_star_s']:8.3f} {q['theta_s']:9.3f} {q['theta_speedup']:9.1f} "
            f"{q['a_star_speedup']:7.1f}"
        )
    speedups = [q["theta_speedup"] for q in terrain["speed"]]
    print(
        f"Theta* speed-up over pure-Python A*: min {min(speedups):.1f}x, "
        f"median {float(np.median(speedups)):.1f}x"
    )
    print("\ncost matrix on the demo vineyard (4 m above the plants, 0.5 m voxels)")
    print(
        f"{'n':>4} {'method':11} {'tol':>5} {'pairs':>6} {'direct':>6} {'plane':>6} "
        f"{'search':>6} {'time s':>7}"
    )
    for c in costs["rows"]:
        print(
            f"{c['targets']:4d} {c['method']:11} {c['plane_tolerance']:5.2f} {c['pairs']:6d} "
            f"{c['direct']:6d} {c['plane_pairs']:6d} {c['searches']:6d} {c['time_s']:7.2f}"
        )
    result = {
        "summary": table,
        "terrain_map": terrain,
        "ratio_maps": ratios,
        "cost_matrix": costs,
        "theta_speedup_min": min(speedups),
        "theta_speedup_median": float(np.median(speedups)),
    }
    out = ROOT / "bench-out"
    out.mkdir(exist_ok=True)
    (out / "search.json").write_text(json.dumps(result, indent=1, default=str) + "\n")
    return result


if __name__ == "__main__":
    main()
