"""Energy: electrical power of a quadrotor from its rotor thrusts, and battery bookkeeping.

Model (documented here because the route planner relies on it for its battery limit):

* Each rotor i gives thrust T_i = K_T w_i^2. Its ideal power follows axial momentum theory:
  with the hover induced velocity v_h = sqrt(T_i / (2 rho A)) and the air-relative speed along
  the rotor axis v_c (climb positive), P_i = T_i (v_c/2 + sqrt(v_c^2/4 + v_h^2)); in descent
  (v_c < 0) the hover value T_i v_h is kept (no windmill credit). Translational lift in forward
  flight is ignored: the estimate errs on the safe side for battery planning.
* Shaft power = sum P_i / FM (figure of merit) plus the parasitic power of the body drag,
  sum_j k_dj v_air,j^2 (the same linear drag as the dynamics, so wind costs energy).
* Electrical power = shaft / drive efficiency (motor + ESC) + avionics + pump (while spraying).
* Battery: `battery_wh` capacity, of which `battery_reserve_pct` stays unused by planning.

`electrical_power_w` is the compiled per-step form the simulator integrates; `hover_power_w`,
`cruise_power_w` and `leg_energy_wh` are closed-form estimates from the same model (steady
flight, thrust = sqrt(weight^2 + drag^2)); `sortie_energy_wh` integrates them along the
guidance's speed profile, so it agrees with a simulated calm flight to a few per cent (tested).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.errors import SimulationError
from sim.guidance import ARRIVE_M, GuidanceConfig, GuidancePath, Waypoint, build_path
from sim.params import Airframe
from sim.state import P_KDX, P_KDY, P_KDZ, P_KT, FloatArray

E_RHO_A2 = 0  # 2 rho A
E_FM = 1
E_ETA = 2
E_AVIONICS_W = 3
E_PUMP_W = 4
N_EPARAMS = 5
SETTLE_S_PER_STOP = 0.5  # hover time a stop costs beyond the speed profile (measured, sim.loop)


def energy_params(airframe: Airframe) -> FloatArray:
    """Packed (N_EPARAMS,) vector for `electrical_power_w`."""
    out = np.zeros(N_EPARAMS)
    out[E_RHO_A2] = 2.0 * airframe.air_density_kg_m3 * airframe.disk_area_m2
    out[E_FM] = airframe.figure_of_merit
    out[E_ETA] = airframe.drive_efficiency
    out[E_AVIONICS_W] = airframe.avionics_power_w
    out[E_PUMP_W] = airframe.pump_power_w
    return out


@njit(cache=True, inline="always", error_model="numpy")
def rotor_power_w(thrust_n: float, climb_m_s: float, rho_a2: float) -> float:
    """Ideal (momentum theory) power of one rotor at thrust T and axial climb speed v_c."""
    if thrust_n <= 0.0:
        return 0.0
    vh = math.sqrt(thrust_n / rho_a2)
    if climb_m_s <= 0.0:
        return thrust_n * vh
    half = 0.5 * climb_m_s
    return thrust_n * (half + math.sqrt(half * half + vh * vh))


@njit(cache=True, inline="always", error_model="numpy")
def electrical_power_w(
    eparams: FloatArray, params: FloatArray, x: FloatArray, wind_ned: FloatArray, pumping: bool
) -> float:
    """Battery power (W) drawn in state x (16,) with air moving at wind_ned (3,)."""
    vax = x[3] - wind_ned[0]
    vay = x[4] - wind_ned[1]
    vaz = x[5] - wind_ned[2]
    phi = x[6]
    theta = x[7]
    psi = x[8]
    # body z axis (down) in the ground frame; the thrust points along -z_b
    zx = math.cos(psi) * math.sin(theta) * math.cos(phi) + math.sin(psi) * math.sin(phi)
    zy = math.sin(psi) * math.sin(theta) * math.cos(phi) - math.cos(psi) * math.sin(phi)
    zz = math.cos(theta) * math.cos(phi)
    climb = -(vax * zx + vay * zy + vaz * zz)
    kt = params[P_KT]
    rho_a2 = eparams[E_RHO_A2]
    ideal = 0.0
    for i in range(4):
        w = x[12 + i]
        ideal += rotor_power_w(kt * w * w, climb, rho_a2)
    parasitic = params[P_KDX] * vax * vax + params[P_KDY] * vay * vay + params[P_KDZ] * vaz * vaz
    shaft = ideal / eparams[E_FM] + parasitic
    power = shaft / eparams[E_ETA] + eparams[E_AVIONICS_W]
    if pumping:
        power += eparams[E_PUMP_W]
    return float(power)


def cruise_power_w(
    airframe: Airframe,
    airspeed_m_s: float,
    *,
    tank_l: float | None = None,
    climb_m_s: float = 0.0,
    pumping: bool = False,
) -> float:
    """Steady electrical power (W) at a horizontal airspeed and a climb rate (closed form).

    tank_l: litres on board (default: a full tank)."""
    if not (airspeed_m_s >= 0.0 and math.isfinite(climb_m_s)):
        raise SimulationError("airspeed must be >= 0 and the climb rate finite")
    tank = airframe.tank_capacity_l if tank_l is None else tank_l
    kx, _, kz = airframe.drag_n_s_m
    drag_h = kx * airspeed_m_s
    weight = airframe.weight_n(tank) + kz * climb_m_s
    thrust = math.hypot(weight, drag_h)
    cos_tilt = weight / thrust if thrust > 0.0 else 1.0
    sin_tilt = drag_h / thrust if thrust > 0.0 else 0.0
    axial = climb_m_s * cos_tilt + airspeed_m_s * sin_tilt
    rho_a2 = 2.0 * airframe.air_density_kg_m3 * airframe.disk_area_m2
    ideal = 4.0 * float(rotor_power_w(thrust / 4.0, axial, rho_a2))
    parasitic = kx * airspeed_m_s**2 + kz * climb_m_s**2
    shaft = ideal / airframe.figure_of_merit + parasitic
    power = shaft / airframe.drive_efficiency + airframe.avionics_power_w
    return power + (airframe.pump_power_w if pumping else 0.0)


def hover_power_w(
    airframe: Airframe, *, tank_l: float | None = None, wind_m_s: float = 0.0, pumping: bool = False
) -> float:
    """Electrical power (W) to hover with `tank_l` litres (default full) in a steady wind."""
    return cruise_power_w(airframe, abs(wind_m_s), tank_l=tank_l, pumping=pumping)


def leg_energy_wh(
    airframe: Airframe,
    start_enu: npt.ArrayLike,
    end_enu: npt.ArrayLike,
    *,
    speed_m_s: float,
    tank_l: float | None = None,
    wind_m_s: float = 0.0,
    climb_m_s: float = 2.5,
    descent_m_s: float = 1.5,
) -> float:
    """Energy (Wh) of a straight leg at `speed_m_s` (capped by the climb/descent limits), with
    the wind taken as a headwind (the safe side): airspeed = ground speed + wind."""
    a = np.asarray(start_enu, dtype=np.float64)
    b = np.asarray(end_enu, dtype=np.float64)
    d = b - a
    length = float(np.linalg.norm(d))
    if length < 1e-9:
        return 0.0
    if not speed_m_s > 0.0:
        raise SimulationError("leg speed must be > 0")
    dz = float(d[2])
    speed = speed_m_s
    if dz > 0.0:
        speed = min(speed, climb_m_s * length / dz)
    elif dz < 0.0:
        speed = min(speed, descent_m_s * length / -dz)
    duration_s = length / speed
    horizontal = float(np.hypot(d[0], d[1])) / duration_s
    climb = dz / duration_s
    power = cruise_power_w(airframe, horizontal + abs(wind_m_s), tank_l=tank_l, climb_m_s=climb)
    return power * duration_s / 3600.0


def sortie_energy_wh(
    airframe: Airframe,
    points_enu: npt.ArrayLike,
    *,
    speed_m_s: float,
    hold_s: float | npt.ArrayLike = 0.0,
    spray_l: float | npt.ArrayLike = 0.0,
    tank_l: float | None = None,
    wind_m_s: float = 0.0,
    takeoff_up_m: float | None = None,
    guidance: GuidanceConfig | None = None,
    wp_radius_m: float | None = None,
) -> float:
    """Estimated energy (Wh) of one sortie through points_enu (n, 3), as the simulator flies it.

    hold_s, spray_l: per point (n,) or one value for all: hover time and litres sprayed there
    (the tank, and so the mass, falls after each point; the pump runs while hovering).
    takeoff_up_m: ground height (ENU up) under the first and the last point: adds the vertical
    takeoff from it and the landing back to it. The time along the route follows the guidance's
    speed profile (sim.guidance.build_path: leg speeds, climb/descent limits, acceleration into
    and out of every stop), the power `cruise_power_w` with the wind as a headwind (the safe
    side); acceleration transients are neglected. wp_radius_m: the points are flown as an
    ArduCopter mission (the SITL): every point without a hover is a fast waypoint, turned at
    the corner speed for this WPNAV_RADIUS (sim.guidance.corner_speed_m_s); None: the paper's
    corner rule of the in-process simulation (sim.loop).
    """
    pts = np.asarray(points_enu, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
        raise SimulationError("sortie points must be an (n, 3) array")
    if not speed_m_s > 0.0:
        raise SimulationError("sortie speed must be > 0")
    n = len(pts)
    holds = np.broadcast_to(np.asarray(hold_s, dtype=np.float64), (n,))
    sprays = np.broadcast_to(np.asarray(spray_l, dtype=np.float64), (n,))
    config = GuidanceConfig() if guidance is None else guidance
    if n == 1 and takeoff_up_m is None:
        return float(hover_power_w(airframe, tank_l=tank_l) * holds[0] / 3600.0)
    path = _sortie_path(pts, holds, sprays, speed_m_s, takeoff_up_m, config, wp_radius_m)
    tank = airframe.tank_capacity_l if tank_l is None else float(tank_l)
    # the tank level on each enriched segment: it drops at every spraying waypoint passed
    seg_s = 0.5 * (path.s_m[:-1] + path.s_m[1:])
    sprayed = np.zeros(len(seg_s))
    for k in range(len(path.wp_ned)):
        litres = path.wp_spray_l_s[k] * path.wp_hold_s[k]
        if litres > 0.0:
            sprayed[seg_s > path.wp_s_m[k]] += litres
    seg = np.diff(path.points_ned, axis=0)
    ds = np.linalg.norm(seg, axis=1)
    v = np.maximum(0.5 * (path.speed_m_s[:-1] + path.speed_m_s[1:]), config.creep_m_s)
    dt = ds / v
    horizontal = np.hypot(seg[:, 0], seg[:, 1]) / np.maximum(dt, 1e-12)
    climb = -seg[:, 2] / np.maximum(dt, 1e-12)
    energy_j = 0.0
    for i in range(len(ds)):
        if ds[i] <= 0.0:
            continue
        power = cruise_power_w(
            airframe,
            float(horizontal[i]) + abs(wind_m_s),
            tank_l=max(tank - float(sprayed[i]), 0.0),
            climb_m_s=float(climb[i]),
        )
        energy_j += power * float(dt[i])
    # settling into each stop's acceptance radius (about half a second in the simulator)
    overlap = _hold_overlap_s(path, config) if wp_radius_m is not None else None
    settles = _settling_stops(path, overlap)
    energy_j += hover_power_w(airframe, tank_l=tank) * SETTLE_S_PER_STOP * settles
    for k in range(len(path.wp_ned)):
        if path.wp_hold_s[k] > 0.0:
            litres_before = float(np.sum(sprayed[seg_s < path.wp_s_m[k]][-1:]))
            pumping = bool(path.wp_spray_l_s[k] > 0.0)
            hover = hover_power_w(
                airframe,
                tank_l=max(tank - litres_before, 0.0),
                wind_m_s=wind_m_s,
                pumping=pumping,
            )
            hold = float(path.wp_hold_s[k]) - (0.0 if overlap is None else float(overlap[k]))
            energy_j += hover * hold
    return energy_j / 3600.0


def _sortie_path(
    pts: FloatArray,
    holds: FloatArray,
    sprays: FloatArray,
    speed_m_s: float,
    takeoff_up_m: float | None,
    config: GuidanceConfig,
    wp_radius_m: float | None = None,
) -> GuidancePath:
    accept = 0.5 if wp_radius_m is None else wp_radius_m
    if wp_radius_m is not None:
        config = dataclasses.replace(config, fast_waypoints=True)
    waypoints = [
        Waypoint(
            pos_enu=tuple(p),
            speed_m_s=speed_m_s,
            hold_s=float(h),
            spray_l=float(q),
            acceptance_m=accept,
        )
        for p, h, q in zip(pts, holds, sprays, strict=True)
    ]
    start = None
    if takeoff_up_m is not None:
        start = (float(pts[0, 0]), float(pts[0, 1]), float(takeoff_up_m))
    return build_path(waypoints, start_enu=start, land_ground_up_m=takeoff_up_m, config=config)


def sortie_time_s(
    points_enu: npt.ArrayLike,
    *,
    speed_m_s: float,
    hold_s: float | npt.ArrayLike = 0.0,
    takeoff_up_m: float | None = None,
    guidance: GuidanceConfig | None = None,
    wp_radius_m: float | None = None,
) -> float:
    """Estimated flight time (s) of one sortie through points_enu (n, 3) as the simulator
    flies it: the guidance speed profile (accelerating out of and into every stop, climb and
    descent limits, takeoff and landing when takeoff_up_m is given), the hover times, and the
    settling at each stop. The same profile as sortie_energy_wh (and wp_radius_m as there:
    the corners of an ArduCopter mission's fast waypoints)."""
    pts = np.asarray(points_enu, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1:
        raise SimulationError("sortie points must be an (n, 3) array")
    if not speed_m_s > 0.0:
        raise SimulationError("sortie speed must be > 0")
    n = len(pts)
    holds = np.broadcast_to(np.asarray(hold_s, dtype=np.float64), (n,))
    if n == 1 and takeoff_up_m is None:
        return float(holds[0])
    config = GuidanceConfig() if guidance is None else guidance
    path = _sortie_path(pts, holds, np.zeros(n), speed_m_s, takeoff_up_m, config, wp_radius_m)
    ds = np.linalg.norm(np.diff(path.points_ned, axis=0), axis=1)
    v = np.maximum(0.5 * (path.speed_m_s[:-1] + path.speed_m_s[1:]), config.creep_m_s)
    overlap = _hold_overlap_s(path, config) if wp_radius_m is not None else None
    settle = SETTLE_S_PER_STOP * _settling_stops(path, overlap)
    hover = float(np.sum(path.wp_hold_s)) - (0.0 if overlap is None else float(np.sum(overlap)))
    return float(np.sum(ds / v)) + hover + settle


def _hold_overlap_s(path: GuidancePath, config: GuidanceConfig) -> FloatArray:
    """(n,) hover time that overlaps the approach at each waypoint with a hover: ArduCopter
    starts a waypoint's hold once its S-curve has finished there and the vehicle is within
    WPNAV_RADIUS (AC_WPNav::advance_wp_target_along_track); the SITL, whose models fly to the
    point itself, once the vehicle is all but stopped there (sim.guidance.ARRIVE_M), so only
    the last half metre of braking counts towards the hold."""
    out = np.zeros(len(path.wp_ned))
    v = np.maximum(0.5 * (path.speed_m_s[:-1] + path.speed_m_s[1:]), config.creep_m_s)
    ds = np.diff(path.s_m)
    mid = 0.5 * (path.s_m[:-1] + path.s_m[1:])
    for k in np.flatnonzero(path.wp_hold_s > 0.0):
        s_k = path.wp_s_m[k]
        inside = (mid <= s_k) & (mid > s_k - min(float(path.wp_accept_m[k]), ARRIVE_M))
        out[k] = min(float(np.sum(ds[inside] / v[inside])), float(path.wp_hold_s[k]))
    return out


def _settling_stops(path: GuidancePath, overlap: FloatArray | None) -> float:
    """Stops that cost SETTLE_S_PER_STOP: all of them in the in-process simulation; in an
    ArduCopter mission (overlap given) those whose hold does not start inside the radius."""
    if overlap is None:
        return float(np.sum(path.wp_stop))
    return float(np.sum(path.wp_stop & (path.wp_hold_s <= 0.0)))


def battery_left_pct(airframe: Airframe, energy_used_wh: float) -> float:
    """State of charge (%) after using `energy_used_wh` from a full battery."""
    return 100.0 * max(airframe.battery_wh - energy_used_wh, 0.0) / airframe.battery_wh
