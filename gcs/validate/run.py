"""Validate a mission by flying it in the SITL over a real MAVLink loopback link.

`validate_mission(mission, dem_path=...)` starts the SITL (sim.sitl.sitl, 6-DoF model) on a free
127.0.0.1 UDP port in a thread, uploads the mission through the same client as `gcs upload`
(verified by download), arms in GUIDED, starts the mission (AUTO), follows the telemetry to
the end (mission complete and landed, a crash, or a time limit) and judges the flight against
the plan and the terrain: cross-track error to the planned polyline, clearance above the
terrain and obstacles, battery left. Everything it judges comes from telemetry
(GLOBAL_POSITION_INT, ATTITUDE, BATTERY_STATUS, MISSION_ITEM_REACHED, HEARTBEAT), as it would
from a real vehicle.
"""

from __future__ import annotations

import json
import logging
import math
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.errors import GcsError
from gcs.mavlink.link import Link, upload_mission
from gcs.mavlink.vehicle_commands import command_long, start_mission
from gcs.mission.items import Mission
from gcs.outputs import check_output_file, check_output_folder
from gcs.validate.judge import (
    FlightLog,
    Recorder,
    ValidationLimits,
    final_land_seq,
    judge,
    planned_enu,
)
from planner.atomic import atomic_path, atomic_paths
from planner.terrain import Terrain, load_dem
from sim.params import Airframe

__all__ = [
    "DemoValidation",
    "FlightLog",
    "ValidationLimits",
    "ValidationResult",
    "validate_demo",
    "validate_mission",
    "write_report",
]

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
_QUIET_IDS = (1, 24, 32, 74, 242, 245)  # streams validation does not need: switched off


@dataclass(frozen=True, slots=True, kw_only=True)
class ValidationResult:
    """The report (DESIGN.md keys and a few more), whether it passed, and the flight log."""

    report: dict[str, Any]
    passed: bool
    problems: tuple[str, ...]
    flight: FlightLog
    plots: dict[str, Path] = field(default_factory=dict)
    terrain: Terrain | None = None  # the terrain flown over (for figures drawn afterwards)


_DISARM_END_S = 3.0  # simulated seconds disarmed before a flight counts as ended


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def mission_area_enu(mission: Mission, margin_m: float = 60.0) -> tuple[float, float, float, float]:
    """(xmin, ymin, xmax, ymax) in the ENU frame at home around every positioned item, home,
    fence and rally point: the part of the DEM a flight of `mission` can need."""
    from planner.geo import GeoOrigin, geodetic_to_enu

    origin = GeoOrigin(lat_deg=mission.home_lat_deg, lon_deg=mission.home_lon_deg, alt_m=0.0)
    points = [(i.lat_deg, i.lon_deg) for i in (*mission.items, *mission.fence, *mission.rally)
              if i.has_position]  # fmt: skip
    xy = np.zeros((1, 2))
    if points:
        lat, lon = np.array(points).T
        xy = np.vstack([xy, geodetic_to_enu(origin, lat, lon, 0.0)[:, :2]])
    lo, hi = xy.min(axis=0) - margin_m, xy.max(axis=0) + margin_m
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _at_home(terrain: Terrain, obstacles: Any, home: tuple[float, float]) -> tuple[Terrain, Any]:
    """The terrain (and obstacles) re-anchored at the mission's home when they were read for
    another one, e.g. the plan's home for drone 2 that takes off from its own pad: the SITL's
    vehicle starts at its frame's origin."""
    from dataclasses import replace

    from planner.geo import GeoOrigin, geodetic_to_enu
    from planner.obstacles import Obstacles

    offset = np.asarray(geodetic_to_enu(terrain.origin, home[0], home[1]), dtype=np.float64)
    dx, dy = float(offset.reshape(-1)[0]), float(offset.reshape(-1)[1])
    if math.hypot(dx, dy) < 0.05:
        return terrain, obstacles
    up = float(terrain.height_at(np.array([dx, dy])))
    if not math.isfinite(up):
        raise GcsError(f"the mission's home {home[0]:.7f}, {home[1]:.7f} is outside the terrain")
    moved = Terrain(
        origin=GeoOrigin(lat_deg=home[0], lon_deg=home[1], alt_m=terrain.origin.alt_m + up),
        x0_m=terrain.x0_m - dx, y0_m=terrain.y0_m - dy, cell_m=terrain.cell_m,
        heights_m=terrain.heights_m - up, source=terrain.source,
    )  # fmt: skip
    if obstacles is None:
        return moved, None
    shift = np.array([dx, dy])
    items = tuple(
        replace(
            item,
            polygon_enu=None if item.polygon_enu is None else item.polygon_enu - shift,
            line_enu=None if item.line_enu is None else item.line_enu - shift,
            point_enu=None if item.point_enu is None else item.point_enu - shift,
        )
        for item in obstacles.items
    )
    return moved, Obstacles(items=items)


