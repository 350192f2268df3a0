"""Plan from files: the work behind `gcs plan`, `gcs demo` and the TUI.

Reads the DEM, targets and obstacles, plans the route, builds one Mission per drone and writes
the mission file(s) and the JSON report, every file atomically.
"""

from __future__ import annotations

import dataclasses
import glob
import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from gcs.mission.build import MissionLeg, build_coverage_mission, build_mission
from gcs.mission.files import mission_text
from gcs.mission.items import Mission
from planner.atomic import atomic_paths, check_distinct, check_output
from planner.errors import CapacityError, PlanningError, TargetError, TerrainError
from planner.geo import GeoOrigin, geodetic_to_enu
from planner.obstacles import Obstacles, read_obstacles
from planner.progress import Progress, silent
from planner.route import Route, RouteOptions, RouteSortie, plan_route
from planner.targets import Targets, TargetSet, locate_targets, read_targets
from planner.terrain import Terrain, load_dem, sample_dem

_HOME_OFFSET_M = 5.0
_NO_PUMP_L_S = 0.2  # airframes without a pump (the Q4T camera quad): hover times only
_AREA_MARGIN_M = 60.0


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanRequest:
    """Everything `gcs plan` takes (see its --help for meanings and units)."""

    dem: Path
    targets: Path | None = None
    obstacles: Path | None = None
    field: Path | None = None
    prescription: Path | None = None
    threshold: float = 0.0
    plants: Path | None = None
    spacing_m: float = 3.0
    angle_deg: float | None = None
    margin_m: float = 1.0
    home: tuple[float, float] | None = None
    pads: tuple[tuple[float, float], ...] = ()  # drones 2..K's launch points (lat, lon)
    max_items: int | None = None  # the autopilot's mission storage (home included); None: any
    clearance_m: float = 1.0
    voxel_m: float = 0.5
    speed_m_s: float = 5.0
    spray_height_m: float = 4.0
    solver: str = "auto"
    tank_l: float | None = None
    dose_l: float = 0.25
    drones: int = 1
    objective: str = "makespan"
    max_sortie_s: float | None = None
    refill: tuple[tuple[float, float], ...] = ()
    refill_mode: str = "land"
    alt_frame: str = "relative"
    spray_action: str = "sprayer"
    firmware: str = "ardupilot"
    airframe: str = "sprayer"
    battery_wh: float | None = None
    seed: int = 0
    separation_m: float = 5.0
    fence: bool = True  # geofence and rally points in every mission (gcs.mission.fence)


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanInputs:
    terrain: Terrain
    targets: Targets | None
    obstacles: Obstacles
    field_enu: np.ndarray | None = None


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanResult:
    inputs: PlanInputs
    route: Route
    missions: tuple[Mission, ...]
    energy_wh: tuple[float, ...] = ()
    flight_time_s: tuple[float, ...] = ()
    airframe: str = ""
    usable_wh: float = 0.0
    mission_paths: tuple[Path, ...] = ()
    parts: tuple[int, ...] = ()  # files per drone when a mission is split (storage_split)
    max_items: int | None = None  # the storage the split was asked to fit
    report_path: Path | None = None
    plot_path: Path | None = None
    removed_paths: tuple[Path, ...] = ()
    report: dict[str, Any] = field(default_factory=dict)


def default_home(target_set: TargetSet) -> tuple[float, float]:
    """A launch point a few metres south of the southernmost target, at the targets' centre
    longitude (the operator gives --home for anything else)."""
    lat_c, lon_c = target_set.centre()
    south = float(target_set.lat_deg.min())
    return south - _HOME_OFFSET_M / 111_132.0, lon_c


def _field_lat_lon(path: Path) -> TargetSet:
    """The field boundary's vertices as a TargetSet (only for choosing home and the area)."""
    from planner.coverage_plan import read_field_lon_lat

    lonlat = read_field_lon_lat(path)
    n = len(lonlat)
    return TargetSet(
        ids=tuple(f"v{k}" for k in range(n)),
        lat_deg=lonlat[:, 1].copy(),
        lon_deg=lonlat[:, 0].copy(),
        dose_l=np.full(n, np.nan),
        source=str(path),
    )


