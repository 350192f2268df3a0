"""Flight operations at farm scale (issue #10): a 10 ha vineyard with 1000 plants
(planner.vineyard, seed 1), the whole mission (~4800 items) and its parts for a 16 KB
ArduCopter (--max-items 650).

Measured, each CLI step in its own process (wall time, peak resident memory and CPU from
os.wait4, imports included), talking real UDP on loopback to a `gcs sim` process:

- `gcs plan` of the whole field, and split with --max-items 650;
- `gcs upload` (+ the verifying download) of part 1, loss-free and through the lossy proxy
  (tests/gcs/lossy.py, 10 % drop, duplicates and reordering each way);
- `gcs upload` of the whole mission: refused (NO_SPACE), how fast and with what message;
- `gcs validate` of part 1, kinematic and 6-DoF, with its real-time factor;
- `gcs fly` of part 1 against `gcs sim --speedup` (kinematic): the ground station's CPU per
  simulated minute;
- the `gcs fly --resume` mission built after a stop half-way through part 1 (original path, and
  the way there planned over the DEM);
- FlightMonitor's cost per telemetry message on the whole mission's 1000 plants (the work
  gcs fly does for each message a vehicle with SD-card mission storage would send).

Run: ``.venv/bin/python tests/bench/bench_flight_ops.py``; writes ``bench-out/flight_ops.json``.
"""

from __future__ import annotations

import json
import os
import platform
import re
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "bench-out" / "flight_ops.json"
WORK = ROOT / "bench-out" / "flight_ops"
GCS = str(Path(sys.executable).with_name("gcs"))
SIM_SPEEDUP = 100.0
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "gcs"))


def _field() -> Any:
    from planner.vineyard import write_vineyard

    return write_vineyard(WORK / "field", n_targets=1000, seed=1, size_m=316, relief_m=20,
                          hill_length_m=300)  # fmt: skip


def _measured(args: list[str], timeout_s: float = 900.0) -> dict[str, Any]:
    """As _run, with the child's own CPU and peak memory (os.wait4)."""
    t0 = time.perf_counter()
    with open(WORK / "last.log", "w+") as log:
        proc = subprocess.Popen([GCS, *args], stdout=log, stderr=subprocess.STDOUT, cwd=WORK)
        deadline = time.monotonic() + timeout_s
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.monotonic() > deadline:
                proc.kill()
                pid, status, usage = os.wait4(proc.pid, 0)
                break
            time.sleep(0.02)
        proc.returncode = os.waitstatus_to_exitcode(status)
        log.seek(0)
        out = log.read()
    return {
        "rc": proc.returncode, "wall_s": round(time.perf_counter() - t0, 3),
        "cpu_s": round(usage.ru_utime + usage.ru_stime, 3),
        "peak_mb": round(usage.ru_maxrss / 1024.0, 1), "output": out,
    }  # fmt: skip


@contextmanager
def _sim(plan: Path, dem: Path, speedup: float) -> Any:
    from sitl_helpers import free_udp_port

    port = free_udp_port()
    log = open(WORK / "sim.log", "w")  # noqa: SIM115
    proc = subprocess.Popen(
        [GCS, "sim", "--dem", str(dem), "--plan", str(plan), "--connect",
         f"udpin:127.0.0.1:{port}", "--speedup", str(speedup), "--model", "kinematic"],
        stdout=log, stderr=subprocess.STDOUT, cwd=WORK,
    )  # fmt: skip
    time.sleep(1.5)
    try:
        yield port
    finally:
        proc.terminate()
        proc.wait(10)
        log.close()


def _times(out: str) -> dict[str, float]:
    got = re.search(r"in ([\d.]+) s; verified by download in ([\d.]+) s", out)
    return {"upload_s": float(got[1]), "verify_s": float(got[2])} if got else {}


