"""MAVLink benchmark: a 500-item upload (+ verifying download) on loopback, the same through a
lossy proxy, and the real-time factor of `gcs validate` on the demo vineyard plan.

Run: ``.venv/bin/python tests/bench/bench_mavlink.py``; writes ``bench-out/mavlink.json``.
Targets (issue 6): upload of 500 items < 1 s; validate >= 50x real time (aim 200x).
"""

from __future__ import annotations

import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "bench-out" / "mavlink.json"
sys.path.insert(0, str(ROOT / "tests" / "gcs"))

from lossy import Impairment, LossyProxy  # noqa: E402
from sitl_helpers import free_udp_port, running_sitl, survey  # noqa: E402

from gcs.errors import VerifyError  # noqa: E402
from gcs.mavlink.link import Link, upload_mission  # noqa: E402
from gcs.mavlink.verify import verify_mission  # noqa: E402
from gcs.mission.items import Mission  # noqa: E402
from gcs.mission.planning import PlanRequest, plan_files  # noqa: E402
from gcs.validate.run import validate_mission  # noqa: E402
from planner.vineyard import write_vineyard  # noqa: E402


def _verified(sent: Mission, back: Mission) -> bool:
    try:
        verify_mission(sent, back, firmware="ardupilot")
    except VerifyError:
        return False
    return True


def bench_upload(n_items: int, repeats: int = 5) -> dict[str, Any]:
    port = free_udp_port()
    mission = survey(n_items)
    up, verify = [], []
    with running_sitl(f"udpin:127.0.0.1:{port}"), Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(10.0)
        for _ in range(repeats):
            result = upload_mission(link, mission)
            verify_mission(mission, result.downloaded, firmware="ardupilot")  # as it stores it
            up.append(result.upload_s)
            verify.append(result.verify_s)
    return {
        "items": n_items, "repeats": repeats,
        "upload_s_median": statistics.median(up), "verify_s_median": statistics.median(verify),
        "total_s_median": statistics.median(u + v for u, v in zip(up, verify, strict=True)),
        "target_upload_s": 1.0,
    }  # fmt: skip


def bench_lossy(n_items: int, seed: int = 1) -> dict[str, Any]:
    port = free_udp_port()
    mission = survey(n_items)
    imp = Impairment(drop=0.2, duplicate=0.05, reorder=0.05)
    with (
        running_sitl(f"udpin:127.0.0.1:{port}"),
        LossyProxy(("127.0.0.1", port), uplink=imp, downlink=imp, seed=seed) as proxy,
        Link(f"udpout:127.0.0.1:{proxy.port}") as link,
    ):
        link.wait_vehicle(20.0)
        result = upload_mission(link, mission)
    return {
        "items": n_items, "loss_each_way": 0.2, "verified": _verified(mission, result.downloaded),
        "upload_s": result.upload_s, "verify_s": result.verify_s, "proxy": proxy.stats,
    }  # fmt: skip


def bench_validate(speedups: tuple[float, ...], n_targets: int = 30) -> list[dict[str, Any]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        scenario = write_vineyard(tmp, n_targets=n_targets, seed=0)
        request = PlanRequest(
            dem=scenario.dem, targets=scenario.targets, obstacles=scenario.obstacles,
            home=(scenario.home_lat_deg, scenario.home_lon_deg), seed=0,
        )  # fmt: skip
        result = plan_files(request, output=Path(tmp) / "mission.plan")
        mission = result.missions[0]
        validate_mission(mission, terrain=result.inputs.terrain, speedup=50.0)  # warm numba
        for speedup in speedups:
            for wind in (None, "5,270"):
                from gcs.commands._args import parse_wind

                check = validate_mission(
                    mission, terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
                    speedup=speedup, wind=parse_wind(wind) if wind else None,
                )  # fmt: skip
                r = check.report
                rows.append({
                    "speedup": speedup, "wind": wind or "calm", "passed": check.passed,
                    "items": len(mission.items), "sim_time_s": r["sim_time_s"],
                    "wall_time_s": r["wall_time_s"], "real_time_factor": r["real_time_factor"],
                    "max_cross_track_m": r["max_cross_track_m"],
                    "min_terrain_clearance_m": r["min_terrain_clearance_m"],
                })  # fmt: skip
    return rows


def main() -> dict[str, Any]:
    t0 = time.perf_counter()
    data: dict[str, Any] = {
        "machine": platform.platform(), "python": platform.python_version(),
        "upload": [bench_upload(n) for n in (100, 500)],
        "lossy_upload": bench_lossy(300),
        "validate": bench_validate((200.0, 1000.0)),
    }  # fmt: skip
    data["bench_s"] = time.perf_counter() - t0
    print("upload on loopback (kinematic SITL, ArduPilot layout, verified by download)")
    print(f"{'items':>6} {'upload s':>9} {'verify s':>9}")
    for row in data["upload"]:
        print(f"{row['items']:>6} {row['upload_s_median']:>9.3f} {row['verify_s_median']:>9.3f}")
    lossy = data["lossy_upload"]
    print(f"lossy 20%/20%: {lossy['items']} items, verified={lossy['verified']}, "
          f"upload {lossy['upload_s']:.1f} s, verify {lossy['verify_s']:.1f} s")  # fmt: skip
    print("validate (6-DoF SITL over loopback MAVLink, demo vineyard plan)")
    print(
        f"{'speedup':>8} {'wind':>6} {'sim s':>7} {'wall s':>7} {'RTF':>6} {'xtrack m':>9} passed"
    )
    for row in data["validate"]:
        print(
            f"{row['speedup']:>8g} {row['wind']:>6} {row['sim_time_s']:>7.1f} "
            f"{row['wall_time_s']:>7.2f} {row['real_time_factor']:>6.1f} "
            f"{row['max_cross_track_m']:>9} {row['passed']}"
        )
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, indent=2) + "\n")
    return data


if __name__ == "__main__":
    main()