def _solid_for(terrain: Terrain, obstacles_path: str | Path | None, obstacles: Any) -> Any:
    from planner.obstacles import read_obstacles
    from planner.voxels import voxelize

    if obstacles is None and obstacles_path is not None:
        obstacles = read_obstacles(obstacles_path, terrain.origin)
    if obstacles is None or not len(obstacles):
        return None
    x0, y0, x1, y1 = terrain.bounds
    inner = (x0 + 0.5, y0 + 0.5, x1 - 0.5, y1 - 0.5)  # whole voxel columns over the DEM
    return voxelize(
        terrain, obstacles, voxel_m=0.5, clearance_h_m=0.0, clearance_v_m=0.0, area_enu=inner
    )


def validate_mission(
    mission: Mission,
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
    max_sim_time_s: float | None = None,
    plots_dir: str | Path | None = None,
    plot_name: str = "flight.png",
    progress: Callable[[str, float], None] | None = None,
    on_telemetry: Callable[[Any], None] | None = None,
    airframe: Airframe | None = None,
    flown_mission: Mission | None = None,
) -> ValidationResult:
    """Fly `mission` in the SITL over loopback MAVLink and judge it (see the module docstring).

    `airframe` (sim.params.Airframe, e.g. a Monte-Carlo run's mass and battery) replaces the
    6-DoF model's default sprayer. `flown_mission`, when given, is the mission uploaded and
    flown while the flight is judged against `mission`: the same items moved, e.g. by a
    navigation error (the autopilot steers its estimate onto the plan, so the true track is
    the plan less the error; gcs.validate.montecarlo_flight.nav_shifted_mission).

    `obstacles` (planner Obstacles, or `obstacles_path` GeoJSON) are voxelised to measure the
    clearance and to let the 6-DoF model detect collisions. `progress(stage, value)` reports
    "compile" (0.0: the flight model compiles now if it is not cached),
    "upload" (fraction) and "flight" (simulated seconds). The figure goes to
    `plots_dir`/`plot_name`; that path is checked before the flight. An empty mission or a
    speed-up that is not a positive number raises GcsError before anything starts.
    `on_telemetry(msg)` sees every MAVLink message received during the flight (a live view).
    """
    from sim.sitl.sitl import Sitl

    if not mission.items:
        raise GcsError("the mission has no items: nothing to fly")
    if not (math.isfinite(speedup) and speedup > 0.0):
        raise GcsError(f"the simulation speed-up must be a positive number, got {speedup}")
    if plots_dir is not None:
        check_output_folder(plots_dir)
        if Path(plots_dir).is_dir():
            check_output_file(Path(plots_dir) / plot_name)
    limits = limits or ValidationLimits()
    home = (mission.home_lat_deg, mission.home_lon_deg)
    if terrain is None:
        if dem_path is None:
            raise GcsError("validation needs the terrain: give the DEM")
        terrain = load_dem(dem_path, home_lat_lon=home, area_enu=mission_area_enu(mission))
    elif obstacles is None and obstacles_path is not None:
        from planner.obstacles import read_obstacles

        obstacles = read_obstacles(obstacles_path, terrain.origin)
    drone = prepare_drone(
        mission, terrain, obstacles, obstacles_path, wind=wind, model=model,
        max_sim_time_s=max_sim_time_s, airframe=airframe,
    )  # fmt: skip
    if flown_mission is not None:
        if len(flown_mission.items) != len(mission.items):
            raise GcsError("the flown mission must have the judged mission's items, moved")
        # judged against the plan's polyline, its refill touch-downs where they were flown
        from dataclasses import replace

        drone = replace(drone, mission=flown_mission)
    autopilot = drone.autopilot
    port = _free_udp_port()
    sitl = Sitl(autopilot, f"udpin:127.0.0.1:{port}", speedup=speedup)
    recorder = Recorder(drone.terrain, final_land_seq=final_land_seq(drone.mission))
    if progress is not None:
        progress("compile", 0.0)  # the flight model compiles now on a machine's first run
    sitl.warm_up()  # compile the flight model (numba) before the clock starts
    wall0 = time.perf_counter()
    watch = FlightEnd(mission, drone.max_sim_time_s)
    with sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(60.0)  # the first flight of a session may compile the model
        upload_for_validation(link, flown_mission or mission, telemetry_hz, progress)
        start_mission(link)  # as QGroundControl on ArduCopter: GUIDED, arm, MISSION_START
        watch.started(autopilot.t_s)
        last_report = 0.0
        while True:
            msg = link.recv(0.5)
            if msg is not None:
                recorder.feed(msg)
                if on_telemetry is not None:
                    on_telemetry(msg)
            link.heartbeat()
            if watch.update(recorder, autopilot.failure) is not None:
                break
            if time.perf_counter() - wall0 > 60.0 + drone.max_sim_time_s / max(speedup, 1.0) * 4.0:
                watch.exit_status = "wall_timeout"
                break
            if progress is not None and recorder.t_s - last_report > 5.0:
                last_report = recorder.t_s
                progress("flight", recorder.t_s - watch.start_s)
        # drain what is in flight (the last position rows and the final battery report)
        end = time.monotonic() + 0.1
        while time.monotonic() < end and (msg := link.recv(0.02)) is not None:
            recorder.feed(msg)
        sim_time_s = autopilot.t_s - watch.start_s
    wall_s = time.perf_counter() - wall0
    return drone_result(
        drone, recorder, exit_status=watch.exit_status, limits=limits, wind=wind,
        sim_time_s=sim_time_s, wall_s=wall_s,
        link_info={"url": f"udp 127.0.0.1:{port}", "sitl_received": sitl.received,
                   "sitl_sent": sitl.sent},
        plots_dir=plots_dir, plot_name=plot_name,
    )  # fmt: skip


