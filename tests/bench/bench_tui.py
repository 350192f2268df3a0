"""TUI benchmark: drawing the field map (rasterise + strips) at common terminal sizes, and the
headless app's latencies (start to demo loaded, plan key to table shown, resize redraw).

Run: ``.venv/bin/python tests/bench/bench_tui.py``; writes ``bench-out/tui.json``.
Aim: the map's redraw well under 100 ms at 240 x 70 (the whole-screen relayout of a resize,
measured through the Pilot, is Textual's and includes the Pilot's own waits).
"""

from __future__ import annotations

import asyncio
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "bench-out" / "tui.json"
sys.path.insert(0, str(ROOT / "tests" / "gcs" / "tui"))

from tui_helpers import settle  # noqa: E402

from gcs.mission.planning import PlanRequest  # noqa: E402
from gcs.tui import jobs  # noqa: E402
from gcs.tui.app import SprayGcsApp  # noqa: E402
from gcs.tui.map_raster import rasterize  # noqa: E402
from gcs.tui.widgets.field_map import FieldMap  # noqa: E402

SIZES = ((80, 24), (160, 50), (240, 70))


def bench_raster(repeats: int = 7) -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        paths = jobs.write_demo(Path(tmp))
        request = PlanRequest(
            dem=Path(paths["dem"]),
            targets=Path(paths["targets"]),
            obstacles=Path(paths["obstacles"]),
            home=tuple(float(v) for v in paths["home"].split(",")),
        )  # type: ignore[arg-type]
        layers = jobs.plan_layers(jobs.make_plan(request))
    rows = []
    for cols, lines in SIZES:
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            rasterize(layers, cols, lines)
            times.append(time.perf_counter() - t0)
        rows.append({"cols": cols, "rows": lines, "rasterize_ms": 1e3 * statistics.median(times)})
    return rows


async def _app_latencies() -> dict[str, Any]:
    app = SprayGcsApp()
    t0 = time.perf_counter()
    async with app.run_test(size=(160, 50)) as pilot:
        await settle(app, pilot)
        loaded_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        await pilot.press("p")
        await settle(app, pilot)
        plan_s = time.perf_counter() - t1
        redraw = []
        field_map = app.query_one(FieldMap)
        for cols, lines in (*SIZES, (160, 50)):
            t2 = time.perf_counter()
            await pilot.resize_terminal(cols, lines)
            await pilot.pause()
            whole_ms = 1e3 * (time.perf_counter() - t2)
            t3 = time.perf_counter()
            field_map._rebuild()  # the map's own share: rasterise and build its strips
            map_ms = 1e3 * (time.perf_counter() - t3)
            size = f"{field_map.size.width}x{field_map.size.height}"
            redraw.append(
                {"terminal": f"{cols}x{lines}", "map": size, "ms": whole_ms, "map_ms": map_ms}
            )
        assert app.planned is not None
        return {"start_to_demo_loaded_s": loaded_s, "plan_key_to_table_s": plan_s,
                "planner_reported_s": app.planned.report["planning_time_s"],
                "resize_redraw": redraw}  # fmt: skip


def main() -> dict[str, Any]:
    raster = bench_raster()
    app = asyncio.run(_app_latencies())
    print(f"{'terminal':>10} {'rasterize ms':>13}")
    for r in raster:
        print(f"{r['cols']:>5}x{r['rows']:<4} {r['rasterize_ms']:>13.1f}")
    print(
        f"start -> demo loaded {app['start_to_demo_loaded_s']:.2f} s; plan key -> table "
        f"{app['plan_key_to_table_s']:.2f} s (planner {app['planner_reported_s']:.2f} s)"
    )
    for r in app["resize_redraw"]:
        print(
            f"  resize to {r['terminal']:>7} (map {r['map']:>7}): whole screen {r['ms']:.0f} ms,"
            f" map {r['map_ms']:.0f} ms"
        )
    result = {"raster": raster, "app": app, "python": platform.python_version(),
              "machine": platform.machine()}  # fmt: skip
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    main()
