"""A steppable 6-DoF vehicle: the paper's quadrotor with its cascaded PID, guidance and energy.

This is the API the SITL (sim/sitl/sitl.py) drives; it is kept stable::

    v = Vehicle(airframe, terrain=terrain, solid=voxels, wind=ConstantWind(speed_m_s=5.0),
                start_enu=(0.0, 0.0, ground), yaw_deg=0.0, dt_s=0.001)
    v.arm()
    v.set_position_target((10.0, 0.0, ground + 4.0), speed_m_s=5.0, yaw_deg=None)
    v.advance(2.0)                 # 2000 compiled steps of control + RK4
    v.set_spray(True, rate_l_s=0.05)
    v.land()                       # straight down at 0.7 m/s; disarms on touchdown

State (read-only views, ENU unless named otherwise): `t_s`, `pos_enu` (3,), `vel_enu` (3,),
`euler_rad` (3,) roll, pitch, yaw (yaw = NED heading, clockwise from north), `rates_rad_s` (3,)
body p, q, r, `rotor_rad_s` (4,), `armed`, `landed` (standing on the ground), `exit_status`
(None while healthy; ExitStatus.CRASH / NAN / FLYAWAY once it happened, after which `advance`
does nothing), `energy_used_wh`, `battery_pct`, `tank_l`, `spraying`, `distance_m`,
`touched_down` (a landing path reached the ground and disarmed).

`follow(path)` flies a whole `GuidancePath` (sim.guidance.build_path), which is how sim.loop
runs missions. `set_position_target` with `yaw_deg=None` keeps the heading, or faces the target
when `yaw_to_waypoint` is True (the paper's heading control). `start_log(every)` records a row
every `every` steps (columns in sim.kernel) for `log_array()`.

Terrain contact: touching the ground faster than `crash_speed_m_s` (or tilted past
`crash_tilt_deg`) is a CRASH; slower, the vehicle stands on it. Entering a solid voxel of the
VoxelGrid above the ground is a CRASH (an obstacle). Without terrain the ground is flat at the
start height.
"""

from __future__ import annotations

import dataclasses
import math
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from sim.control import N_MEM, Gains, gains_for
from sim.energy import energy_params
from sim.errors import SimulationError
from sim.guidance import (
    GS_K,
    GS_PHASE,
    GS_S,
    N_GS,
    PHASE_DONE,
    PHASE_FOLLOW,
    GuidanceConfig,
    GuidancePath,
    Waypoint,
    build_path,
)
from sim.kernel import (
    AF_DRY_KG,
    AF_GYR2,
    AF_JXX,
    AF_JYY,
    AF_JZZ,
    AF_LIQUID_KG_L,
    CF_CRASH_SPEED,
    CF_CRASH_TILT,
    CF_CREEP,
    CF_FLYAWAY_M,
    CF_LEASH,
    CF_NAV_EVERY,
    MODE_HOLD,
    MODE_PATH,
    N_AF,
    N_CF,
    N_LOG,
    N_VS,
    STATUS_CRASH,
    STATUS_FLYAWAY,
    STATUS_NAN,
    VS_ARMED,
    VS_DIST_M,
    VS_ENERGY_J,
    VS_HOLD_D,
    VS_HOLD_N,
    VS_MIN_AGL_M,
    VS_MODE,
    VS_ON_GROUND,
    VS_PUMP_L_S,
    VS_SPRAY_MANUAL_L_S,
    VS_STATUS,
    VS_T,
    VS_T_TOUCHDOWN,
    VS_TANK_L,
    VS_TOUCHDOWN,
    VS_YAW_MODE,
    VS_YAW_REF,
    fly,
    ground_up_m,
)
from sim.params import SPRAYER_25KG, Airframe, dynamics_params
from sim.state import FloatArray, initial_state
from sim.wind import NoWind, Wind, sample_wind

if TYPE_CHECKING:
    from planner.terrain import Terrain
    from planner.voxels import VoxelGrid

WIND_SAMPLE_S = 0.01  # the wind is sampled every 10 ms and interpolated in between


class ExitStatus(Enum):
    """Why a flight ended."""

    COMPLETE = "complete"
    TIMEOUT = "timeout"
    CRASH = "crash"
    NAN = "nan"
    FLYAWAY = "flyaway"