def bench_plan(files: Any) -> tuple[dict[str, Any], list[Path]]:
    common = ["plan", "--dem", str(files.dem), "--targets", str(files.targets), "--obstacles",
              str(files.obstacles), "--home", files.home_arg, "--no-progress"]  # fmt: skip
    whole = _measured([*common, "-o", str(WORK / "big.plan")])
    split = _measured([*common, "--max-items", "650", "-o", str(WORK / "parts.plan")])
    parts = sorted(WORK.glob("parts-part*.plan"), key=lambda p: int(p.stem.split("part")[-1]))
    from gcs.mission.files import read_plan

    big = read_plan(WORK / "big.plan")
    sizes = [len(read_plan(p).items) for p in parts]
    rows = {
        "whole": {k: whole[k] for k in ("rc", "wall_s", "cpu_s", "peak_mb")} | {
            "items": len(big.items), "plants": len(big.spray_targets)},
        "split_650": {k: split[k] for k in ("rc", "wall_s", "cpu_s", "peak_mb")} | {
            "parts": len(parts), "items_per_part": sizes},
    }  # fmt: skip
    return rows, parts


def bench_upload(part: Path, big: Path, dem: Path, repeats: int = 3) -> dict[str, Any]:
    from lossy import Impairment, LossyProxy

    rows: dict[str, Any] = {}
    with _sim(part, dem, 1.0) as port:
        url = f"udpout:127.0.0.1:{port}"
        clean = []
        for k in range(repeats):
            args = ["upload", str(part), "--connect", url, "--no-progress"]
            got = _measured([*args, "--set-params"] if k == 0 else args)
            clean.append(got | _times(got["output"]))
        best = min(clean, key=lambda r: r["wall_s"])
        rows["clean"] = {k: best.get(k) for k in ("rc", "wall_s", "cpu_s", "peak_mb",
                                                     "upload_s", "verify_s")}  # fmt: skip
        rows["clean"]["wall_s_all"] = [r["wall_s"] for r in clean]
        imp = Impairment(drop=0.1, duplicate=0.05, reorder=0.05)
        with LossyProxy(("127.0.0.1", port), uplink=imp, downlink=imp, seed=1) as proxy:
            got = _measured(["upload", str(part), "--connect", f"udpout:127.0.0.1:{proxy.port}",
                             "--no-progress", "--timeout", "30"], timeout_s=300)  # fmt: skip
            keys = ("rc", "wall_s", "cpu_s", "peak_mb")
            rows["lossy_10pct"] = {k: got.get(k) for k in keys} | _times(got["output"])
            rows["lossy_10pct"]["proxy"] = dict(proxy.stats)
        got = _measured(["upload", str(big), "--connect", url, "--no-progress"])
        rows["whole_refused"] = {k: got.get(k) for k in ("rc", "wall_s", "cpu_s", "peak_mb")}
        rows["whole_refused"]["message"] = got["output"].strip().splitlines()[-1]
    return rows


def bench_validate(part: Path, files: Any) -> dict[str, Any]:
    rows: dict[str, Any] = {}
    for model in ("kinematic", "6dof"):
        report = WORK / f"validate-{model}.json"
        got = _measured(["validate", str(part), "--dem", str(files.dem), "--obstacles",
                         str(files.obstacles), "--model", model, "--report", str(report)],
                        timeout_s=1800)  # fmt: skip
        row = {k: got.get(k) for k in ("rc", "wall_s", "cpu_s", "peak_mb")}
        if report.exists():
            r = json.loads(report.read_text())
            row |= {k: r.get(k) for k in ("passed", "sim_time_s", "wall_time_s",
                                          "real_time_factor", "waypoints_reached",
                                          "waypoints_total")}  # fmt: skip
        rows[model] = row
    return rows


