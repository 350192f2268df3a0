"""Validate K drones' missions flown together: one SITL, system ids 1..K, one MAVLink link.

`validate_fleet(missions, ...)` builds one simulation with a vehicle per mission (system id k
at mission k's home, the pad `gcs plan --drones K` gave it; one terrain, the same obstacles and
wind, one clock), opens one UDP link to it and talks to each vehicle through
`Link.for_system(k)`: uploads each mission (verified by download), then starts each drone
from the ground station at its start delay (the plan's staggered starts), GUIDED, arm,
MISSION_START as for one drone. Telemetry is recorded per system id and each drone is judged
as `validate_mission` judges one; `min_separation_m` is the closest 3-D distance between two
airborne drones from that telemetry, time-aligned (gcs.validate.separation), and the
validation fails when it is below `separation_m` (by more than the telemetry's 2 cm
resolution, TELEMETRY_RESOLUTION_M).

Why the ground station starts the drones, not a NAV_DELAY before each takeoff: ArduCopter
accepts such a mission in AUTO on the ground (ModeAuto::init asks
AP_Mission::starts_with_takeoff_cmd, which skips NAV_DELAY), but while the delay runs the copter
sits armed and landed with zero throttle, so Copter::auto_disarm_check disarms it after
DISARM_DELAY (10 s by default, 127 s at most) and the disarm resets the mission: a stagger of
minutes would never take off. Waiting disarmed and arming at the drone's turn is also what a
crew does.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import GcsError
from gcs.mavlink.link import Link
from gcs.mavlink.vehicle_commands import start_mission
from gcs.mission.items import Mission
from gcs.outputs import check_output_file, check_output_folder
from gcs.validate.judge import Recorder, ValidationLimits, final_land_seq
from gcs.validate.run import (
    FlightEnd,
    PreparedDrone,
    ValidationResult,
    _free_udp_port,
    drone_result,
    prepare_drone,
    upload_for_validation,
)
from gcs.validate.separation import Approach, DroneTrack, closest_airborne_approach
from planner.terrain import Terrain, load_dem

__all__ = ["FleetValidation", "fleet_area_enu", "validate_fleet"]

log = logging.getLogger(__name__)

DEFAULT_SEPARATION_M = 5.0
#: what telemetry can tell apart: GLOBAL_POSITION_INT gives lat/lon in 1e-7 degree steps
#: (1.1 cm north, 0.8 cm east at 45 deg), so a distance between two reported positions is
#: known to about 2 cm; a closest approach that short of the separation is not a breach (pads
#: planned exactly `separation` apart meet it at the takeoff, give or take the quantisation)
TELEMETRY_RESOLUTION_M = 0.02


@dataclass(frozen=True, slots=True, kw_only=True)
class FleetValidation:
    """Every drone's result (drone k at index k-1), the closest approach and the verdict."""

    results: tuple[ValidationResult, ...]
    report: dict[str, Any]  # the fleet's report: min_separation_m, delays, each drone's verdict
    passed: bool
    problems: tuple[str, ...]
    approach: Approach | None