def load_inputs(request: PlanRequest) -> PlanInputs:
    """Read the input files into the ENU frame at home."""
    given = [p for p in (request.targets, request.field, request.prescription) if p is not None]
    if len(given) != 1:
        raise PlanningError(
            "give one of --targets (plants to spray), --prescription (a dose map) or --field "
            "(a polygon to cover lane by lane)"
        )
    if request.plants is not None and request.prescription is None:
        raise PlanningError("--plants goes with --prescription (the plants the map doses)")
    if request.prescription is not None:
        from planner.prescription import targets_from_prescription

        plants = read_targets(request.plants) if request.plants is not None else None
        target_set = targets_from_prescription(
            request.prescription, threshold=request.threshold, plants=plants
        )
    elif request.targets is not None:
        target_set = read_targets(request.targets)
    else:
        assert request.field is not None
        target_set = _field_lat_lon(request.field)
    if request.field is None:
        ground = sample_dem(request.dem, target_set.lat_deg, target_set.lon_deg)
        outside = [target_set.ids[i] for i in np.nonzero(~np.isfinite(ground))[0]]
        if outside:
            shown = ", ".join(outside[:5]) + (
                f" and {len(outside) - 5} more" if len(outside) > 5 else ""
            )
            raise TargetError(
                f"{target_set.source}: targets outside the DEM {request.dem} "
                f"(or in a nodata hole): {shown}"
            )
    home = request.home or default_home(target_set)
    home_ground = float(sample_dem(request.dem, home[0], home[1]))
    if not np.isfinite(home_ground):
        which = "home" if request.home else "the default home (5 m south of the targets)"
        raise TerrainError(
            f"{request.dem}: no elevation at {which} {home[0]:.6f}, "
            f"{home[1]:.6f}: give --home LAT,LON inside the DEM"
        )
    origin = GeoOrigin(lat_deg=home[0], lon_deg=home[1], alt_m=home_ground)
    enu = geodetic_to_enu(origin, target_set.lat_deg, target_set.lon_deg)
    refill_enu = [geodetic_to_enu(origin, lat, lon)[:2] for lat, lon in request.refill]
    pts = np.vstack([enu[:, :2], np.zeros((1, 2)), *[r[None] for r in refill_enu]])
    lo = pts.min(axis=0) - _AREA_MARGIN_M
    hi = pts.max(axis=0) + _AREA_MARGIN_M
    terrain = load_dem(request.dem, home_lat_lon=home, area_enu=(lo[0], lo[1], hi[0], hi[1]))
    obstacles = (
        read_obstacles(request.obstacles, terrain.origin)
        if request.obstacles is not None
        else Obstacles()
    )
    if request.field is not None:
        from planner.coverage_plan import read_field

        return PlanInputs(
            terrain=terrain,
            targets=None,
            obstacles=obstacles,
            field_enu=read_field(request.field, terrain.origin),
        )
    targets = locate_targets(target_set, terrain, default_dose_l=request.dose_l)
    return PlanInputs(terrain=terrain, targets=targets, obstacles=obstacles)


def route_options(
    request: PlanRequest, terrain: Terrain, *, pump_l_s: float = 0.2, tank_l: float | None = None
) -> RouteOptions:
    refill_enu = [geodetic_to_enu(terrain.origin, lat, lon) for lat, lon in request.refill]
    refill_xy = tuple((float(p[0]), float(p[1])) for p in refill_enu)
    pads_enu = [geodetic_to_enu(terrain.origin, lat, lon) for lat, lon in request.pads]
    pads_xy = tuple((float(p[0]), float(p[1])) for p in pads_enu)
    return RouteOptions(
        spray_height_m=request.spray_height_m,
        clearance_m=request.clearance_m,
        voxel_m=request.voxel_m,
        speed_m_s=request.speed_m_s,
        solver=request.solver,
        tank_l=request.tank_l if request.tank_l is not None else tank_l,
        pump_l_s=pump_l_s,
        drones=request.drones,
        objective=request.objective,
        max_sortie_s=request.max_sortie_s,
        refill_enu=refill_xy,
        seed=request.seed,
        separation_m=request.separation_m,
        pads_enu=pads_xy,
    )