def bench_fly(part: Path, dem: Path) -> dict[str, Any]:
    report = WORK / "flight.json"
    for old in (report, report.with_suffix(".tlog")):
        old.unlink(missing_ok=True)
    with _sim(part, dem, SIM_SPEEDUP) as port:
        url = f"udpout:127.0.0.1:{port}"
        up = _measured(["upload", str(part), "--connect", url, "--set-params", "--no-progress"])
        got = _measured(["fly", str(part), "--connect", url, "--yes", "--report", str(report)],
                        timeout_s=1200)  # fmt: skip
    row: dict[str, Any] = {"upload_rc": up["rc"], "sim_speedup": SIM_SPEEDUP}
    row |= {k: got.get(k) for k in ("rc", "wall_s", "cpu_s", "peak_mb")}
    if report.exists():
        r = json.loads(report.read_text())
        minutes = float(r["flight_time_s"]) / 60.0
        row |= {
            "completed": r["completed"], "plants": r["plants"], "sprayed": len(r["sprayed"]),
            "flight_time_s": r["flight_time_s"],
            "achieved_speedup": round(r["flight_time_s"] / max(got["wall_s"], 1e-9), 1),
            "cpu_s_per_sim_min": round(got["cpu_s"] / minutes, 4) if minutes else None,
        }  # fmt: skip
    return row


def bench_resume(part: Path, files: Any) -> dict[str, Any]:
    from gcs.mavlink.flight_resume import planner_leg, resume_mission
    from gcs.mission.files import read_plan

    mission = read_plan(part)
    ids = [t.target_id for t in mission.spray_targets]
    sprayed = ids[: len(ids) // 2]
    t0 = time.perf_counter()
    plain = resume_mission(mission, sprayed)
    t1 = time.perf_counter()
    leg = planner_leg(mission, dem_path=files.dem, obstacles_path=files.obstacles)
    planned = resume_mission(mission, sprayed, leg=leg)
    t2 = time.perf_counter()
    return {
        "plants": len(ids), "sprayed_before": len(sprayed),
        "original_path_s": round(t1 - t0, 4), "original_path_items": len(plain.mission.items),
        "planner_s": round(t2 - t1, 3), "planner_items": len(planned.mission.items),
    }  # fmt: skip


class _Msg:
    def __init__(self, kind: str, **fields: Any) -> None:
        self._kind = kind
        self.__dict__.update(fields)

    def get_type(self) -> str:
        return self._kind

    def get_srcSystem(self) -> int:
        return 1

    def get_srcComponent(self) -> int:
        return 1


def bench_monitor(big: Path, max_s: float = 60.0) -> dict[str, Any]:
    """A whole-mission flight replayed into FlightMonitor: each item current in AUTO 2 times
    (MISSION_CURRENT at 2 Hz), every hover reached, a position between; µs per message (the
    messages of the first `max_s` seconds when it cannot keep up)."""
    from gcs.mavlink.flight import FlightMonitor
    from gcs.mission.files import read_plan

    mission = read_plan(big)
    t0 = time.perf_counter()
    monitor = FlightMonitor(mission, firmware="ardupilot", system_id=1)
    build_s = time.perf_counter() - t0
    monitor.feed(_Msg("HEARTBEAT", custom_mode=3, base_mode=128 | 1, system_status=4, type=2),
                 0.0)  # fmt: skip
    holds = {p.hold_seq for p in monitor.plants}
    msgs: list[_Msg] = []
    for seq in range(1, len(mission.items) + 1):
        for _ in range(2):
            msgs.append(_Msg("MISSION_CURRENT", seq=seq, mission_state=3))
            msgs.append(_Msg("GLOBAL_POSITION_INT", time_boot_ms=seq * 1000, lat=int(44.6e7),
                             lon=int(7.9e7), relative_alt=10_000))  # fmt: skip
        if seq in holds:
            msgs.append(_Msg("MISSION_ITEM_REACHED", seq=seq))
    t0 = time.perf_counter()
    statuses = fed = 0
    for k, msg in enumerate(msgs):
        monitor.feed(msg, float(k))
        fed += 1
        if k % 8 == 0:  # the status line: once a second at 4 Hz positions + 2 Hz current
            monitor.status(float(k))
            statuses += 1
        if k % 256 == 0 and time.perf_counter() - t0 > max_s:
            break  # too slow to finish: the rate so far
    feed_s = time.perf_counter() - t0
    return {
        "items": len(mission.items), "plants": len(monitor.plants), "messages": len(msgs),
        "fed": fed, "statuses": statuses, "build_s": round(build_s, 4),
        "feed_s": round(feed_s, 3), "us_per_message": round(1e6 * feed_s / fed, 2),
        "sprayed": len(monitor.sprayed),
    }  # fmt: skip


def main() -> dict[str, Any]:
    WORK.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    files = _field()
    data: dict[str, Any] = {"machine": platform.platform(), "python": platform.python_version(),
                            "field": "10 ha (316 m), 1000 plants, relief 20 m, seed 1"}  # fmt: skip
    data["plan"], parts = bench_plan(files)
    part = parts[0]
    data["upload"] = bench_upload(part, WORK / "big.plan", files.dem)
    data["validate"] = bench_validate(part, files)
    data["fly"] = bench_fly(part, files.dem)
    data["resume"] = bench_resume(part, files)
    data["monitor"] = bench_monitor(WORK / "big.plan")
    data["bench_s"] = round(time.perf_counter() - t0, 1)
    _print(data)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(data, indent=2) + "\n")
    return data