def fleet_area_enu(
    missions: Sequence[Mission], margin_m: float = 60.0
) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) in the ENU frame at the first mission's home around every
    positioned item and home of every mission: the part of the DEM the fleet can need."""
    from planner.geo import GeoOrigin, geodetic_to_enu

    first = missions[0]
    origin = GeoOrigin(lat_deg=first.home_lat_deg, lon_deg=first.home_lon_deg, alt_m=0.0)
    points = []
    for m in missions:
        points.append((m.home_lat_deg, m.home_lon_deg))
        points += [(i.lat_deg, i.lon_deg) for i in (*m.items, *m.fence, *m.rally)
                   if i.has_position]  # fmt: skip
    lat, lon = np.array(points).T
    xy = np.asarray(geodetic_to_enu(origin, lat, lon, 0.0), dtype=np.float64).reshape(-1, 3)
    lo, hi = xy[:, :2].min(axis=0) - margin_m, xy[:, :2].max(axis=0) + margin_m
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _delays(start_delays_s: Sequence[float] | None, k: int) -> list[float]:
    delays = [0.0] * k if start_delays_s is None else [float(d) for d in start_delays_s]
    if len(delays) != k:
        raise GcsError(f"{len(delays)} start delays for {k} drones: give one per drone")
    if any(not (math.isfinite(d) and d >= 0.0) for d in delays):
        raise GcsError("start delays must be numbers of seconds >= 0")
    return delays


def validate_fleet(
    missions: Sequence[Mission],
    *,
    dem_path: str | Path | None = None,
    terrain: Terrain | None = None,
    obstacles_path: str | Path | None = None,
    obstacles: Any = None,
    wind: object | None = None,
    speedup: float = 200.0,
    model: str = "auto",
    limits: ValidationLimits | None = None,
    telemetry_hz: float = 4.0,
    start_delays_s: Sequence[float] | None = None,
    separation_m: float = DEFAULT_SEPARATION_M,
    plots_dir: str | Path | None = None,
    plot_names: Sequence[str] | None = None,
    progress: Callable[[str, float], None] | None = None,
    on_telemetry: Callable[[Any], None] | None = None,
) -> FleetValidation:
    """Fly every mission at once in one SITL and judge each drone and their separation.
    `on_telemetry(msg)` sees every message of the flight (`msg.get_srcSystem()` is the drone)."""
    from sim.sitl.sitl import Sitl

    k = len(missions)
    if k == 0:
        raise GcsError("no missions to validate")
    if any(not m.items for m in missions):
        raise GcsError("a mission has no items: nothing to fly")
    if not (math.isfinite(speedup) and speedup > 0.0):
        raise GcsError(f"the simulation speed-up must be a positive number, got {speedup}")
    if not (math.isfinite(separation_m) and separation_m >= 0.0):
        raise GcsError(f"the separation must be a number of metres >= 0, got {separation_m}")
    delays = _delays(start_delays_s, k)
    names = list(plot_names) if plot_names is not None else [
        "flight.png" if d == 1 else f"flight-{d}.png" for d in range(1, k + 1)
    ]  # fmt: skip
    if plots_dir is not None:
        check_output_folder(plots_dir)
        if Path(plots_dir).is_dir():
            for name in names:
                check_output_file(Path(plots_dir) / name)
    limits = limits or ValidationLimits()
    first = missions[0]
    if terrain is None:
        if dem_path is None:
            raise GcsError("validation needs the terrain: give the DEM")
        terrain = load_dem(
            dem_path, home_lat_lon=(first.home_lat_deg, first.home_lon_deg),
            area_enu=fleet_area_enu(missions),
        )  # fmt: skip
    if obstacles is None and obstacles_path is not None:
        from planner.obstacles import read_obstacles

        obstacles = read_obstacles(obstacles_path, terrain.origin)
    drones = [
        prepare_drone(m, terrain, obstacles, None, wind=wind, model=model, system_id=d)
        for d, m in enumerate(missions, start=1)
    ]
    port = _free_udp_port()
    sitl = Sitl([d.autopilot for d in drones], f"udpin:127.0.0.1:{port}", speedup=speedup)
    if progress is not None:
        progress("compile", 0.0)
    sitl.warm_up()
    recorders = [Recorder(d.terrain, final_land_seq=final_land_seq(d.mission)) for d in drones]
    watches = [FlightEnd(d.mission, d.max_sim_time_s) for d in drones]
    wall0 = time.perf_counter()
    sim_limit_s = max(d.max_sim_time_s + t for d, t in zip(drones, delays, strict=True))
    with sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        views = [link.for_system(d) for d in range(1, k + 1)]
        for n, (view, drone) in enumerate(zip(views, drones, strict=True)):
            view.wait_vehicle(60.0)
            report_upload = (
                (lambda s, f, n=n: progress(s, (n + f) / k)) if progress is not None else None
            )
            upload_for_validation(view, drone.mission, telemetry_hz, report_upload)
        t0 = sitl.ap.t_s  # the clock every vehicle shares; delays count from here
        t0 = _fly(link, views, sitl, drones, recorders, watches, delays, t0, speedup,
                  sim_limit_s, wall0, progress, on_telemetry)  # fmt: skip
        sim_time_s = sitl.ap.t_s - t0  # from the first drone's start
    wall_s = time.perf_counter() - wall0
    results = []
    for d, (drone, recorder, watch) in enumerate(zip(drones, recorders, watches, strict=True), 1):
        result = drone_result(
            drone, recorder, exit_status=watch.exit_status, limits=limits, wind=wind,
            sim_time_s=(sitl.ap.t_s - watch.start_s) if math.isfinite(watch.start_s) else 0.0,
            wall_s=wall_s,
            link_info={"url": f"udp 127.0.0.1:{port}", "system_id": d,
                       "sitl_received": sitl.received, "sitl_sent": sitl.sent},
            plots_dir=plots_dir, plot_name=names[d - 1],
        )  # fmt: skip
        results.append(result)
    pairs = zip(recorders, results, strict=True)
    tracks = [_track(d, r, res, t0) for d, (r, res) in enumerate(pairs, 1)]
    approach = closest_airborne_approach(tracks)
    for result, track, delay in zip(results, tracks, delays, strict=True):
        airborne = track.t_s[track.agl_m > 1.0]
        result.report["start_delay_s"] = delay
        result.report["takeoff_at_s"] = round(float(airborne[0]), 2) if len(airborne) else None
    return _verdict(results, approach, delays, separation_m, sim_time_s, wall_s)


def _fly(
    link: Link,
    views: list[Link],
    sitl: Any,
    drones: list[PreparedDrone],
    recorders: list[Recorder],
    watches: list[FlightEnd],
    delays: list[float],
    t0: float,
    speedup: float,
    sim_limit_s: float,
    wall0: float,
    progress: Callable[[str, float], None] | None,
    on_telemetry: Callable[[Any], None] | None = None,
) -> float:
    """Start each drone at its delay, record every drone's telemetry until all have ended;
    returns the simulated time the first drones' missions began (the delays count from it)."""
    k = len(drones)
    waiting = set(range(k))
    last_report = 0.0
    wall_limit_s = 60.0 + sim_limit_s / max(speedup, 1.0) * 4.0
    # A start (GUIDED, arm, MISSION_START) takes a few command round trips: at x200 that is
    # seconds of simulated time. The first drones' missions begin when their start returns;
    # the delays count from there (`zero_s`), and later starts begin that much (`lead_s`)
    # early so that their MISSION_START lands on time.
    zero_s: float | None = None
    lead_s = 0.0
    while True:
        now_sim = sitl.ap.t_s
        if zero_s is None:
            due = [i for i in sorted(waiting) if now_sim - t0 >= delays[i]]
        else:
            due = [i for i in sorted(waiting) if now_sim + lead_s >= zero_s + delays[i]]
        if due:
            waiting.difference_update(due)
            before_s = sitl.ap.t_s
            _start_together([views[i] for i in due])
            after_s = sitl.ap.t_s
            if zero_s is None:
                zero_s = after_s - min(delays[i] for i in due)
                lead_s = after_s - before_s
            for i in due:
                log.info("drone %d started at %.1f s", i + 1, after_s - zero_s)
                watches[i].started(after_s)
        msg = link.recv(0.2)
        if msg is not None:
            src = msg.get_srcSystem()
            if 1 <= src <= k:
                recorders[src - 1].feed(msg)
                if on_telemetry is not None:
                    on_telemetry(msg)
        link.heartbeat()
        for i, watch in enumerate(watches):
            if i not in waiting:
                watch.update(recorders[i], sitl.fleet[i].failure)
        if not waiting and all(w.ended for w in watches):
            break
        if time.perf_counter() - wall0 > wall_limit_s:
            for w in watches:
                if not w.ended:
                    w.exit_status = "wall_timeout"
            break
        if progress is not None and now_sim - last_report > 5.0:
            last_report = now_sim
            progress("flight", now_sim - t0)
    end = time.monotonic() + 0.1
    while time.monotonic() < end and (msg := link.recv(0.02)) is not None:
        src = msg.get_srcSystem()
        if 1 <= src <= k:
            recorders[src - 1].feed(msg)
    return t0 if zero_s is None else zero_s