@dataclass(frozen=True, slots=True, kw_only=True)
class PreparedDrone:
    """One drone ready to fly in the SITL: its mission, the terrain and obstacles anchored at
    its home (the SITL vehicle starts at its frame's origin), the voxels, the planned
    polyline, its time limit and its autopilot."""

    mission: Mission
    terrain: Terrain
    solid: Any
    planned: FloatArray
    max_sim_time_s: float
    autopilot: Any


def prepare_drone(
    mission: Mission,
    terrain: Terrain,
    obstacles: Any,
    obstacles_path: str | Path | None,
    *,
    wind: object | None,
    model: str,
    max_sim_time_s: float | None = None,
    system_id: int = 1,
    airframe: Airframe | None = None,
) -> PreparedDrone:
    """The SITL vehicle for `mission` (system id `system_id`) and what judging it needs;
    `airframe` flies the 6-DoF model with that airframe instead of the default sprayer."""
    from sim.sitl.autopilot import AutopilotConfig
    from sim.sitl.sitl import build_autopilot

    home = (mission.home_lat_deg, mission.home_lon_deg)
    terrain, obstacles = _at_home(terrain, obstacles, home)
    solid = _solid_for(terrain, None if obstacles is not None else obstacles_path, obstacles)
    planned = planned_enu(mission, terrain)
    if max_sim_time_s is None:
        length = (
            float(np.sum(np.linalg.norm(np.diff(planned, axis=0), axis=1)))
            if len(planned) > 1
            else 0.0
        )
        holds = sum(
            max(i.param1, 0.0)
            for i in mission.items
            if i.command in (16, 19) and math.isfinite(i.param1)
        )
        max_sim_time_s = (
            3.0 * (length / max(min(mission.cruise_speed_m_s, 5.0), 1.0) + holds) + 300.0
        )
    config = AutopilotConfig(system_id=system_id)
    if airframe is None:
        autopilot = build_autopilot(
            home_lat_lon=home, terrain=terrain, solid=solid, wind=wind, model=model,
            config=config,
        )  # fmt: skip
    else:
        autopilot = _autopilot_with(airframe, terrain, solid, wind, model, config)
    return PreparedDrone(
        mission=mission, terrain=terrain, solid=solid, planned=planned,
        max_sim_time_s=max_sim_time_s, autopilot=autopilot,
    )  # fmt: skip


def _autopilot_with(
    airframe: Airframe, terrain: Terrain, solid: Any, wind: object | None, model: str,
    config: Any,
) -> Any:  # fmt: skip
    """The SITL vehicle as sim.sitl.sitl.build_autopilot assembles it, with the 6-DoF model of
    `airframe` (build_autopilot always flies the default sprayer)."""
    from sim.sitl.autopilot import Autopilot
    from sim.vehicle import make_vehicle

    if model not in ("auto", "6dof"):
        raise GcsError(f"an airframe needs the 6-DoF model, not {model!r}")

    def ground(x_m: float, y_m: float) -> float:
        return float(terrain.height_at(np.array([x_m, y_m])))

    h0 = ground(0.0, 0.0)
    start = np.array([0.0, 0.0, h0 if math.isfinite(h0) else 0.0])
    kwargs: dict[str, Any] = {"terrain": terrain, "start_enu": start, "airframe": airframe}
    if wind is not None:
        kwargs["wind"] = wind
    if solid is not None:
        kwargs["solid"] = solid
    return Autopilot(make_vehicle(**kwargs), terrain.origin, config=config, ground_m=ground)