_STATUS = {STATUS_CRASH: ExitStatus.CRASH, STATUS_NAN: ExitStatus.NAN}
_STATUS[STATUS_FLYAWAY] = ExitStatus.FLYAWAY


def _enu_to_ned(p: npt.ArrayLike) -> FloatArray:
    v = np.asarray(p, dtype=np.float64)
    return np.array([v[1], v[0], -v[2]])


def _ned_to_enu_1(p: FloatArray) -> FloatArray:
    return np.array([p[1], p[0], -p[2]])


class Vehicle:
    """A simulated quadrotor you can arm, send to positions, land and advance in time."""

    def __init__(
        self,
        airframe: Airframe,
        *,
        terrain: Terrain | None = None,
        solid: VoxelGrid | None = None,
        wind: Wind | None = None,
        start_enu: npt.ArrayLike | None = None,
        yaw_deg: float = 0.0,
        dt_s: float = 0.001,
        tank_l: float | None = None,
        gains: Gains | None = None,
        guidance: GuidanceConfig | None = None,
        crash_speed_m_s: float = 2.0,
        crash_tilt_deg: float = 35.0,
        flyaway_m: float = 30.0,
        yaw_to_waypoint: bool = False,
        nav_period_s: float = 0.005,
    ) -> None:
        if not (0.0 < dt_s <= 0.02):
            raise SimulationError(f"time step must be in (0, 0.02] s, got {dt_s}")
        self.airframe = airframe
        self.dt_s = float(dt_s)
        self.wind: Wind = NoWind() if wind is None else wind
        self.guidance = GuidanceConfig() if guidance is None else guidance
        self.gains = gains_for(airframe.max_tilt_deg) if gains is None else gains
        self.terrain = terrain
        self._set_terrain(terrain, start_enu)
        self._set_solid(solid)
        if start_enu is None:
            h0 = self.ground_up_m(0.0, 0.0)
            start_enu = (0.0, 0.0, 0.0 if math.isnan(h0) else h0)
        start = np.asarray(start_enu, dtype=np.float64)
        if start.shape != (3,) or not np.all(np.isfinite(start)):
            raise SimulationError(f"start position must be 3 finite ENU numbers, got {start_enu}")
        tank = airframe.tank_capacity_l if tank_l is None else float(tank_l)
        if not 0.0 <= tank <= airframe.tank_capacity_l + 1e-9:
            raise SimulationError(
                f"tank {tank} L is outside 0..{airframe.tank_capacity_l} L of {airframe.name}"
            )
        self._x = initial_state(_enu_to_ned(start), math.radians(yaw_deg))
        self._mem = np.zeros(N_MEM)
        self._gs = np.zeros(N_GS)
        self._vs = np.zeros(N_VS)
        self._vs[VS_TANK_L] = tank
        self._vs[VS_YAW_REF] = math.radians(yaw_deg)
        self._vs[VS_YAW_MODE] = 1.0 if yaw_to_waypoint else 0.0
        self._vs[VS_MODE] = MODE_HOLD
        self._vs[VS_HOLD_N : VS_HOLD_D + 1] = self._x[:3]
        self._vs[VS_MIN_AGL_M] = math.inf
        ground = self.ground_up_m(start[0], start[1])
        self._vs[VS_ON_GROUND] = 1.0 if (math.isnan(ground) or start[2] <= ground + 0.05) else 0.0
        if not math.isnan(ground) and start[2] < ground:
            self._x[2] = -ground
        self._params = dynamics_params(airframe, tank)
        self._gains = self.gains.as_array()
        self._eparams = energy_params(airframe)
        self._af = np.zeros(N_AF)
        self._af[AF_DRY_KG] = airframe.dry_mass_kg
        self._af[AF_LIQUID_KG_L] = airframe.liquid_kg_l
        self._af[AF_JXX], self._af[AF_JYY], self._af[AF_JZZ] = airframe.inertia_dry_kg_m2
        self._af[AF_GYR2] = airframe.tank_gyration_m**2
        self._cf = np.zeros(N_CF)
        self._cf[CF_CREEP] = self.guidance.creep_m_s
        self._cf[CF_LEASH] = self.guidance.leash_m
        self._cf[CF_CRASH_SPEED] = crash_speed_m_s
        self._cf[CF_CRASH_TILT] = math.radians(crash_tilt_deg)
        self._cf[CF_FLYAWAY_M] = flyaway_m
        self._cf[CF_NAV_EVERY] = max(1, round(nav_period_s / self.dt_s))
        self.yaw_to_waypoint = yaw_to_waypoint
        self._path: GuidancePath | None = None
        self._through_index = -1  # path index of a target flown through (set_position_target)
        self._through_next: FloatArray | None = None
        self._at_target = False  # a target given with next_enu was already reached
        self._wp_min = np.zeros(0)
        self._empty_path = self._hold_path()
        self._log_every = 0
        self._log_chunks: list[FloatArray] = []
        self._step_debt_s = 0.0

    # --- world
    def _set_terrain(self, terrain: Terrain | None, start_enu: npt.ArrayLike | None) -> None:
        if terrain is None:
            z0 = 0.0 if start_enu is None else float(np.asarray(start_enu, dtype=np.float64)[2])
            self._heights = _frozen(np.full((2, 2), z0))
            self._tx0 = self._ty0 = -1.0e6
            self._tcell = 2.0e6
            return
        self._heights = _frozen(np.ascontiguousarray(terrain.heights_m, dtype=np.float64))
        self._tx0 = float(terrain.x0_m)
        self._ty0 = float(terrain.y0_m)
        self._tcell = float(terrain.cell_m)

    def _set_solid(self, solid: VoxelGrid | None) -> None:
        if solid is None:
            self._solid = _frozen(np.zeros((0, 0, 0), dtype=np.bool_))
            self._s_origin = np.zeros(3)
            self._voxel_m = 1.0
            return
        self._solid = _frozen(np.ascontiguousarray(solid.solid, dtype=np.bool_))
        self._s_origin = np.asarray(solid.origin_enu, dtype=np.float64).copy()
        self._voxel_m = float(solid.voxel_m)

    def ground_up_m(self, x_m: float, y_m: float) -> float:
        """Ground height (ENU up) at (x_m east, y_m north); NaN outside the terrain."""
        return float(ground_up_m(self._heights, self._tx0, self._ty0, self._tcell, x_m, y_m))

    def _hold_path(self) -> GuidancePath:
        return build_path(
            [Waypoint(pos_enu=(0.0, 0.0, 0.0)), Waypoint(pos_enu=(0.0, 0.0, 1.0))],
            start_enu=None,
            land_ground_up_m=None,
        )

    # --- state
    @property
    def t_s(self) -> float:
        return float(self._vs[VS_T])

    @property
    def pos_enu(self) -> FloatArray:
        return np.array([self._x[1], self._x[0], -self._x[2]])

    @property
    def vel_enu(self) -> FloatArray:
        return np.array([self._x[4], self._x[3], -self._x[5]])

    @property
    def state_ned(self) -> FloatArray:
        """A copy of the full 16-entry NED state (layout in sim.state)."""
        return self._x.copy()

    @property
    def euler_rad(self) -> FloatArray:
        return self._x[6:9].copy()

    @property
    def rates_rad_s(self) -> FloatArray:
        return self._x[9:12].copy()

    @property
    def rotor_rad_s(self) -> FloatArray:
        return self._x[12:16].copy()

    @property
    def armed(self) -> bool:
        return bool(self._vs[VS_ARMED] > 0.0)

    @property
    def landed(self) -> bool:
        return bool(self._vs[VS_ON_GROUND] > 0.0)

    @property
    def touched_down(self) -> bool:
        return bool(self._vs[VS_TOUCHDOWN] > 0.0)

    @property
    def touchdown_t_s(self) -> float:
        return float(self._vs[VS_T_TOUCHDOWN])

    @property
    def exit_status(self) -> ExitStatus | None:
        return _STATUS.get(float(self._vs[VS_STATUS]))

    @property
    def energy_used_wh(self) -> float:
        return float(self._vs[VS_ENERGY_J]) / 3600.0

    @property
    def battery_pct(self) -> float:
        left = self.airframe.battery_wh - self.energy_used_wh
        return 100.0 * max(left, 0.0) / self.airframe.battery_wh

    @property
    def tank_l(self) -> float:
        return float(self._vs[VS_TANK_L])

    @property
    def spraying(self) -> bool:
        return bool(self._vs[VS_PUMP_L_S] > 0.0)

    @property
    def distance_m(self) -> float:
        return float(self._vs[VS_DIST_M])

    @property
    def min_agl_m(self) -> float:
        """Lowest height above the terrain seen while airborne (inf before takeoff)."""
        return float(self._vs[VS_MIN_AGL_M])

    @property
    def mission_done(self) -> bool:
        """The path being followed has been flown to its end (held at its last point)."""
        return self._path is not None and self._gs[GS_PHASE] == PHASE_DONE

    @property
    def waypoint_min_distance_m(self) -> FloatArray:
        """Closest approach (n,) to each waypoint of the current path."""
        return self._wp_min.copy()

    @property
    def path(self) -> GuidancePath | None:
        return self._path

    @property
    def guidance_state(self) -> FloatArray:
        return self._gs.copy()

    # --- commands
    def arm(self) -> None:
        """Spin the rotors up to idle; the vehicle holds where it is until given a target."""
        if self.exit_status is not None:
            return
        self._vs[VS_ARMED] = 1.0
        self._vs[VS_TOUCHDOWN] = 0.0
        if self._path is None:
            self._vs[VS_HOLD_N : VS_HOLD_D + 1] = self._x[:3]

    def disarm(self) -> None:
        """Stop the rotors (in the air the vehicle falls)."""
        self._vs[VS_ARMED] = 0.0

    def follow(self, path: GuidancePath) -> None:
        """Fly `path` from its start (the reference starts at its first point)."""
        self._through_index, self._through_next, self._at_target = -1, None, False
        self._path = path
        self._wp_min = np.full(path.wp_ned.shape[0], np.inf)
        self._gs[:] = 0.0
        self._vs[VS_MODE] = MODE_PATH
        self._vs[VS_TOUCHDOWN] = 0.0

    def set_position_target(
        self,
        pos_enu: npt.ArrayLike,
        *,
        speed_m_s: float,
        yaw_deg: float | None = None,
        next_enu: npt.ArrayLike | None = None,
        radius_m: float = 0.5,
    ) -> None:
        """Fly in a straight line to `pos_enu` at up to `speed_m_s` and hold there. From the
        ground the vehicle first climbs vertically to the target's height.

        `next_enu`: the position after this one is known (ArduCopter's fast waypoint): the
        vehicle does not stop at `pos_enu` but turns towards `next_enu` at the corner speed of
        sim.guidance.corner_speed_m_s for the radius `radius_m` (WPNAV_RADIUS), and holds at
        `next_enu` unless given a new target; `target_passed` says when the corner is turned.
        A target that continues the path being flown (it is that path's `next_enu`) starts from
        the reference point, at its speed, so the motion through the corner is continuous."""
        target = np.asarray(pos_enu, dtype=np.float64)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise SimulationError(f"position target must be 3 finite ENU numbers, got {pos_enu!r}")
        if not (math.isfinite(speed_m_s) and speed_m_s > 0.0):
            raise SimulationError(f"target speed must be > 0 m/s, got {speed_m_s}")
        after = None if next_enu is None else np.asarray(next_enu, dtype=np.float64)
        if after is not None and (after.shape != (3,) or not np.all(np.isfinite(after))):
            raise SimulationError(f"next target must be 3 finite ENU numbers, got {next_enu!r}")
        if after is not None and float(np.linalg.norm(after - target)) <= 1e-3:
            after = None  # no corner: a plain target
        here = self.pos_enu
        carried = self._continuation(target)
        self._through_index = -1
        self._at_target = False
        if carried is None and float(np.linalg.norm(target - here)) < 0.05:
            self._at_target = after is not None  # a fast target reached already: passed
            self._path = None
            self._vs[VS_MODE] = MODE_HOLD
            self._vs[VS_HOLD_N : VS_HOLD_D + 1] = _enu_to_ned(target)
        else:
            start = here if carried is None else carried[0]
            wps = [Waypoint(pos_enu=tuple(start), acceptance_m=0.5, speed_m_s=speed_m_s)]
            if carried is None and self.landed and target[2] > here[2] + 0.5:
                climb = (here[0], here[1], target[2])
                wps.append(Waypoint(pos_enu=climb, speed_m_s=self.guidance.takeoff_m_s))
            radius = max(float(radius_m), 0.05)
            wps.append(Waypoint(pos_enu=tuple(target), acceptance_m=radius, speed_m_s=speed_m_s))
            config = self.guidance
            if after is not None:
                wps.append(Waypoint(pos_enu=tuple(after), acceptance_m=0.5, speed_m_s=speed_m_s))
                config = dataclasses.replace(config, fast_waypoints=True)
            if carried is not None:
                initial = carried[1]
            else:  # moving towards the new target already: start the reference at that speed
                vel = self.vel_enu
                direction = (target - here) / float(np.linalg.norm(target - here))
                along = float(np.dot(vel, direction)) if not self.landed else 0.0
                initial = max(along, 0.0) if along > 0.3 else 0.0
            path = build_path(
                wps, start_enu=None, land_ground_up_m=None, config=config,
                initial_speed_m_s=initial,
            )  # fmt: skip
            self.follow(path)
            if config.fast_waypoints:
                at = np.flatnonzero(path.mission_index == len(wps) - 2)
                self._through_index = int(at[0]) if len(at) else -1
        self._through_next = after if self._through_index >= 0 else None
        if yaw_deg is not None:
            self._vs[VS_YAW_MODE] = 0.0
            self._vs[VS_YAW_REF] = math.radians(yaw_deg)
        elif self.yaw_to_waypoint:
            self._vs[VS_YAW_MODE] = 1.0
        else:
            self._vs[VS_YAW_MODE] = 0.0
            self._vs[VS_YAW_REF] = self._x[8]

    @property
    def target_passed(self) -> bool:
        """The reference has turned the corner of a target given with `next_enu`."""
        if self._at_target:
            return True
        return self._path is not None and 0 <= self._through_index < self._gs[GS_K]

    def _continuation(self, target: FloatArray) -> tuple[FloatArray, float] | None:
        """(reference position ENU, reference speed) when `target` is the next position of the
        path being flown and its corner is turned; else None."""
        path, nxt = self._path, self._through_next
        if path is None or nxt is None or not self.target_passed:
            return None
        if float(np.linalg.norm(nxt - target)) > 1e-3 or self._gs[GS_PHASE] != PHASE_FOLLOW:
            return None
        s = float(self._gs[GS_S])
        ref_ned = np.array([np.interp(s, path.s_m, path.points_ned[:, c]) for c in range(3)])
        if float(np.linalg.norm(_enu_to_ned(target) - ref_ned)) < 0.05:
            return None
        speed = float(np.interp(s, path.s_m, path.speed_m_s))
        return _ned_to_enu_1(ref_ned), speed

    def hold_at(self, pos_enu: npt.ArrayLike) -> None:
        """Jump the position setpoint to `pos_enu` with no reference trajectory: the position
        loop sees the whole step (the paper's raw setpoint; the tilt limit bounds the motion)."""
        target = np.asarray(pos_enu, dtype=np.float64)
        if target.shape != (3,) or not np.all(np.isfinite(target)):
            raise SimulationError(f"hold position must be 3 finite ENU numbers, got {pos_enu!r}")
        self._through_index, self._through_next, self._at_target = -1, None, False
        self._path = None
        self._vs[VS_MODE] = MODE_HOLD
        self._vs[VS_HOLD_N : VS_HOLD_D + 1] = _enu_to_ned(target)

    def land(self) -> None:
        """Descend vertically at the guidance landing speed; disarm on touchdown."""
        here = self.pos_enu
        ground = self.ground_up_m(here[0], here[1])
        if math.isnan(ground):
            ground = here[2] - 1000.0
        if self.landed:
            self._vs[VS_ARMED] = 0.0
            self._vs[VS_TOUCHDOWN] = 1.0
            return
        wps = [Waypoint(pos_enu=tuple(here), speed_m_s=self.guidance.land_m_s)]
        path = build_path(wps, start_enu=None, land_ground_up_m=ground, config=self.guidance)
        self.follow(path)
        self._vs[VS_YAW_MODE] = 0.0
        self._vs[VS_YAW_REF] = self._x[8]

    def refill_tank(self) -> None:
        """Fill the tank to the airframe's capacity (on the ground at a refill point)."""
        self._vs[VS_TANK_L] = self.airframe.tank_capacity_l

    def set_spray(self, on: bool, *, rate_l_s: float | None = None) -> None:
        """Run the pump at `rate_l_s` (default the airframe's) while on; the tank drains."""
        rate = self.airframe.pump_l_s if rate_l_s is None else float(rate_l_s)
        if not (math.isfinite(rate) and rate >= 0.0):
            raise SimulationError(f"spray rate must be >= 0 l/s, got {rate_l_s}")
        self._vs[VS_SPRAY_MANUAL_L_S] = rate if on else 0.0

    # --- logging
    def start_log(self, every_steps: int) -> None:
        """Record one log row every `every_steps` steps from now on (0 stops logging)."""
        if every_steps < 0:
            raise SimulationError("log interval must be >= 0 steps")
        self._log_every = int(every_steps)

    def log_array(self) -> FloatArray:
        """All rows logged so far, (k, N_LOG) (columns in sim.kernel)."""
        if not self._log_chunks:
            return np.zeros((0, N_LOG))
        return np.concatenate(self._log_chunks)

    # --- time
    def advance(self, duration_s: float) -> None:
        """Integrate control + dynamics for `duration_s` (a whole number of dt steps; the
        remainder carries over to the next call)."""
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise SimulationError(f"advance needs a duration >= 0 s, got {duration_s}")
        if self.exit_status is not None:
            return
        total = duration_s + self._step_debt_s
        n_steps = int(math.floor(total / self.dt_s + 1e-9))
        self._step_debt_s = total - n_steps * self.dt_s
        if n_steps <= 0:
            return
        t_wind = self.t_s + WIND_SAMPLE_S * np.arange(
            int(math.ceil(n_steps * self.dt_s / WIND_SAMPLE_S)) + 2
        )
        wind_table = sample_wind(self.wind, t_wind, self._x[:3].copy())
        path = self._path if self._path is not None else self._empty_path
        wp_min = self._wp_min if self._path is not None else np.full(2, np.inf)
        rows = n_steps // self._log_every + 1 if self._log_every > 0 else 0
        log = np.zeros((rows, N_LOG))
        _, written = fly(
            n_steps,
            self.dt_s,
            self._x,
            self._mem,
            self._gs,
            self._vs,
            self._af,
            self._params,
            self._gains,
            self._eparams,
            self._cf,
            path.points_ned,
            path.s_m,
            path.speed_m_s,
            path.wp_ned,
            path.wp_s_m,
            path.wp_accept_m,
            path.wp_hold_s,
            path.wp_spray_l_s,
            path.wp_stop,
            path.wp_next_stop,
            wp_min,
            path.lands,
            self._heights,
            self._tx0,
            self._ty0,
            self._tcell,
            self._solid,
            self._s_origin,
            self._voxel_m,
            wind_table,
            WIND_SAMPLE_S,
            log,
            self._log_every,
        )
        if written:
            self._log_chunks.append(log[:written])


def _frozen(array: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """A read-only view: the compiled step takes its world arrays as read-only whatever the
    caller passed (numba compiles a separate copy for each flag, ~14 s on a first run)."""
    view = array.view()
    view.setflags(write=False)
    return view


def make_vehicle(
    *,
    terrain: Terrain | None = None,
    solid: VoxelGrid | None = None,
    wind: Wind | None = None,
    start_enu: npt.ArrayLike | None = None,
    airframe: Airframe = SPRAYER_25KG,
    **options: object,
) -> Vehicle:
    """The default SITL vehicle: the 25 kg sprayer (options go to Vehicle)."""
    return Vehicle(
        airframe,
        terrain=terrain,
        solid=solid,
        wind=wind,
        start_enu=start_enu,
        **options,  # type: ignore[arg-type]
    )