def _inner(path: np.ndarray) -> np.ndarray:
    return path[1:-1] if len(path) > 2 else np.zeros((0, 3))


def mission_for_drone(
    route: Route,
    sorties: tuple[RouteSortie, ...],
    request: PlanRequest,
    terrain: Terrain,
    obstacles: Obstacles | None = None,
) -> Mission:
    """The mission of one drone: its sorties in order, refills between them, RTL at the end;
    with `request.fence` its geofence and rally points (building exclusions from `obstacles`)."""
    legs: list[MissionLeg] = []
    for k, sortie in enumerate(sorties):
        last_trip = k == len(sorties) - 1
        for j, target in enumerate(sortie.target_index):
            into = sortie.legs[j].path_enu
            refill_after = j == len(sortie.target_index) - 1 and not last_trip
            back = sortie.legs[-1].path_enu if refill_after else np.zeros((0, 3))
            legs.append(
                MissionLeg(
                    path_enu=_inner(into),
                    target_enu=route.spray_points_enu[target],
                    target_id=route.target_ids[target],
                    hover_s=float(route.hover_s[target]),
                    litres=float(route.dose_l[target]),
                    refill_after=refill_after,
                    refill_path_enu=_inner(back),
                )
            )
    refill_enu = route.depots_enu[sorties[0].end_depot] if sorties else None
    launch = route.launch_of(sorties[0].drone) if sorties else route.home_enu
    mission = build_mission(
        origin=route.origin,
        home_ground_amsl_m=terrain.origin.alt_m,
        legs=legs,
        takeoff_alt_m=route.takeoff_alt_m,
        speed_m_s=route.speed_m_s,
        spray_action=request.spray_action,  # type: ignore[arg-type]
        alt_frame=request.alt_frame,  # type: ignore[arg-type]
        terrain_height_at=terrain.height_at,
        firmware=request.firmware,
        home_enu=launch,
        refill=request.refill_mode,  # type: ignore[arg-type]
        refill_enu=refill_enu,
        return_path_enu=_inner(sorties[-1].legs[-1].path_enu) if sorties else None,
    )
    return _fenced(mission, route, request, terrain, obstacles, launch_enu=launch)


def _fenced(
    mission: Mission,
    route: Route,
    request: PlanRequest,
    terrain: Terrain,
    obstacles: Obstacles | None,
    field_enu: np.ndarray | None = None,
    *,
    launch_enu: np.ndarray | None = None,
) -> Mission:
    """`mission` with its geofence and rally points (gcs.mission.fence) unless --no-fence;
    launch_enu: the drone's own pad (default home)."""
    if not request.fence:
        return mission
    from gcs.mission.fence import with_geofence
    from planner.fence import FenceError

    try:
        fenced, _ = with_geofence(
            mission, origin=route.origin,
            home_enu=route.home_enu if launch_enu is None else launch_enu,
            depots_enu=route.depots_enu,
            rally_alt_m=route.takeoff_alt_m, obstacles=obstacles, clearance_m=route.clearance_m,
            field_enu=field_enu, terrain_height_at=terrain.height_at,
        )  # fmt: skip
    except FenceError as exc:
        raise PlanningError(f"{exc}; plan with --no-fence to fly without a geofence") from None
    return fenced


def mission_paths(output: Path, drones: int) -> tuple[Path, ...]:
    if drones == 1:
        return (output,)
    return tuple(
        output.with_name(f"{output.stem}-{k}{output.suffix}") for k in range(1, drones + 1)
    )