def upload_for_validation(
    link: Link,
    mission: Mission,
    telemetry_hz: float,
    progress: Callable[[str, float], None] | None = None,
) -> None:
    """Set the telemetry rates, then upload (verified, parameters the mission needs set)."""
    # rates first: at x200 the default streams are ~10 000 messages a wall second, which the
    # upload of a long mission has to read through (a 581-item part took seconds)
    period_us = 1e6 / telemetry_hz
    command_long(link, 511, 33.0, period_us)  # GLOBAL_POSITION_INT
    command_long(link, 511, 30.0, 2.0 * period_us)  # ATTITUDE, for the plots
    for msg_id in _QUIET_IDS:
        command_long(link, 511, float(msg_id), -1.0)
    # a mission that lands to refill and continues needs MIS_OPTIONS bit 2
    # (ContinueAfterLand), as on ArduCopter: set through the parameter protocol
    uploaded = upload_mission(
        link, mission, set_params=True,
        progress=(lambda _s, d, n: progress("upload", d / max(n, 1))) if progress else None,
    )  # fmt: skip
    for note in uploaded.params_set:
        log.info("%s", note)


class FlightEnd:
    """When a validation flight is over, from its telemetry: the mission complete and landed
    (or hovering at the end), a disarm that lasts, a crash, or the simulated time limit."""

    def __init__(self, mission: Mission, max_sim_time_s: float) -> None:
        self.mission = mission
        self.max_sim_time_s = max_sim_time_s
        self.start_s: float = math.nan  # simulated time of MISSION_START (nan: not started)
        self.exit_status: str = "timeout"
        self.ended = False
        self._disarmed_at: float | None = None

    def started(self, t_s: float) -> None:
        self.start_s = t_s

    def update(self, recorder: Recorder, failure: str | None = None) -> str | None:
        """The exit status once the flight ended (None while it goes on)."""
        if self.ended:
            return self.exit_status
        status = self._check(recorder, failure)
        if status is not None:
            self.exit_status, self.ended = status, True
        return status

    def _check(self, recorder: Recorder, failure: str | None) -> str | None:
        if recorder.emergency:
            return failure or "crash"
        if recorder.was_armed and not recorder.armed:
            # a refill landing disarms for an instant before the vehicle re-arms on the
            # ground; only a disarm that lasts ends the flight
            if self._disarmed_at is None:
                self._disarmed_at = recorder.t_s
            done = recorder.mission_state == 5 or recorder.landed_last
            if done or recorder.t_s - self._disarmed_at > _DISARM_END_S:
                return "complete" if done else "landed_early"
        else:
            self._disarmed_at = None
        if recorder.mission_state == 5 and recorder.armed and _hovering_at_end(self.mission):
            return "complete"
        if math.isfinite(self.start_s) and recorder.t_s - self.start_s > self.max_sim_time_s:
            return "timeout"
        return None


def drone_result(
    drone: PreparedDrone,
    recorder: Recorder,
    *,
    exit_status: str,
    limits: ValidationLimits,
    wind: object | None,
    sim_time_s: float,
    wall_s: float,
    link_info: dict[str, Any],
    plots_dir: str | Path | None,
    plot_name: str,
) -> ValidationResult:
    """Judge one drone's recorded flight and build its report (DESIGN.md keys)."""
    mission, terrain, solid = drone.mission, drone.terrain, drone.solid
    flight = recorder.flight(drone.planned)
    report, problems = judge(flight, mission, solid=solid, terrain=terrain, limits=limits)
    completed = exit_status == "complete" and (
        report["waypoints_reached"] == report["waypoints_total"]
    )
    battery = recorder.battery_pct
    if battery is not None and battery < limits.min_battery_left_pct:
        problems.append(f"battery left {battery:.0f}% < {limits.min_battery_left_pct:g}%")
    if exit_status != "complete":
        problems.insert(0, f"flight ended: {exit_status}")
    wind_desc = (
        wind.describe()
        if wind is not None and hasattr(wind, "describe")
        else {"model": "none", "speed_m_s": 0.0}
    )
    full = {
        "completed": bool(completed),
        "exit_status": exit_status,
        **report,
        "energy_wh": None if recorder.energy_wh is None else round(recorder.energy_wh, 3),
        "battery_left_pct": battery,
        "sim_time_s": round(sim_time_s, 3),
        "wall_time_s": round(wall_s, 3),
        "real_time_factor": round(sim_time_s / wall_s, 1) if wall_s > 0 else None,
        "wind": wind_desc,
        "passed": not problems,
        "problems": problems,
        "limits": {k: getattr(limits, k) for k in ValidationLimits.__dataclass_fields__},
        "flight_model": type(drone.autopilot.model).__name__,
        "telemetry_rows": len(flight.t_s),
        "link": link_info,
    }
    plots: dict[str, Path] = {}
    if plots_dir is not None:
        from gcs.validate.plots import write_validation_plots

        plots = write_validation_plots(flight, terrain, plots_dir, name=plot_name)
    return ValidationResult(
        report=full, passed=not problems, problems=tuple(problems), flight=flight, plots=plots,
        terrain=terrain,
    )  # fmt: skip