def _start_together(views: list[Link]) -> None:
    """GUIDED, arm, MISSION_START (as for one drone) to every view at once, one thread each:
    the drones due at the same time leave together, not one command exchange after another
    (at 200x a command's round trip is seconds of simulated time)."""
    import threading

    errors: list[BaseException] = []

    def start(view: Link) -> None:
        try:
            view.drain()  # copies the fleet loop already recorded
            start_mission(view)
        except BaseException as exc:  # raised below, in the caller's thread
            errors.append(exc)

    threads = [threading.Thread(target=start, args=(v,), daemon=True) for v in views]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    if errors:
        raise errors[0]


def _track(drone: int, recorder: Recorder, result: ValidationResult, t0: float) -> DroneTrack:
    """The drone's telemetry, its time counted from the fleet's start (`t0`, simulated)."""
    rows = np.array(recorder.pos, dtype=np.float64).reshape(-1, 4)
    return DroneTrack(
        drone=drone, t_s=rows[:, 0] - t0, lat_deg=rows[:, 1], lon_deg=rows[:, 2], alt_m=rows[:, 3],
        agl_m=np.asarray(result.flight.agl_m, dtype=np.float64),
    )  # fmt: skip


def _verdict(
    results: list[ValidationResult],
    approach: Approach | None,
    delays: list[float],
    separation_m: float,
    sim_time_s: float,
    wall_s: float,
) -> FleetValidation:
    problems: list[str] = []
    for d, r in enumerate(results, start=1):
        problems += [f"drone {d}: {p}" for p in r.problems]
    separation: dict[str, Any] = {"required_m": separation_m, "min_separation_m": None}
    if approach is not None:
        separation = approach.as_report(separation_m)
        if approach.distance_m < separation_m - TELEMETRY_RESOLUTION_M:
            a, b = approach.drones
            text = (
                f"drones {a} and {b} came {approach.distance_m:.1f} m apart at "
                f"{approach.t_s:.0f} s (< {separation_m:g} m)"
            )
            problems.append(text)
            for d in (a, b):  # the pair's own validations fail too
                r = results[d - 1]
                r.report["problems"] = [*r.report["problems"], text]
                r.report["passed"] = False
                results[d - 1] = replace(r, passed=False, problems=(*r.problems, text))
    min_sep = None if approach is None else round(approach.distance_m, 2)
    for r in results:  # each drone's report carries the fleet's separation (DESIGN.md key)
        r.report["min_separation_m"] = min_sep
        r.report["separation"] = separation
    report: dict[str, Any] = {
        "drones": len(results),
        "passed": not problems,
        "completed": all(r.report["completed"] for r in results),
        "min_separation_m": min_sep,
        "separation": separation,
        "start_delays_s": {str(d): t for d, t in enumerate(delays, start=1)},
        "kept_apart_by": "staggered starts from the ground station"
        if any(t > 0 for t in delays) else "separate areas: started together",
        "sim_time_s": round(sim_time_s, 3),
        "wall_time_s": round(wall_s, 3),
        "problems": problems,
        "per_drone": [
            {"drone": d, "passed": r.passed, "completed": r.report["completed"],
             "exit_status": r.report["exit_status"],
             "start_delay_s": r.report["start_delay_s"], "takeoff_at_s": r.report["takeoff_at_s"],
             "waypoints_reached": r.report["waypoints_reached"],
             "waypoints_total": r.report["waypoints_total"]}
            for d, r in enumerate(results, start=1)
        ],
    }  # fmt: skip
    return FleetValidation(
        results=tuple(results), report=report, passed=not problems, problems=tuple(problems),
        approach=approach,
    )  # fmt: skip