def plan_report(
    route: Route,
    missions: tuple[Mission, ...],
    inputs: PlanInputs,
    paths: tuple[Path, ...],
    energy_wh: tuple[float, ...] = (),
    battery: dict[str, Any] | None = None,
    flight_time_s: tuple[float, ...] = (),
    *,
    separation_m: float = 5.0,
) -> dict[str, Any]:
    def r(value: float, nd: int = 3) -> float:
        return round(float(value), nd)

    apart = separation_report(route, separation_m) if route.drones > 1 else None

    return {
        "targets": len(route.target_ids),
        "sorties": [
            {
                "drone": s.drone,
                "trip": s.trip,
                "targets": list(s.target_ids),
                "litres": r(s.litres),
                "length_m": r(s.length_m, 2),
                "flight_time_s": r(flight_time_s[k] if flight_time_s else s.flight_time_s, 1),
                **({"energy_wh": r(energy_wh[k], 1)} if energy_wh else {}),
            }
            for k, s in enumerate(route.sorties)
        ],
        "tour_length_m": r(route.tour_length_m, 2),
        "path_length_m": r(route.path_length_m, 2),
        "tsp_time_s": r(route.tsp_time_s, 4),
        "path_time_s": r(route.path_time_s, 4),
        "planning_time_s": r(route.planning_time_s, 4),
        "items": sum(len(m.items) for m in missions),
        "detoured_legs": route.detoured_legs,
        "solver": route.solver,
        "drones": route.drones,
        "litres": r(float(route.dose_l.sum())),
        "clearance_m": route.clearance_m,
        "home": {
            "lat_deg": inputs.terrain.origin.lat_deg,
            "lon_deg": inputs.terrain.origin.lon_deg,
            "ground_amsl_m": r(inputs.terrain.origin.alt_m, 2),
        },
        "missions": [str(p) for p in paths],
        **({"launch": _launch_report(route)} if route.launch_enu is not None else {}),
        **({"separation": apart} if apart is not None else {}),
        **({"battery": battery} if battery else {}),
    }


def _with_start_delays(
    missions: tuple[Mission, ...], route: Route, separation_m: float
) -> tuple[Mission, ...]:
    """Each drone's mission with the staggered start that keeps the separation (written into
    its .plan, so that `gcs validate` and `gcs fly` of the files start them so)."""
    apart = separation_report(route, separation_m) if route.drones > 1 else None
    if apart is None or apart.get("keep_apart_by") != "staggered starts":
        return missions
    delays = apart["start_delays_s"]
    return tuple(
        dataclasses.replace(m, start_delay_s=float(delays.get(str(k), 0.0)))
        for k, m in enumerate(missions, start=1)
    )


def separation_report(route: Route, separation_m: float) -> dict[str, Any] | None:
    """How close the drones come in the air if started together (planner.separation), and
    the start delays that keep them separation_m apart (or that none up to 10 min do)."""
    from planner.separation import closest_approach, stagger

    together = closest_approach(route)
    if together is None:
        return None
    out: dict[str, Any] = {
        "required_m": separation_m,
        "min_separation_m": round(together.distance_m, 2),
        "at_s": round(together.t_s, 1),
        "drones": list(together.drones),
    }
    if together.distance_m >= separation_m:
        out["keep_apart_by"] = "separate areas: start together"
        out["start_delays_s"] = {str(d): 0.0 for d in sorted({s.drone for s in route.sorties})}
        return out
    delays = stagger(route, separation_m)
    if delays is None:
        out["keep_apart_by"] = "none found: plan the drones in separate fields"
        return out
    staggered = closest_approach(route, delays)
    out["keep_apart_by"] = "staggered starts"
    out["start_delays_s"] = {"1": 0.0, **{str(d): t for d, t in delays.items()}}
    if staggered is not None:
        out["staggered_min_separation_m"] = round(staggered.distance_m, 2)
    return out


def _launch_report(route: Route) -> list[dict[str, float | int]]:
    """Each drone's launch pad (WGS84 and metres from home) for the plan report."""
    from planner.geo import enu_to_geodetic

    assert route.launch_enu is not None
    out: list[dict[str, float | int]] = []
    for k, pad in enumerate(route.launch_enu, start=1):
        lat, lon, _ = enu_to_geodetic(route.origin, np.asarray(pad, dtype=np.float64))
        out.append({"drone": k, "lat_deg": round(float(lat), 8), "lon_deg": round(float(lon), 8),
                    "from_home_m": round(float(np.hypot(pad[0], pad[1])), 2)})  # fmt: skip
    return out