def _hovering_at_end(mission: Mission) -> bool:
    """True when the mission ends without landing (the vehicle hovers when it completes)."""
    last_nav = [i for i in mission.items if i.command in (16, 19, 20, 21, 22)]
    return bool(last_nav) and last_nav[-1].command not in (20, 21)


def write_outputs(
    result: ValidationResult, *, report: str | Path | None, plots_dir: str | Path | None
) -> list[Path]:
    """The report and flight.png written together, all or nothing (planner.atomic)."""
    finals: list[Path] = [Path(report)] if report else []
    if plots_dir is not None:
        Path(plots_dir).mkdir(parents=True, exist_ok=True)
        finals.append(Path(plots_dir) / "flight.png")
    if not finals:
        return []
    with atomic_paths(finals) as tmps:
        if report:
            tmps[0].write_text(_report_json(result.report))
        if plots_dir is not None:
            from gcs.validate.plots import write_validation_plots

            assert result.terrain is not None
            write_validation_plots(result.flight, result.terrain, tmps[-1].parent,
                                   name=tmps[-1].name)  # fmt: skip
    return finals


def write_report(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report as JSON, atomically."""
    out = Path(path)
    with atomic_path(out) as tmp:
        tmp.write_text(_report_json(report))
    return out


def _report_json(report: dict[str, Any]) -> str:
    return json.dumps(report, indent=2, allow_nan=False) + "\n"


@dataclass(frozen=True, slots=True, kw_only=True)
class DemoValidation:
    """One drone's validation in `gcs demo`: its number (1..K), the result, the report path."""

    drone: int
    result: ValidationResult
    report_path: Path


def validate_demo(result: Any, out_dir: str | Path) -> list[DemoValidation]:
    """`gcs demo`'s validation step: fly the drones' missions of a PlanResult and write
    validation.json and flight.png (drone 1) or validation-K.json and flight-K.png (drone
    K >= 2) into `out_dir`. Several drones fly together in one simulation (gcs.validate.fleet),
    started at the plan's staggered starts and judged on their separation too: each report
    then carries `min_separation_m` and `separation`."""
    folder = Path(out_dir)
    missions = list(result.missions)
    suffixes = ["" if d == 1 else f"-{d}" for d in range(1, len(missions) + 1)]
    paths = [folder / f"validation{s}.json" for s in suffixes]
    for path in paths:
        check_output_file(path)
    if len(missions) == 1:
        one = validate_mission(
            missions[0], terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
            plots_dir=folder, plot_name="flight.png",
        )  # fmt: skip
        checks = [one]
    else:
        from gcs.validate import fleet as fleet_module

        apart = dict(getattr(result, "report", {}) or {}).get("separation") or {}
        given = apart.get("start_delays_s") or {}
        delays = [float(given.get(str(d), 0.0)) for d in range(1, len(missions) + 1)]
        fleet = fleet_module.validate_fleet(
            missions, terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
            start_delays_s=delays,
            separation_m=float(apart.get("required_m", fleet_module.DEFAULT_SEPARATION_M)),
            plots_dir=folder, plot_names=[f"flight{s}.png" for s in suffixes],
        )  # fmt: skip
        checks = list(fleet.results)
    done: list[DemoValidation] = []
    for drone, (check, report_path) in enumerate(zip(checks, paths, strict=True), start=1):
        path = write_report(check.report, report_path)
        done.append(DemoValidation(drone=drone, result=check, report_path=path))
    return done
