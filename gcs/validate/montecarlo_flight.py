"""One Monte-Carlo run on the fast path: the mission flown by the in-process compiled model.

`fly_run(problem, params)` turns the mission's items into the waypoints sim.loop flies (as the
SITL's ArduCopter-like AUTO executor would fly them: NAV_TAKEOFF climbs at home, waypoints
with no hold time are fast waypoints (GuidanceConfig.fast_waypoints), a hold is a stop of
param1 seconds within WPNAV_RADIUS, DO_CHANGE_SPEED sets the speed, the sprayer drains the
tank while it is on (what it pumps on the way to a hold is sprayed at that hold's rate: the
same litres, a few seconds later), a NAV_LAND followed by a takeoff is a refill stop that
splits the flight into sorties, RTL climbs to RTL_ALT (or the rally point's altitude, under
the fence ceiling), flies to home or the nearest valid rally point (AP_Rally) and lands),
flies them with
the run's airframe, wind and navigation error (sim.scenario.RunParams), turns the log into the
same `FlightLog` the SITL's telemetry gives, and judges it with gcs.validate.judge, adding the
battery reserve and the geofence as validate_mission does. The judge measures against the
plan's polyline, but takes the refill touch-downs where the navigation error truly sent the
vehicle (a landing 3 m off the depot is a landing, not a loss of terrain clearance).

A fence breach ends the mission (ArduCopter's FENCE_ACTION 1, which `gcs upload --set-params`
sets, switches to RTL): the run counts as not completed (exit status "fence_rtl"), and breaks
the fence limit. Differences from the SITL that remain (reported on the sample flown both
ways): after a breach the fast path flies on instead of returning (the run fails either way,
its energy and clearances after the breach are not the SITL's); liquid pumped on a way
that ends without a hold is not drained; the Dryden gusts restart at each sortie's takeoff
(the SITL's run on from boot); each hold is HOLD_START_LAG_S shorter to make up for the later
start of a hold by sim.guidance's selector (see `_fast_hold_s`); the navigation error is an
offset of each waypoint at its planned time, not an estimator (the SITL sample flies the same
offsets, see gcs.validate.montecarlo_sitl).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from gcs.mission.items import Mission, is_spray_on
from gcs.validate.judge import FlightLog, ValidationLimits, judge, planned_enu
from planner.geo import geodetic_to_enu
from planner.terrain import Terrain
from sim.guidance import GuidanceConfig, Waypoint
from sim.scenario import RunParams

__all__ = ["FastProblem", "FlownRun", "Leg", "fly_run", "mission_sorties", "nav_shifted_mission"]

FloatArray = npt.NDArray[np.float64]

#: ArduCopter defaults the SITL uses (sim.sitl.autopilot.AutopilotConfig)
WPNAV_RADIUS_M = 1.0
RTL_ALT_M = 15.0
FENCE_MARGIN_M = 2.0
RALLY_LIMIT_KM = 0.3
#: how much later sim.guidance's selector starts a hold than the SITL's AUTO (s): measured on
#: the demo mission's stops, 1.0-1.1 s (its reference creeps the last centimetres at 0.2 m/s)
HOLD_START_LAG_S = 1.0
SPRAY_RATE_L_S = 0.05
REFILL_WAIT_S = 20.0
_LOG_EVERY = 100  # one row every 0.1 s at dt 1 ms (the SITL's telemetry is 4 Hz)
_SPRAY_CMDS = (216, 183, 181)  # DO_SPRAYER, DO_SET_SERVO, DO_SET_RELAY


@dataclass(frozen=True, slots=True, kw_only=True)
class FastProblem:
    """What every run shares: the mission, the terrain anchored at its home, the obstacle
    voxels (or None), the limits. Sent once to each Dask worker."""

    mission: Mission
    terrain: Terrain
    solid: Any = None  # planner VoxelGrid of the obstacles
    obstacles: Any = None  # planner Obstacles (the SITL sample voxelises them itself)
    limits: ValidationLimits = field(default_factory=ValidationLimits)
    max_time_factor: float = 3.0


@dataclass(frozen=True, slots=True, kw_only=True)
class Leg:
    """A point the vehicle flies to: ENU, speed, hold, spray, the mission seqs it stands for."""

    pos_enu: tuple[float, float, float]
    speed_m_s: float
    hold_s: float = 0.0
    spray_l: float = 0.0
    seqs: tuple[int, ...] = ()  # wire seqs (home 0) of the mission items reached here
    seq_holds_s: tuple[float, ...] = ()  # each seq's own hold (merged legs), default hold_s

    def reached_offsets_s(self) -> tuple[float, ...]:
        """When each seq counts as reached, before the leg is left (s): an item is reached
        once its own hold is over, so the earlier items of a merged stop come earlier."""
        holds = self.seq_holds_s or (self.hold_s,) * len(self.seqs)
        return tuple(float(sum(holds[i + 1 :])) for i in range(len(self.seqs)))


@dataclass(frozen=True, slots=True, kw_only=True)
class FlownRun:
    """A judged fast-path flight: the report (validate_mission's keys), problems, the log."""

    report: dict[str, Any]
    problems: tuple[str, ...]
    flight: FlightLog
    limits_passed: dict[str, bool]
    #: the navigation error (ENU, m) each mission seq's waypoint was flown with: the vehicle
    #: flew to the planned point less this (empty without a navigation error)
    nav_error_by_seq: dict[int, tuple[float, float, float]] = field(default_factory=dict)


def _item_up(item: Any, terrain: Terrain, x: float, y: float, home_up: float) -> float:
    if item.frame in (0, 5):
        return float(item.alt_m - terrain.origin.alt_m)
    if item.frame in (10, 11):
        return float(terrain.height_at(np.array([x, y]))) + float(item.alt_m)
    return home_up + float(item.alt_m)


def mission_sorties(mission: Mission, terrain: Terrain) -> list[list[Leg]]:
    """The mission as sorties (each from the ground to the ground) of legs, ENU of `terrain`
    (anchored at the mission's home). Each sortie ends with a landing below its last leg."""
    home_up = float(terrain.height_at(np.array([0.0, 0.0])))
    speed = float(mission.cruise_speed_m_s)
    spraying = False
    transit_l = 0.0  # litres pumped in transit since the last hold that sprayed
    sorties: list[list[Leg]] = []
    legs: list[Leg] = []
    here = (0.0, 0.0, home_up)
    items = mission.items
    for k, item in enumerate(items):
        seq = k + 1
        cmd = item.command
        if cmd == 178 and math.isfinite(item.param2) and item.param2 > 0 and item.param1 in (0, 1):
            speed = float(item.param2)
        elif cmd in _SPRAY_CMDS:
            spraying = is_spray_on(item)
            if not spraying:
                transit_l = 0.0  # pumped on a way with no hold after it: not modelled
        elif cmd == 22:  # NAV_TAKEOFF: climb where the vehicle stands
            up = _item_up(item, terrain, here[0], here[1], home_up)
            here = (here[0], here[1], max(up, here[2] + 1.0))
            legs.append(Leg(pos_enu=here, speed_m_s=1.5, seqs=(seq,)))
        elif cmd in (16, 19) and item.has_position and not (item.lat_deg == item.lon_deg == 0.0):
            enu = geodetic_to_enu(terrain.origin, item.lat_deg, item.lon_deg, terrain.origin.alt_m)
            x, y = float(enu[0]), float(enu[1])
            target = (x, y, _item_up(item, terrain, x, y, home_up))
            if spraying:  # the pump runs on the way too (DO_SPRAYER before the approach)
                transit_l += SPRAY_RATE_L_S * math.dist(here, target) / max(speed, 0.1)
            here = target
            hold = max(float(item.param1), 0.0) if math.isfinite(item.param1) else 0.0
            spray = SPRAY_RATE_L_S * hold if spraying else 0.0
            if spray > 0.0:  # sprayed at the hold's rate: the tank holds the same liquid
                spray, transit_l = spray + transit_l, 0.0
            legs.append(Leg(pos_enu=here, speed_m_s=speed, hold_s=hold, spray_l=spray,
                            seqs=(seq,)))  # fmt: skip
        elif cmd == 21:  # NAV_LAND: fly over the point at the current height, land there
            if item.has_position and not (item.lat_deg == item.lon_deg == 0.0):
                enu = geodetic_to_enu(
                    terrain.origin, item.lat_deg, item.lon_deg, terrain.origin.alt_m
                )
                here = (float(enu[0]), float(enu[1]), here[2])
            legs.append(Leg(pos_enu=here, speed_m_s=speed, seqs=(seq,)))
            sorties.append(legs)
            legs = []
            ground = float(terrain.height_at(np.array(here[:2])))
            here = (here[0], here[1], ground)
        elif cmd == 20:  # RTL: up to RTL_ALT (or stay higher), home or a rally point, land
            (rx, ry), rally_rel = _rtl_target(mission, terrain, here)
            top = max(home_up + _rtl_rel_m(mission, rally_rel), here[2])
            legs.append(Leg(pos_enu=(here[0], here[1], top), speed_m_s=speed))
            here = (rx, ry, top)
            legs.append(Leg(pos_enu=here, speed_m_s=speed, seqs=(seq,)))
            sorties.append(legs)
            legs = []
            break
    if legs:
        sorties.append(legs)
    return [_merged(s) for s in sorties if s]


def _rtl_rel_m(mission: Mission, rally_rel_m: float = 0.0) -> float:
    """RTL_ALT or the rally point's altitude, whichever is higher, kept FENCE_MARGIN (2 m) under
    the fence ceiling when the mission has a fence (`gcs upload --set-params` sets
    FENCE_ALT_MAX; ModeRTL::compute_return_target)."""
    rel = max(RTL_ALT_M, rally_rel_m)
    if not mission.fence:
        return rel
    from gcs.mission.fence import ceiling_for

    ceiling = ceiling_for(mission)
    return rel if ceiling is None else max(min(rel, ceiling - FENCE_MARGIN_M), 0.0)


def _rtl_target(
    mission: Mission, terrain: Terrain, here: tuple[float, float, float]
) -> tuple[tuple[float, float], float]:
    """Where RTL returns to from `here` and the rally point's altitude above home (0 for home):
    the nearest valid rally point within RALLY_LIMIT_KM (0.3) unless home is nearer
    (RALLY_INCL_HOME 1), valid = inside the uploaded fence and under its ceiling
    (sim.sitl.fence.rtl_return, after AP_Rally::calc_best_rally_or_home_location)."""
    from gcs.mission.fence import ceiling_for
    from sim.sitl.fence import fence_areas, rally_destination

    if not mission.rally:
        return (0.0, 0.0), 0.0
    points = []
    for item in mission.rally:
        enu = geodetic_to_enu(terrain.origin, item.lat_deg, item.lon_deg, terrain.origin.alt_m)
        points.append((float(enu[0]), float(enu[1]), float(item.alt_m)))
    fence = mission.fence
    areas = fence_areas(fence, terrain.origin) if fence else None  # type: ignore[arg-type]
    ceiling = ceiling_for(mission) if mission.fence else None

    def valid(point: tuple[float, float, float]) -> bool:
        if areas is not None and not areas.empty and not areas.contains(point[:2]):
            return False
        return ceiling is None or point[2] <= ceiling

    rally = rally_destination(here[:2], (0.0, 0.0), points, limit_km=RALLY_LIMIT_KM,
                              include_home=True, valid=valid)  # fmt: skip
    if rally is None:
        return (0.0, 0.0), 0.0
    return (rally[0], rally[1]), rally[2]


def _merged(legs: list[Leg]) -> list[Leg]:
    """Consecutive legs at one place become one stop (holds and doses add up)."""
    out: list[Leg] = []
    for leg in legs:
        if out and np.linalg.norm(np.subtract(out[-1].pos_enu, leg.pos_enu)) < 1e-3:
            prev = out[-1]
            out[-1] = Leg(pos_enu=prev.pos_enu, speed_m_s=prev.speed_m_s,
                          hold_s=prev.hold_s + leg.hold_s, spray_l=prev.spray_l + leg.spray_l,
                          seqs=prev.seqs + leg.seqs,
                          seq_holds_s=_holds(prev) + _holds(leg))  # fmt: skip
        else:
            out.append(leg)
    return out


def _holds(leg: Leg) -> tuple[float, ...]:
    if leg.seq_holds_s:
        return leg.seq_holds_s
    return (leg.hold_s,) + (0.0,) * (len(leg.seqs) - 1) if leg.seqs else ()


def _planned_times(start: FloatArray, legs: list[Leg]) -> FloatArray:
    t, here, out = 0.0, start, []
    for leg in legs:
        p = np.asarray(leg.pos_enu)
        t += float(np.linalg.norm(p - here)) / leg.speed_m_s
        out.append(t)
        t += leg.hold_s
        here = p
    return np.asarray(out)


def fly_run(problem: FastProblem, params: RunParams) -> FlownRun:
    """Fly run `params` of `problem` on the fast path and judge it (see the module docstring)."""
    from sim.loop import run

    wall0 = time.perf_counter()
    terrain, mission = problem.terrain, problem.mission
    airframe = params.airframe_params()
    config = GuidanceConfig(fast_waypoints=True)
    sorties = mission_sorties(mission, terrain)
    start = np.array([0.0, 0.0, float(terrain.height_at(np.array([0.0, 0.0])))])
    t0, energy_wh, sim_s, distance_m = 0.0, 0.0, 0.0, 0.0
    rows_t, rows_pos, rows_agl, rows_euler = [], [], [], []
    reached: list[tuple[int, float]] = []
    nav_errors: dict[int, tuple[float, float, float]] = {}
    status = "complete"
    for s_index, legs in enumerate(sorties):
        times = _planned_times(start, legs) + t0
        error = params.nav_error_enu(times) if params.has_nav_error else np.zeros((len(legs), 3))
        if params.has_nav_error:
            for leg, e in zip(legs, error, strict=True):
                for seq in leg.seqs:
                    nav_errors[seq] = (float(e[0]), float(e[1]), float(e[2]))
        wps = [
            Waypoint(pos_enu=tuple(np.asarray(leg.pos_enu) - e), hold_s=_fast_hold_s(leg.hold_s),
                     acceptance_m=WPNAV_RADIUS_M, speed_m_s=leg.speed_m_s, spray_l=leg.spray_l)
            for leg, e in zip(legs, error, strict=True)
        ]  # fmt: skip
        planned_s = float(times[-1] - t0) + sum(leg.hold_s for leg in legs)
        flight = run(
            airframe, wps, terrain=terrain, solid=problem.solid, wind=params.wind(
                gust_airspeed_m_s(mission)),
            start_enu=start, guidance=config, log_every=_LOG_EVERY,
            max_time_s=problem.max_time_factor * planned_s + 120.0,
        )  # fmt: skip
        rows_t.append(flight.t_s + t0)
        rows_pos.append(flight.pos_enu)
        rows_agl.append(flight.agl_m)
        rows_euler.append(flight.euler_rad)
        # a path waypoint is reached once the selector moved past it
        path_index = flight.path_index
        for j, mission_k in enumerate(flight.path.mission_index):
            if mission_k < 0:
                continue
            after = np.flatnonzero(path_index > j)
            if len(after):
                t_left = float(flight.t_s[after[0]]) + t0
                leg = legs[int(mission_k)]
                reached.extend((seq, t_left - back)
                               for seq, back in zip(leg.seqs, leg.reached_offsets_s(),
                                                    strict=True))  # fmt: skip
        energy_wh += flight.energy_used_wh
        sim_s += flight.sim_time_s
        distance_m += flight.distance_m
        if not flight.completed:
            status = flight.exit_status.value
            break
        start = flight.pos_enu[-1].copy()
        start[2] = float(terrain.height_at(start[:2]))
        t0 += flight.sim_time_s + (REFILL_WAIT_S if s_index + 1 < len(sorties) else 0.0)
    if len(rows_t):
        t = np.concatenate(rows_t)
        pos = np.concatenate(rows_pos)
        agl = np.concatenate(rows_agl)
        euler = np.concatenate(rows_euler)
    else:  # pragma: no cover - a mission with nothing to fly is refused before
        t, pos, agl, euler = np.zeros(0), np.zeros((0, 3)), np.zeros(0), np.zeros((0, 3))
    battery_pct = 100.0 * max(airframe.battery_wh - energy_wh, 0.0) / airframe.battery_wh
    log = FlightLog(
        t_s=t, pos_enu=pos, agl_m=agl, att_t_s=t, euler_rad=euler,
        reached=tuple(sorted(reached, key=lambda r: r[1])),
        planned_enu=planned_enu(mission, terrain),
        battery_t_s=t[-1:], battery_pct=np.array([battery_pct]),
    )  # fmt: skip
    limits = problem.limits
    # judged against the plan's polyline (log.planned_enu), with the refill landings where the
    # vehicle was truly sent: a landing moved by the navigation error is still a landing
    landed_at = _moved_landings(mission, terrain, nav_errors)
    report, problems = judge(log, landed_at, solid=problem.solid, terrain=terrain, limits=limits)
    completed = status == "complete" and report["waypoints_reached"] == report["waypoints_total"]
    if battery_pct < limits.min_battery_left_pct:
        problems.append(f"battery left {battery_pct:.0f}% < {limits.min_battery_left_pct:g}%")
    breach = fence_breach_m(mission, terrain, pos)
    if breach is not None and breach > 0.0:
        problems.append(f"geofence breached by {breach:.2f} m")
        # `gcs upload --set-params` sets FENCE_ACTION 1: ArduCopter switches to RTL at the
        # breach (Copter::fence_check) and the mission is abandoned there, not completed
        if completed:
            completed = False
            status = "fence_rtl"
            problems.insert(0, "flight ended: fence breach, FENCE_ACTION RTL")
    if status not in ("complete", "fence_rtl"):
        problems.insert(0, f"flight ended: {status}")
    passed = {
        "completion": bool(completed),
        "cross_track": _within(report["max_cross_track_m"], limits.max_cross_track_m, upper=True),
        "terrain_clearance": _within(report["min_terrain_clearance_m"],
                                     limits.min_terrain_clearance_m, upper=False),
        "obstacle_clearance": _within(report["min_obstacle_clearance_m"],
                                      limits.min_obstacle_clearance_m, upper=False),
        "battery_reserve": bool(battery_pct >= limits.min_battery_left_pct),
        "fence": breach is None or breach <= 0.0,
    }  # fmt: skip
    full = {
        "completed": bool(completed),
        "exit_status": status,
        **report,
        "energy_wh": round(energy_wh, 3),
        "battery_left_pct": round(battery_pct, 3),
        "max_fence_breach_m": None if breach is None else round(breach, 3),
        "sim_time_s": round(sim_s, 3),
        "wall_time_s": round(time.perf_counter() - wall0, 4),
        "wind": dict(params.wind().describe()),
        "passed": not problems,
        "problems": problems,
        "flight_model": "Vehicle (in-process)",
    }
    return FlownRun(report=full, problems=tuple(problems), flight=log, limits_passed=passed,
                    nav_error_by_seq=nav_errors)  # fmt: skip


def _moved_landings(
    mission: Mission, terrain: Terrain, error_by_seq: dict[int, tuple[float, float, float]]
) -> Mission:
    """`mission` with only its NAV_LAND items moved by their navigation error (what the judge
    reads them for: where a refill touch-down is planned)."""
    lands = {seq: e for seq, e in error_by_seq.items()
             if 0 < seq <= len(mission.items) and mission.items[seq - 1].command == 21}  # fmt: skip
    return nav_shifted_mission(mission, terrain, lands) if lands else mission


def gust_airspeed_m_s(mission: Mission) -> float:
    """The airspeed the Dryden gusts are scaled with (their length scale over it), the same on
    both paths: the mission's cruise speed."""
    return float(mission.cruise_speed_m_s)


def nav_shifted_mission(
    mission: Mission, terrain: Terrain, error_by_seq: dict[int, tuple[float, float, float]]
) -> Mission:
    """`mission` with each positioned item moved by minus its navigation error (ENU m of
    `terrain`, by wire seq): what the vehicle truly flies when its estimate is that far off,
    for the SITL (which has no estimator error of its own) to fly the fast path's draw. The
    altitude moves by -up in every frame (a terrain-frame item then follows the terrain at
    the moved point: a slope times the horizontal error, centimetres)."""
    import dataclasses

    from planner.geo import enu_to_geodetic

    if not error_by_seq:
        return mission
    items = list(mission.items)
    for seq, (de, dn, du) in error_by_seq.items():
        k = seq - 1
        if not 0 <= k < len(items):
            continue
        item = items[k]
        if not item.has_position or item.lat_deg == item.lon_deg == 0.0:
            if item.command == 22 and math.isfinite(item.alt_m):  # takeoff: its height only
                items[k] = dataclasses.replace(item, alt_m=item.alt_m - du)
            continue
        enu = geodetic_to_enu(terrain.origin, item.lat_deg, item.lon_deg, terrain.origin.alt_m)
        moved = np.array([float(enu[0]) - de, float(enu[1]) - dn, float(enu[2])])
        lat, lon, _ = enu_to_geodetic(terrain.origin, moved)
        alt = item.alt_m - du if item.command != 21 else item.alt_m  # a landing: the ground
        items[k] = dataclasses.replace(item, lat_deg=float(lat), lon_deg=float(lon), alt_m=alt)
    return dataclasses.replace(mission, items=tuple(items))


def _fast_hold_s(hold_s: float) -> float:
    """The hold sim.guidance flies for a mission hold of `hold_s`: its selector starts a hold
    once its reference has crept onto the point, HOLD_START_LAG_S after the SITL's AUTO
    (sim.sitl.mission_exec `_arrived`: under ARRIVE_M_S inside WPNAV_RADIUS) starts it; the
    vehicle is at the point either way, so the hold is shortened by that lag and both paths
    hover as long in all (the same litres sprayed, at a slightly higher rate)."""
    if hold_s <= 0.0:
        return hold_s
    return max(hold_s - HOLD_START_LAG_S, min(hold_s, 0.05))


def _within(value: float | None, limit: float, *, upper: bool) -> bool:
    if value is None:
        return True
    return bool(value <= limit) if upper else bool(value >= limit)


def fence_breach_m(mission: Mission, terrain: Terrain, pos_enu: FloatArray) -> float | None:
    """The farthest the track went outside the uploaded fence (m, <= 0 inside), None without
    a fence. Polygons and circles as the SITL reads them (sim.sitl.fence.fence_areas), and the
    ceiling `gcs upload --set-params` gives (gcs.mission.fence.ceiling_for)."""
    from gcs.mission.fence import ceiling_for
    from sim.sitl.fence import fence_areas

    if not mission.fence or not len(pos_enu):
        return None
    areas = fence_areas(mission.fence, terrain.origin)  # type: ignore[arg-type]
    step = max(1, len(pos_enu) // 2000)
    worst = -math.inf
    if not areas.empty:
        worst = max(areas.breach_distance(p[:2]) for p in pos_enu[::step])
    ceiling = ceiling_for(mission)
    if ceiling is not None:
        home_up = float(terrain.height_at(np.array([0.0, 0.0])))
        worst = max(worst, float(np.max(pos_enu[:, 2] - home_up)) - ceiling)
    return None if worst == -math.inf else float(worst)