def coverage_mission(
    route: Route,
    request: PlanRequest,
    terrain: Terrain,
    obstacles: Obstacles | None = None,
    field_enu: np.ndarray | None = None,
) -> Mission:
    """The mission of a coverage route: its legs in order, spraying along the lanes; with
    `request.fence` its geofence (around the lanes and `field_enu`) and rally points."""
    sortie = route.sorties[0]
    mission = build_coverage_mission(
        origin=route.origin,
        home_ground_amsl_m=terrain.origin.alt_m,
        passes=[(leg.path_enu, leg.spray) for leg in sortie.legs],
        takeoff_alt_m=route.takeoff_alt_m,
        speed_m_s=route.speed_m_s,
        spray_action=request.spray_action,  # type: ignore[arg-type]
        alt_frame=request.alt_frame,  # type: ignore[arg-type]
        terrain_height_at=terrain.height_at,
        firmware=request.firmware,
        home_enu=route.home_enu,
    )
    return _fenced(mission, route, request, terrain, obstacles, field_enu)


def _check_tank(targets: Targets, tank_l: float | None) -> None:
    """A plant whose dose exceeds the tank can never be sprayed: say so before the battery is
    fitted (whose messages would blame the battery)."""
    if tank_l is None or len(targets) == 0:
        return
    over = [i for i in np.argsort(-targets.dose_l) if targets.dose_l[i] > tank_l + 1e-9]
    if over:
        first = int(over[0])
        names = ", ".join(targets.ids[int(i)] for i in over[:5])
        more = f" and {len(over) - 5} more" if len(over) > 5 else ""
        raise CapacityError(
            f"the {tank_l:g} L tank holds less than one dose: {names}{more} need up to "
            f"{targets.dose_l[first]:g} L each; use a bigger --tank or smaller doses"
        )


def plan(
    request: PlanRequest,
    *,
    on_compute: Callable[[], None] | None = None,
    progress: Progress | None = None,
) -> PlanResult:
    """Plan without writing anything; every sortie is checked against the airframe's battery
    with the simulator's energy model (gcs.mission.energy_budget). `on_compute` is called once the
    inputs are read and checked, just before the (compiled) planning starts. `progress`
    (planner.progress) hears "inputs" and then planner.route.plan_route's stages."""
    from gcs.mission.energy_budget import airframe_for, fit_battery

    airframe = airframe_for(request.airframe, request.battery_wh)
    (progress or silent)("inputs", 0, 1)
    inputs = load_inputs(request)
    (progress or silent)("inputs", 1, 1)
    tank = airframe.tank_capacity_l if airframe.tank_capacity_l > 0 else None
    options = route_options(
        request,
        inputs.terrain,
        pump_l_s=airframe.pump_l_s if airframe.pump_l_s > 0 else _NO_PUMP_L_S,
        tank_l=tank,
    )
    loaded = options.tank_l
    if inputs.field_enu is not None:
        from planner.coverage_plan import plan_coverage

        field = inputs.field_enu
        if on_compute is not None:
            on_compute()
        route, energy, times = fit_battery(
            lambda _limit: plan_coverage(
                inputs.terrain,
                field,
                inputs.obstacles,
                options,
                spacing_m=request.spacing_m,
                angle_deg=request.angle_deg,
                margin_m=request.margin_m,
            ),
            airframe,
            speed_m_s=request.speed_m_s,
            tank_l=loaded,
            replan=False,
        )
        mission = coverage_mission(route, request, inputs.terrain, inputs.obstacles, field)
        return PlanResult(
            inputs=inputs,
            route=route,
            missions=(mission,),
            energy_wh=energy,
            flight_time_s=times,
            airframe=airframe.name,
            usable_wh=airframe.usable_energy_wh,
        )
    targets = inputs.targets
    assert targets is not None
    _check_tank(targets, loaded)
    if on_compute is not None:
        on_compute()
    route, energy, times = fit_battery(
        lambda limit: plan_route(
            inputs.terrain,
            targets,
            inputs.obstacles,
            dataclasses.replace(options, max_sortie_s=limit),
            progress=progress,
        ),
        airframe,
        speed_m_s=request.speed_m_s,
        tank_l=loaded,
        max_sortie_s=request.max_sortie_s,
    )
    missions = tuple(
        mission_for_drone(route, route.sorties_of(k), request, inputs.terrain, inputs.obstacles)
        for k in range(1, route.drones + 1)
    )
    missions = _with_start_delays(missions, route, request.separation_m)
    return PlanResult(
        inputs=inputs,
        route=route,
        missions=missions,
        energy_wh=energy,
        flight_time_s=times,
        airframe=airframe.name,
        usable_wh=airframe.usable_energy_wh,
    )


