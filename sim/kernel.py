"""The compiled inner loop: guidance -> control -> spray/mass -> energy -> RK4 -> contact checks.

`fly` runs n steps of dt without returning to Python; control and dynamics run every step,
guidance and the power evaluation every `CF_NAV_EVERY` steps (5 ms at 1 kHz: the reference moves
on with its velocity in between, and the power is held); `sim.vehicle.Vehicle` owns the arrays and
calls it from `advance`. Terrain is a regular ENU grid (the planner's Terrain arrays); obstacles
are the VoxelGrid's `solid` array. Array layouts are documented at the index constants below and
in sim.state, sim.control and sim.guidance.

Numba's on-disk cache keys `fly` on this file's contents only, yet `fly` inlines code from
sim/dynamics.py, control.py, guidance.py, energy.py and state.py: at import this module keeps a
digest of those beside the cache and flushes `fly`'s cache entries when it changes, so an edited
controller never runs from a stale cache.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
import numpy.typing as npt
from numba import njit

from sim.control import M_PHI_CMD, M_PSI_CMD, M_THETA_CMD, control
from sim.dynamics import rk4_inplace
from sim.energy import electrical_power_w
from sim.guidance import GS_K, GS_PHASE, PHASE_DONE, PHASE_FOLLOW, reference_update
from sim.state import P_JXX, P_JYY, P_JZZ, P_MASS, FloatArray

# Vehicle scalars (float64 vector).
VS_T = 0  # simulation time (s)
VS_ENERGY_J = 1
VS_TANK_L = 2
VS_ARMED = 3
VS_ON_GROUND = 4
VS_MODE = 5  # MODE_HOLD or MODE_PATH
VS_YAW_REF = 6  # rad
VS_SPRAY_MANUAL_L_S = 7  # pump rate asked by set_spray (0: off)
VS_STATUS = 8  # STATUS_* below
VS_DIST_M = 9  # distance flown (airborne)
VS_TOUCHDOWN = 10  # 1 once a landing path has touched down (and disarmed)
VS_T_TOUCHDOWN = 11
VS_PUMP_L_S = 12  # pump rate now
VS_SPRAYED_L = 13
VS_HOLD_N = 14  # hold point (NED), MODE_HOLD
VS_HOLD_E = 15
VS_HOLD_D = 16
VS_YAW_MODE = 17  # 0: fixed yaw_ref, 1: face the next waypoint
VS_MIN_AGL_M = 18  # lowest height above the terrain while airborne
VS_POWER_W = 19
N_VS = 20

MODE_HOLD = 0.0
MODE_PATH = 1.0

STATUS_OK = 0.0
STATUS_CRASH = 2.0
STATUS_NAN = 3.0
STATUS_FLYAWAY = 4.0

# Airframe mass model (float64 vector).
AF_DRY_KG = 0
AF_LIQUID_KG_L = 1
AF_JXX = 2
AF_JYY = 3
AF_JZZ = 4
AF_GYR2 = 5
N_AF = 6

# Run configuration (float64 vector).
CF_CREEP = 0
CF_LEASH = 1
CF_CRASH_SPEED = 2  # contact faster than this (m/s) is a crash
CF_CRASH_TILT = 3  # contact tilted more than this (rad) is a crash
CF_FLYAWAY_M = 4  # farther than this from the reference: fly-away
CF_NAV_EVERY = 5  # guidance (and energy integration) run every this many steps
N_CF = 6

# Log columns.
L_T = 0
L_POS = 1  # 1..3 NED
L_VEL = 4  # 4..6
L_EULER = 7  # 7..9
L_RATES = 10  # 10..12
L_ROTORS = 13  # 13..16
L_U = 17  # 17..20
L_REF = 21  # 21..23 NED
L_CMD = 24  # 24..26 phi_cmd, theta_cmd, psi_cmd
L_ENERGY_WH = 27
L_TANK_L = 28
L_WP = 29  # index of the next path waypoint
L_PHASE = 30
L_AGL = 31
L_PUMP = 32
L_POWER_W = 33
N_LOG = 34


@njit(cache=True, inline="always", error_model="numpy")
def ground_up_m(
    heights: FloatArray, x0: float, y0: float, cell: float, e: float, n: float
) -> float:
    """Bilinear ground height (ENU up) at east e, north n; NaN outside the grid or in holes."""
    ny, nx = heights.shape
    inv = 1.0 / cell
    fx = (e - x0) * inv
    fy = (n - y0) * inv
    if not (0.0 <= fx <= nx - 1 and 0.0 <= fy <= ny - 1):
        return math.nan
    i = min(int(fx), nx - 2) if nx > 1 else 0
    j = min(int(fy), ny - 2) if ny > 1 else 0
    if nx == 1 or ny == 1:
        return float(heights[j, i])
    tx = fx - i
    ty = fy - j
    h00 = heights[j, i]
    h10 = heights[j, i + 1]
    h01 = heights[j + 1, i]
    h11 = heights[j + 1, i + 1]
    return float((h00 * (1 - tx) + h10 * tx) * (1 - ty) + (h01 * (1 - tx) + h11 * tx) * ty)


@njit(cache=True, inline="always", error_model="numpy")
def _in_obstacle(
    solid: npt.NDArray[np.bool_],
    s_origin: FloatArray,
    voxel_m: float,
    heights: FloatArray,
    x0: float,
    y0: float,
    cell: float,
    e: float,
    n: float,
    up: float,
) -> bool:
    """True when (e, n, up) lies in a solid voxel that is not just ground (an obstacle)."""
    if solid.shape[0] == 0:
        return False
    i = int(math.floor((e - s_origin[0]) / voxel_m + 0.5))
    j = int(math.floor((n - s_origin[1]) / voxel_m + 0.5))
    k = int(math.floor((up - s_origin[2]) / voxel_m + 0.5))
    if i < 0 or j < 0 or k < 0 or i >= solid.shape[0] or j >= solid.shape[1]:
        return False
    if k >= solid.shape[2] or not solid[i, j, k]:
        return False
    # a solid voxel whose bottom is above the highest ground of its column holds an obstacle
    ce = s_origin[0] + i * voxel_m
    cn = s_origin[1] + j * voxel_m
    bottom = s_origin[2] + (k - 0.5) * voxel_m
    half = 0.5 * voxel_m
    top_ground = -math.inf
    for de in (-half, half):
        for dn in (-half, half):
            h = ground_up_m(heights, x0, y0, cell, ce + de, cn + dn)
            if math.isnan(h):
                return False  # beyond the DEM: the grid is solid there by convention
            top_ground = max(top_ground, h)
    return bool(bottom >= top_ground - 1e-6)


@njit(cache=True, error_model="numpy")
def fly(
    n_steps: int,
    dt_s: float,
    x: FloatArray,
    mem: FloatArray,
    gs: FloatArray,
    vs: FloatArray,
    af: FloatArray,
    params: FloatArray,
    gains: FloatArray,
    eparams: FloatArray,
    cf: FloatArray,
    points: FloatArray,
    s_m: FloatArray,
    speed_m_s: FloatArray,
    wp_ned: FloatArray,
    wp_s_m: FloatArray,
    wp_accept_m: FloatArray,
    wp_hold_s: FloatArray,
    wp_spray_l_s: FloatArray,
    wp_stop: npt.NDArray[np.bool_],
    wp_next_stop: npt.NDArray[np.int64],
    wp_min_dist_m: FloatArray,
    lands: bool,
    heights: FloatArray,
    tx0: float,
    ty0: float,
    tcell: float,
    solid: npt.NDArray[np.bool_],
    s_origin: FloatArray,
    voxel_m: float,
    wind_table: FloatArray,
    wind_dt_s: float,
    log: FloatArray,
    log_every: int,
) -> tuple[int, int]:
    """Run up to n_steps; returns (steps done, log rows written). Stops early on a crash, NaN
    or fly-away (vs[VS_STATUS] set). Wind row i of wind_table applies at vs[VS_T] + i*wind_dt_s
    (linear interpolation)."""
    pos_ref = np.empty(3)
    vel_ref = np.zeros(3)
    acc_ref = np.zeros(3)
    rotor = np.zeros(4)
    u = np.zeros(4)
    wind = np.zeros(3)
    scratch = np.empty((6, 16))
    t_start = vs[VS_T]
    n_wind = wind_table.shape[0]
    rows = 0
    crash_tilt_cos = math.cos(cf[CF_CRASH_TILT])
    flyaway2 = cf[CF_FLYAWAY_M] ** 2
    nav_every = max(int(cf[CF_NAV_EVERY]), 1)
    nav_dt = nav_every * dt_s
    done = 0
    guided_pump = 0.0
    power = 0.0
    was_flying = False
    inv_wind_dt = 1.0 / wind_dt_s
    nav_count = 0
    log_count = 0
    for it in range(n_steps):
        nav_tick = nav_count == 0
        nav_count += 1
        if nav_count == nav_every:
            nav_count = 0
        # wind at this instant
        fw = (vs[VS_T] - t_start) * inv_wind_dt
        iw = int(fw)
        if iw >= n_wind - 1:
            for c in range(3):
                wind[c] = wind_table[n_wind - 1, c]
        else:
            tw = fw - iw
            for c in range(3):
                wind[c] = wind_table[iw, c] * (1.0 - tw) + wind_table[iw + 1, c] * tw
        if vs[VS_ARMED] > 0.0:
            if vs[VS_MODE] == MODE_PATH and not nav_tick:
                for c in range(3):  # between guidance updates the reference moves on
                    pos_ref[c] += vel_ref[c] * dt_s
            elif vs[VS_MODE] == MODE_PATH:
                guided_pump = reference_update(
                    points, s_m, speed_m_s, wp_ned, wp_s_m, wp_accept_m, wp_hold_s,
                    wp_spray_l_s, wp_stop, wp_next_stop, wp_min_dist_m, gs, x,
                    nav_dt, cf[CF_CREEP], cf[CF_LEASH], pos_ref, vel_ref, acc_ref,
                )  # fmt: skip
                # the reference was advanced to the end of this guidance period: start it
                # where it was at the beginning and let it move on step by step
                for c in range(3):
                    pos_ref[c] -= vel_ref[c] * (nav_dt - dt_s)
                if vs[VS_YAW_MODE] > 0.0 and gs[GS_PHASE] == PHASE_FOLLOW:
                    k = int(gs[GS_K])
                    dn = wp_ned[k, 0] - x[0]
                    de = wp_ned[k, 1] - x[1]
                    if dn * dn + de * de > 4.0:
                        vs[VS_YAW_REF] = math.atan2(de, dn)
            else:
                pos_ref[0] = vs[VS_HOLD_N]
                pos_ref[1] = vs[VS_HOLD_E]
                pos_ref[2] = vs[VS_HOLD_D]
                vel_ref[:] = 0.0
                acc_ref[:] = 0.0
            idle = vs[VS_ON_GROUND] > 0.0 and pos_ref[2] > x[2] - 0.2
            if idle:
                for i in range(4):
                    rotor[i] = 1e-9  # clipped to w_min: armed idle on the ground
                mem[:6] = 0.0
                u[:] = 0.0
                was_flying = False
            else:
                control(
                    params, gains, mem, x, pos_ref, vel_ref, acc_ref, vs[VS_YAW_REF], dt_s, rotor,
                    u, nav_tick or not was_flying, nav_dt if was_flying else dt_s,
                )  # fmt: skip
                was_flying = True
        else:
            rotor[:] = 0.0
            u[:] = 0.0
            guided_pump = 0.0
            was_flying = False
            for c in range(3):
                pos_ref[c] = x[c]
        # spraying drains the tank: mass and inertia follow
        pump = vs[VS_SPRAY_MANUAL_L_S] if vs[VS_SPRAY_MANUAL_L_S] > guided_pump else guided_pump
        if vs[VS_TANK_L] <= 0.0:
            pump = 0.0
        vs[VS_PUMP_L_S] = pump
        if pump > 0.0:
            drained = min(pump * dt_s, vs[VS_TANK_L])
            vs[VS_TANK_L] -= drained
            vs[VS_SPRAYED_L] += drained
            liquid = af[AF_LIQUID_KG_L] * vs[VS_TANK_L]
            params[P_MASS] = af[AF_DRY_KG] + liquid
            params[P_JXX] = af[AF_JXX] + liquid * af[AF_GYR2]
            params[P_JYY] = af[AF_JYY] + liquid * af[AF_GYR2]
            params[P_JZZ] = af[AF_JZZ] + liquid * af[AF_GYR2]
        rk4_inplace(params, x, rotor, dt_s, wind, scratch)
        if x[8] >= math.pi:  # keep the heading in [-pi, pi)
            x[8] -= 2.0 * math.pi
        elif x[8] < -math.pi:
            x[8] += 2.0 * math.pi
        if vs[VS_ARMED] > 0.0:
            if nav_tick:
                power = electrical_power_w(eparams, params, x, wind, pump > 0.0)
            vs[VS_POWER_W] = power
            vs[VS_ENERGY_J] += power * dt_s
        else:
            vs[VS_POWER_W] = 0.0
        vs[VS_T] += dt_s
        done = it + 1
        total = 0.0
        for c in range(16):
            total += x[c]
        if not math.isfinite(total):  # NaN and infinities propagate into the sum
            vs[VS_STATUS] = STATUS_NAN
            break
        # terrain contact
        h = ground_up_m(heights, tx0, ty0, tcell, x[1], x[0])
        agl = -x[2] - h
        if not math.isnan(h) and agl <= 0.0:
            if vs[VS_ON_GROUND] == 0.0:
                speed = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2)
                tilt_cos = math.cos(x[6]) * math.cos(x[7])
                if speed > cf[CF_CRASH_SPEED] or tilt_cos < crash_tilt_cos:
                    vs[VS_STATUS] = STATUS_CRASH
                    break
            x[2] = -h
            if x[5] > 0.0:
                x[5] = 0.0
            x[3] = 0.0
            x[4] = 0.0
            x[6] = 0.0
            x[7] = 0.0
            x[9] = 0.0
            x[10] = 0.0
            x[11] = 0.0
            vs[VS_ON_GROUND] = 1.0
            agl = 0.0
            if (
                lands
                and vs[VS_ARMED] > 0.0
                and vs[VS_MODE] == MODE_PATH
                and int(gs[GS_K]) == wp_ned.shape[0] - 1
            ):
                vs[VS_ARMED] = 0.0
                vs[VS_TOUCHDOWN] = 1.0
                vs[VS_T_TOUCHDOWN] = vs[VS_T]
                gs[GS_PHASE] = PHASE_DONE
        else:
            vs[VS_ON_GROUND] = 0.0
            speed = math.sqrt(x[3] ** 2 + x[4] ** 2 + x[5] ** 2)
            vs[VS_DIST_M] += speed * dt_s
            if agl < vs[VS_MIN_AGL_M]:
                vs[VS_MIN_AGL_M] = agl
        if _in_obstacle(solid, s_origin, voxel_m, heights, tx0, ty0, tcell, x[1], x[0], -x[2]):
            vs[VS_STATUS] = STATUS_CRASH
            break
        if vs[VS_ARMED] > 0.0:
            dref2 = (x[0] - pos_ref[0]) ** 2 + (x[1] - pos_ref[1]) ** 2 + (x[2] - pos_ref[2]) ** 2
            if dref2 > flyaway2:
                vs[VS_STATUS] = STATUS_FLYAWAY
                break
        log_count += 1
        if log_every > 0 and log_count >= log_every and rows < log.shape[0]:
            log_count = 0
            row = log[rows]
            row[L_T] = vs[VS_T]
            for c in range(16):
                row[L_POS + c] = x[c]
            for c in range(4):
                row[L_U + c] = u[c]
            for c in range(3):
                row[L_REF + c] = pos_ref[c]
            row[L_CMD] = mem[M_PHI_CMD]
            row[L_CMD + 1] = mem[M_THETA_CMD]
            row[L_CMD + 2] = mem[M_PSI_CMD]
            row[L_ENERGY_WH] = vs[VS_ENERGY_J] / 3600.0
            row[L_TANK_L] = vs[VS_TANK_L]
            row[L_WP] = gs[GS_K]
            row[L_PHASE] = gs[GS_PHASE]
            row[L_AGL] = agl
            row[L_PUMP] = pump
            row[L_POWER_W] = vs[VS_POWER_W]
            rows += 1
    return done, rows


_INLINED = ("dynamics.py", "control.py", "guidance.py", "energy.py", "state.py")


def _flush_stale_cache() -> None:
    """Drop fly's cached machine code when a module it inlines has changed (see the docstring)."""
    cache = getattr(fly, "_cache", None)
    cache_path = getattr(cache, "_cache_path", None)
    if cache is None or cache_path is None:
        return
    here = Path(__file__).parent
    digest = hashlib.sha256()
    try:
        for name in _INLINED:
            digest.update((here / name).read_bytes())
        stamp = Path(cache_path) / "kernel.fly.deps"
        new = digest.hexdigest()
        if not stamp.exists() or stamp.read_text(encoding="ascii") != new:
            cache.flush()
            stamp.write_text(new, encoding="ascii")
    except OSError:  # a read-only install cannot have been edited either
        pass


_flush_stale_cache()