def _print(d: dict[str, Any]) -> None:
    p, u, v, f, r, m = (d[k] for k in ("plan", "upload", "validate", "fly", "resume", "monitor"))
    print(f"field: {d['field']}; part 1 = {p['split_650']['items_per_part'][0]} items")
    print(f"{'step':<34} {'wall s':>8} {'CPU s':>7} {'peak MB':>8}  detail")

    def row(name: str, x: dict[str, Any], detail: str) -> None:
        cpu = x.get("cpu_s")
        peak = x.get("peak_mb")
        print(f"{name:<34} {x.get('wall_s', float('nan')):>8.2f} "
              f"{cpu if cpu is not None else float('nan'):>7.2f} "
              f"{peak if peak is not None else float('nan'):>8.0f}  {detail}")  # fmt: skip

    row("gcs plan (whole)", p["whole"], f"{p['whole']['items']} items, rc {p['whole']['rc']}")
    row("gcs plan --max-items 650", p["split_650"], f"{p['split_650']['parts']} parts")
    c = u["clean"]
    row("gcs upload part 1 (loopback)", c,
        f"upload {c.get('upload_s')} s + verify {c.get('verify_s')} s")  # fmt: skip
    lo = u["lossy_10pct"]
    row("gcs upload part 1 (10% loss)", lo,
        f"upload {lo.get('upload_s')} s + verify {lo.get('verify_s')} s, rc {lo.get('rc')}")
    row("gcs upload whole (NO_SPACE)", u["whole_refused"], f"rc {u['whole_refused']['rc']}")
    for model, x in v.items():
        row(f"gcs validate part 1 ({model})", x,
            f"x{x.get('real_time_factor')} real time, {x.get('sim_time_s')} s sim, "
            f"passed {x.get('passed')}")  # fmt: skip
    row(f"gcs fly part 1 (sim x{f['sim_speedup']:g})", f,
        f"{f.get('cpu_s_per_sim_min')} CPU s/sim min, x{f.get('achieved_speedup')}, "
        f"{f.get('sprayed')}/{f.get('plants')} sprayed")  # fmt: skip
    print(f"gcs fly --resume build (half of part 1): original path {r['original_path_s']} s, "
          f"planned way there {r['planner_s']} s")
    print(f"FlightMonitor, whole mission ({m['plants']} plants): {m['us_per_message']} µs per "
          f"message ({m['fed']}/{m['messages']} messages in {m['feed_s']} s)")
    print("upload refused:", u["whole_refused"]["message"])


if __name__ == "__main__":
    main()