def battery_summary(result: PlanResult) -> dict[str, Any]:
    """The report's `battery` entry: airframe, usable energy and the most any sortie needs."""
    if not result.energy_wh:
        return {}
    return {
        "airframe": result.airframe,
        "usable_wh": round(result.usable_wh, 1),
        "max_sortie_wh": round(max(result.energy_wh), 1),
    }


def stale_missions(
    output: Path, drones: int, keep: Sequence[Path] | None = None
) -> tuple[Path, ...]:
    """Numbered siblings of `output` (`mission-K.plan`, `mission-partJ.plan`,
    `mission-K-partJ.plan`) that this plan does not write (`keep`, default the files of
    `drones` unsplit missions): left from an earlier plan with more drones or parts, they would
    be flown by mistake."""
    kept = set(keep if keep is not None else mission_paths(output, drones))
    stem, suffix = re.escape(output.stem), re.escape(output.suffix)
    pattern = re.compile(rf"{stem}-(?:([0-9]+)|([0-9]+-)?part([0-9]+)){suffix}")
    folder = output.parent if str(output.parent) else Path(".")
    found: list[Path] = []
    for path in folder.glob(f"{glob.escape(output.stem)}-*{glob.escape(output.suffix)}"):
        if pattern.fullmatch(path.name) and path not in kept and path.is_file() and (
            not path.is_symlink()
        ):
            found.append(path)
    return tuple(sorted(found, key=lambda p: [int(n) for n in re.findall(r"[0-9]+", p.name)]))


def part_paths(path: Path, parts: int) -> tuple[Path, ...]:
    """The files of one drone's mission split into `parts` (`mission-part1.plan` ...)."""
    if parts == 1:
        return (path,)
    return tuple(path.with_name(f"{path.stem}-part{j}{path.suffix}") for j in range(1, parts + 1))


def split_for_storage(
    result: PlanResult, request: PlanRequest
) -> tuple[tuple[Mission, ...], ...]:
    """Each drone's mission split at its refill landings into parts that fit
    `request.max_items` and fly on one battery each (storage_split: the battery is changed
    only between parts, the vehicle disarmed)."""
    from gcs.mission.storage_split import split_mission

    terrain = result.inputs.terrain

    def ground_amsl_at(lat: float, lon: float) -> float:
        xy = geodetic_to_enu(terrain.origin, lat, lon)[:2]
        return float(terrain.amsl_m(terrain.height_at(xy)))

    sorties = result.route.sorties
    battery = result.usable_wh if result.usable_wh > 0 and result.energy_wh else None
    out = []
    for k, mission in enumerate(result.missions, start=1):
        energy = [e for e, s in zip(result.energy_wh, sorties, strict=False) if s.drone == k]
        parts = split_mission(
            mission, request.max_items, ground_amsl_at=ground_amsl_at, sortie_wh=energy,
            battery_wh=battery,
        )  # fmt: skip
        out.append(parts)
    return tuple(out)


def request_inputs(request: PlanRequest) -> list[tuple[str, Path | None]]:
    """The files a plan reads, named as the operator gave them (for check_distinct); a
    vector input counts with its layer suffix removed and a shapefile's side files."""
    from planner.vector_io import input_files

    named = [
        ("DEM (--dem)", request.dem),
        ("targets file (--targets)", request.targets),
        ("field file (--field)", request.field),
        ("prescription map (--prescription)", request.prescription),
        ("plants file (--plants)", request.plants),
        ("obstacles file (--obstacles)", request.obstacles),
    ]
    return [(what, f) for what, path in named for f in (input_files(path) if path else [None])]


