"""Fly a mission end to end: takeoff from the ground, the waypoints, landing. `run` -> `Flight`.

The loop is the only place that decides why a flight ended (`ExitStatus`):

* COMPLETE — the vehicle flew every waypoint and touched down (disarmed) below the last one;
* TIMEOUT — `max_time_s` of simulated time passed first;
* CRASH — it touched the terrain too fast or too tilted, or entered an obstacle (a solid voxel
  of the VoxelGrid above the ground);
* NAN — the state stopped being finite;
* FLYAWAY — it got farther than `flyaway_m` from its reference.

The compiled vehicle loop runs in chunks of `chunk_s` simulated seconds; the log keeps one row
every `log_every` steps.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from sim.control import Gains
from sim.errors import SimulationError
from sim.guidance import GuidanceConfig, GuidancePath, Waypoint, build_path
from sim.kernel import (
    L_AGL,
    L_CMD,
    L_ENERGY_WH,
    L_EULER,
    L_PHASE,
    L_POS,
    L_POWER_W,
    L_PUMP,
    L_RATES,
    L_REF,
    L_ROTORS,
    L_T,
    L_TANK_L,
    L_U,
    L_VEL,
    L_WP,
)
from sim.params import Airframe
from sim.state import FloatArray
from sim.vehicle import ExitStatus, Vehicle
from sim.wind import NoWind, Wind

if TYPE_CHECKING:
    from planner.terrain import Terrain
    from planner.voxels import VoxelGrid

__all__ = ["ExitStatus", "Flight", "run"]


def _ned_to_enu(a: FloatArray) -> FloatArray:
    return np.stack([a[:, 1], a[:, 0], -a[:, 2]], axis=-1)


@dataclass(frozen=True, slots=True, kw_only=True)
class Flight:
    """The log of one simulated flight (k rows) and why it ended. ENU unless named otherwise."""

    airframe: str
    exit_status: ExitStatus
    waypoints: tuple[Waypoint, ...]
    path: GuidancePath  # the enriched path flown (NED), with takeoff and landing
    t_s: FloatArray  # (k,)
    pos_enu: FloatArray  # (k, 3)
    vel_enu: FloatArray  # (k, 3)
    euler_rad: FloatArray  # (k, 3) roll, pitch, yaw (NED heading)
    rates_rad_s: FloatArray  # (k, 3) p, q, r
    rotor_rad_s: FloatArray  # (k, 4)
    u: FloatArray  # (k, 4) u1 (N), u2, u3, u4 (N m) as produced by the rotors
    ref_enu: FloatArray  # (k, 3) the guidance reference (setpoint of the position loop)
    euler_cmd_rad: FloatArray  # (k, 3) roll/pitch commands of the position loop, yaw reference
    energy_wh: FloatArray  # (k,) cumulative
    tank_l: FloatArray  # (k,)
    power_w: FloatArray  # (k,)
    pump_l_s: FloatArray  # (k,)
    agl_m: FloatArray  # (k,) height above the terrain
    path_index: npt.NDArray[np.int64]  # (k,) next path waypoint
    phase: FloatArray  # (k,) guidance phase
    wp_min_dist_m: FloatArray  # (n_mission,) closest approach to each mission waypoint
    waypoints_reached: int
    flight_time_s: float  # takeoff to touchdown (or to the end)
    distance_m: float
    energy_used_wh: float
    battery_left_pct: float
    tank_left_l: float
    sim_time_s: float
    wall_time_s: float
    dt_s: float
    wind: dict[str, object]

    def __post_init__(self) -> None:
        k = self.t_s.shape[0]
        for name in ("pos_enu", "vel_enu", "euler_rad", "ref_enu"):
            if getattr(self, name).shape != (k, 3):
                raise SimulationError(f"flight log {name} must have shape ({k}, 3)")

    @property
    def completed(self) -> bool:
        return self.exit_status is ExitStatus.COMPLETE

    @property
    def waypoints_total(self) -> int:
        return len(self.waypoints)

    @property
    def planned_enu(self) -> FloatArray:
        """The mission polyline (n, 3) ENU."""
        return np.array([w.pos_enu for w in self.waypoints], dtype=np.float64)

    @property
    def mission_rows(self) -> npt.NDArray[np.bool_]:
        """(k,) True on log rows between the first and the last mission waypoint."""
        idx = np.flatnonzero(self.path.mission_index >= 0)
        first, last = int(idx[0]), int(idx[-1])
        return (self.path_index > first) & (self.path_index <= last)

    @property
    def real_time_factor(self) -> float:
        return self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.inf


def _ground(terrain: Terrain | None, vehicle: Vehicle, xy: FloatArray) -> float:
    h = vehicle.ground_up_m(float(xy[0]), float(xy[1]))
    if math.isnan(h):
        where = "the terrain" if terrain is not None else "the flat ground"
        raise SimulationError(
            f"waypoint at ENU ({xy[0]:.1f}, {xy[1]:.1f}) is outside {where}: no ground to land on"
        )
    return h


def run(
    airframe: Airframe,
    waypoints: Sequence[Waypoint],
    *,
    terrain: Terrain | None,
    solid: VoxelGrid | None = None,
    wind: Wind | None = None,
    dt_s: float = 0.001,
    max_time_s: float | None = None,
    log_every: int = 10,
    start_enu: npt.ArrayLike | None = None,
    tank_l: float | None = None,
    yaw_to_waypoint: bool = False,
    gains: Gains | None = None,
    guidance: GuidanceConfig | None = None,
    flyaway_m: float = 30.0,
    chunk_s: float = 5.0,
) -> Flight:
    """Fly `waypoints` (ENU) from the ground below the first (or `start_enu`) and land below
    the last. Without terrain the ground is flat at ENU up 0 (or at start_enu's height).
    `max_time_s` defaults to three times the planned time plus two minutes."""
    if len(waypoints) < 1:
        raise SimulationError("a mission needs at least one waypoint")
    if log_every < 1:
        raise SimulationError("log_every must be >= 1 step")
    wind = NoWind() if wind is None else wind
    config = GuidanceConfig() if guidance is None else guidance
    first = np.asarray(waypoints[0].pos_enu)
    # without terrain the ground is flat at the start's height (ENU up 0 by default: home level)
    flat_up = 0.0 if start_enu is None else float(np.asarray(start_enu, dtype=np.float64)[2])
    probe = Vehicle(airframe, terrain=terrain, start_enu=(first[0], first[1], flat_up))
    if start_enu is None:
        start = np.array([first[0], first[1], _ground(terrain, probe, first)])
    else:
        start = np.asarray(start_enu, dtype=np.float64)
    last = np.asarray(waypoints[-1].pos_enu)
    path = build_path(
        waypoints,
        start_enu=start,
        land_ground_up_m=_ground(terrain, probe, last),
        config=config,
    )
    vehicle = Vehicle(
        airframe,
        terrain=terrain,
        solid=solid,
        wind=wind,
        start_enu=start,
        dt_s=dt_s,
        tank_l=tank_l,
        gains=gains,
        guidance=config,
        flyaway_m=flyaway_m,
        yaw_to_waypoint=yaw_to_waypoint,
    )
    if max_time_s is None:
        mean_speed = float(np.mean([w.speed_m_s for w in waypoints]))
        planned = path.length_m / min(mean_speed, 2.0) + float(np.sum(path.wp_hold_s))
        max_time_s = 3.0 * planned + 120.0
    vehicle.start_log(log_every)
    vehicle.arm()
    vehicle.follow(path)
    wall0 = time.perf_counter()
    status: ExitStatus | None = None
    while status is None:
        step = min(chunk_s, max_time_s - vehicle.t_s)
        if step <= 1e-9:
            status = ExitStatus.TIMEOUT
            break
        vehicle.advance(step)
        if vehicle.exit_status is not None:
            status = vehicle.exit_status
        elif vehicle.touched_down:
            status = ExitStatus.COMPLETE
    wall = time.perf_counter() - wall0
    return _flight(airframe, waypoints, path, vehicle, status, wall, wind)


def _flight(
    airframe: Airframe,
    waypoints: Sequence[Waypoint],
    path: GuidancePath,
    vehicle: Vehicle,
    status: ExitStatus,
    wall_s: float,
    wind: Wind,
) -> Flight:
    log = vehicle.log_array()
    if vehicle.touched_down:
        keep = log[:, L_T] <= vehicle.touchdown_t_s + 1e-9
        log = log[keep]
    mission = path.mission_index >= 0
    wp_min = np.full(len(waypoints), np.inf)
    dist = vehicle.waypoint_min_distance_m
    for i in np.flatnonzero(mission):
        wp_min[path.mission_index[i]] = min(wp_min[path.mission_index[i]], dist[i])
    accept = np.array([w.acceptance_m for w in waypoints])
    airborne = log[log[:, L_AGL] > 0.05, L_T]
    t_end = vehicle.touchdown_t_s if vehicle.touched_down else vehicle.t_s
    t_takeoff = float(airborne[0]) if len(airborne) else t_end
    return Flight(
        airframe=airframe.name,
        exit_status=status,
        waypoints=tuple(waypoints),
        path=path,
        t_s=log[:, L_T].copy(),
        pos_enu=_ned_to_enu(log[:, L_POS : L_POS + 3]),
        vel_enu=_ned_to_enu(log[:, L_VEL : L_VEL + 3]),
        euler_rad=log[:, L_EULER : L_EULER + 3].copy(),
        rates_rad_s=log[:, L_RATES : L_RATES + 3].copy(),
        rotor_rad_s=log[:, L_ROTORS : L_ROTORS + 4].copy(),
        u=log[:, L_U : L_U + 4].copy(),
        ref_enu=_ned_to_enu(log[:, L_REF : L_REF + 3]),
        euler_cmd_rad=log[:, L_CMD : L_CMD + 3].copy(),
        energy_wh=log[:, L_ENERGY_WH].copy(),
        tank_l=log[:, L_TANK_L].copy(),
        power_w=log[:, L_POWER_W].copy(),
        pump_l_s=log[:, L_PUMP].copy(),
        agl_m=log[:, L_AGL].copy(),
        path_index=log[:, L_WP].astype(np.int64),
        phase=log[:, L_PHASE].copy(),
        wp_min_dist_m=wp_min,
        waypoints_reached=int(np.sum(wp_min <= accept + 1e-9)),
        flight_time_s=max(t_end - t_takeoff, 0.0),
        distance_m=vehicle.distance_m,
        energy_used_wh=vehicle.energy_used_wh,
        battery_left_pct=vehicle.battery_pct,
        tank_left_l=vehicle.tank_l,
        sim_time_s=vehicle.t_s,
        wall_time_s=wall_s,
        dt_s=vehicle.dt_s,
        wind=dict(wind.describe()),
    )