def write_missions_into(
    tmps: list[Path], missions: tuple[Mission, ...], paths: tuple[Path, ...]
) -> None:
    """Each mission into its temporary file, in the format its final path asks for."""
    for mission, path, tmp in zip(missions, paths, tmps, strict=False):
        text, newline = mission_text(mission, path)
        with tmp.open("w", encoding="utf-8", newline=newline) as fh:
            fh.write(text)


def save_missions(
    missions: tuple[Mission, ...],
    output: Path,
    request: PlanRequest,
    *,
    result: PlanResult | None = None,
) -> tuple[tuple[Path, ...], tuple[Path, ...]]:
    """Write the missions (mission-K.plan for several drones; with the plan's `result`, split
    into parts as `gcs plan` writes them) all or nothing, never over an input, removing
    numbered missions of an earlier plan with more drones or parts; returns (written,
    removed)."""
    if output.suffix.lower() not in (".plan", ".waypoints", ".txt"):
        raise PlanningError(f"{output}: mission file must end in .plan, .waypoints or .txt")
    files, paths = missions, mission_paths(output, len(missions))
    if result is not None:
        files, paths, _ = mission_files(result, request, output)
    check_distinct(request_inputs(request),
                   [(f"mission {k}", p) for k, p in enumerate(paths, start=1)])  # fmt: skip
    stale = stale_missions(output, len(missions), keep=paths)
    with atomic_paths(list(paths), remove=stale) as tmps:
        write_missions_into(tmps, files, paths)
    return paths, stale


def mission_files(
    result: PlanResult, request: PlanRequest, output: Path
) -> tuple[tuple[Mission, ...], tuple[Path, ...], tuple[int, ...]]:
    """The mission files of a plan: each drone's parts (split_for_storage) and their paths,
    and the number of parts per drone."""
    split = split_for_storage(result, request)
    files = tuple(m for parts in split for m in parts)
    paths = tuple(
        p
        for path, parts in zip(mission_paths(output, len(result.missions)), split, strict=True)
        for p in part_paths(path, len(parts))
    )
    return files, paths, tuple(len(parts) for parts in split)


def plan_files(
    request: PlanRequest,
    *,
    output: Path,
    report: Path | None = None,
    plot: Path | None = None,
    on_compute: Callable[[], None] | None = None,
    progress: Progress | None = None,
) -> PlanResult:
    """Plan and write the mission file(s) (mission-K.plan per drone when K > 1), the report and
    the route figure, all or nothing: numbered missions of an earlier plan with more drones are
    removed in the same step (`PlanResult.removed_paths`)."""
    if output.suffix.lower() not in (".plan", ".waypoints", ".txt"):
        raise PlanningError(f"{output}: mission file must end in .plan, .waypoints or .txt")
    inputs = request_inputs(request)
    outputs: list[tuple[str, Path | None]] = [
        (f"mission {k}", path)
        for k, path in enumerate(mission_paths(output, max(1, request.drones)), start=1)
    ]
    outputs += [("report (--report)", report), ("figure (--plot)", plot)]
    check_distinct(inputs, outputs)
    for _, path in outputs:
        if path is not None:
            check_output(path)
    result = plan(request, on_compute=on_compute, progress=progress)
    files, paths, counts = mission_files(result, request, output)
    check_distinct(inputs, [(f"mission file {k}", p) for k, p in enumerate(paths, start=1)])
    stale = stale_missions(output, len(result.missions), keep=paths)
    data = plan_report(
        result.route,
        result.missions,
        result.inputs,
        paths,
        result.energy_wh,
        battery_summary(result),
        result.flight_time_s,
        separation_m=request.separation_m,
    )
    finals = [*paths, *(p for p in (report, plot) if p is not None)]
    with atomic_paths(finals, remove=stale) as tmps:
        write_missions_into(tmps, files, paths)
        rest = iter(tmps[len(paths) :])
        if report is not None:
            next(rest).write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
        if plot is not None:
            from gcs.mission.route_plot import plot_route

            inputs_ = result.inputs
            plot_route(result.route, inputs_.terrain, inputs_.obstacles, next(rest),
                       field_enu=inputs_.field_enu)  # fmt: skip
    return dataclasses.replace(
        result,
        mission_paths=paths,
        parts=counts,
        max_items=request.max_items,
        report_path=report,
        plot_path=plot,
        removed_paths=stale,
        report=data,
    )


def _count(n: int, plural: str) -> str:
    return f"{n} {plural if n != 1 else plural.removesuffix('s')}"


def print_summary(result: PlanResult, out: TextIO) -> None:
    rep = result.report
    route = result.route
    out.write(
        f"planned {rep['targets']} {route.kind}, {rep['litres']:.2f} L, with {rep['drones']} "
        f"drone(s) in {len(route.sorties)} sortie(s), solver {rep['solver']}\n"
        f"  tour {rep['tour_length_m']:.1f} m straight, {rep['path_length_m']:.1f} m flown "
        f"({rep['detoured_legs']} leg{'' if rep['detoured_legs'] == 1 else 's'} detoured over or "
        "around terrain/obstacles)\n"
        f"  planning {rep['planning_time_s']:.2f} s (route {rep['tsp_time_s']:.2f} s, "
        f"paths {rep['path_time_s']:.2f} s), {rep['items']} mission items\n"
    )
    for s in rep["sorties"]:
        minutes = s["flight_time_s"] / 60.0
        energy = f", {s['energy_wh']:.0f} Wh" if "energy_wh" in s else ""
        out.write(
            f"  drone {s['drone']} trip {s['trip']}: {_count(len(s['targets']), route.kind)}, "
            f"{s['litres']:.2f} L, {s['length_m']:.0f} m, ~{minutes:.1f} min{energy}\n"
        )
    apart = rep.get("separation")
    if apart is not None:
        closest = (
            f"  drones {apart['drones'][0]} and {apart['drones'][1]} come within "
            f"{apart['min_separation_m']:.1f} m at {apart['at_s']:.0f} s if started together"
        )
        if apart["keep_apart_by"] == "staggered starts":
            later = ", ".join(
                f"drone {d} {t:.0f} s" for d, t in apart["start_delays_s"].items() if t > 0
            )
            closest += f"; to keep {apart['required_m']:g} m, start {later} after drone 1"
        elif apart["keep_apart_by"].startswith("none"):
            closest += f"; WARNING: no start delay keeps them {apart['required_m']:g} m apart"
        out.write(closest + "\n")
    _storage_lines(result, out)
    for path in result.mission_paths:
        out.write(f"  wrote {path}\n")
    if result.report_path is not None:
        out.write(f"  wrote {result.report_path}\n")
    if result.plot_path is not None:
        out.write(f"  wrote {result.plot_path}\n")
    for path in result.removed_paths:
        out.write(f"  removed {path} (left from an earlier plan with more drones or parts)\n")


def _storage_lines(result: PlanResult, out: TextIO) -> None:
    """Say when a mission was split for the autopilot's storage, or may not fit it."""
    from gcs.mission.storage_split import ARDUCOPTER_STORAGE_ITEMS, stored_items

    common = ARDUCOPTER_STORAGE_ITEMS["16 KB"]
    for k, mission in enumerate(result.missions, start=1):
        who = f"drone {k}'s mission" if len(result.missions) > 1 else "the mission"
        n = stored_items(mission)
        parts = result.parts[k - 1] if result.parts else 1
        if parts > 1:
            why = "the vehicle's storage and one battery" if result.max_items else "one battery"
            out.write(
                f"  {who}: {n} items, split at refill landings into {parts} parts, each for "
                f"{why} (fly them in order: gcs fly --parts; change the battery between "
                "parts, as a refill landing keeps the motors armed)\n"
            )
        elif mission.firmware == "ardupilot" and n > common:
            big = ARDUCOPTER_STORAGE_ITEMS["32 KB"]
            out.write(
                f"  note: {who} has {n} items; an ArduCopter stores {common} on a 16 KB "
                f"board, {big} on a 32 KB one: --max-items N splits it into parts\n"
            )

