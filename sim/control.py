"""The paper's cascaded PID controller (Section IV), compiled.

Loops, outermost first (attitude, rates and allocation every step; position and altitude at
the guidance rate, 200 Hz by default, as autopilots do):

1. **Position** (north/east): the position error and its rate (reference velocity minus vehicle
   velocity) are rotated about z by the yaw psi into the yaw-aligned body frame, where two PIDs
   give the wanted horizontal acceleration; it becomes a pitch/roll command
   (theta = -atan(a_x/g), phi = atan(a_y cos(theta)/g)) saturated at the tilt limit (25 deg in
   the paper). The integrators run only within 2 m and 1 m/s of the reference and stop while the
   command is saturated (anti-windup).
2. **Altitude**: a PID on the down error gives a vertical acceleration; gravity is fed forward and
   the total is divided by cos(phi) cos(theta) so that the vertical thrust component holds the
   weight at any tilt (the paper divides the error only; dividing the whole demand is what keeps
   the altitude on tilted flight, and is identical at hover). u1 is saturated to
   [4 K_T w_min^2, 4 K_T w_max^2].
3. **Attitude**: PIDs on roll, pitch and yaw errors give body-rate commands (p, q, r), limited.
4. **Rates**: a PD (derivative on the measured rate, no integral, as in the paper) gives angular
   accelerations, multiplied by the inertia to torques u2, u3, u4.
5. **Allocation** inverts eqs (1)-(4) to rotor speeds inside [w_min, w_max], giving up yaw first
   and then roll/pitch authority when the rotors saturate, never thrust.

Gains are expressed per unit mass/inertia (accelerations), so one set fits both airframes.
Optional heading control (the paper's proposal): the caller passes as yaw reference the bearing
to the next waypoint; see `sim.guidance`.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields

import numpy as np
from numba import njit

from sim.errors import SimulationError
from sim.state import (
    P_ARM,
    P_G,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_KQ,
    P_KT,
    P_MASS,
    P_WMAX,
    P_WMIN,
    FloatArray,
)

# Controller memory layout (float64 vector of N_MEM).
M_IN = 0  # position integrator, north (m s)
M_IE = 1
M_ID = 2
M_IPHI = 3
M_ITHETA = 4
M_IPSI = 5
M_PREV_P = 6
M_PREV_Q = 7
M_PREV_R = 8
M_HAS_PREV = 9
M_PHI_CMD = 10  # last commands, for logging
M_THETA_CMD = 11
M_PSI_CMD = 12
M_AD = 13  # vertical acceleration demand of the altitude loop (NED, m/s^2)
N_MEM = 14


@dataclass(frozen=True, slots=True, kw_only=True)
class Gains:
    """PID gains, per unit mass or inertia. Units: position kp 1/s^2, ki 1/s^3, kd 1/s, ..."""

    pos_kp: float = 2.5
    pos_ki: float = 0.6
    pos_kd: float = 3.0
    pos_i_max_m_s2: float = 2.0  # integrator contribution limit
    alt_kp: float = 4.0
    alt_ki: float = 0.6
    alt_kd: float = 4.0
    alt_i_max_m_s2: float = 3.0
    att_kp: float = 7.0  # rad/s per rad
    att_ki: float = 0.3
    att_i_max_rad_s: float = 0.3
    yaw_kp: float = 2.5
    yaw_ki: float = 0.05
    rate_kp: float = 25.0  # rad/s^2 per rad/s
    rate_kd: float = 0.02  # s
    yaw_rate_kp: float = 10.0
    max_rate_rad_s: float = 3.5
    max_yaw_rate_rad_s: float = 1.5
    max_tilt_deg: float = 25.0
    min_tilt_cos: float = 0.5  # floor of cos(phi)cos(theta) in the thrust correction

    def __post_init__(self) -> None:
        for field, value in zip(fields(self), astuple(self), strict=True):
            name = field.name
            if not (math.isfinite(value) and value >= 0.0):
                raise SimulationError(f"controller gain {name} must be a finite number >= 0")
        if not 0.0 < self.max_tilt_deg < 60.0:
            raise SimulationError("controller tilt limit must be in (0, 60) degrees")

    def as_array(self) -> FloatArray:
        """Packed (N_GAINS,) vector in field order, tilt limit in radians at index G_TILT."""
        values = np.array(astuple(self), dtype=np.float64)
        values[G_TILT] = math.radians(self.max_tilt_deg)
        return values


(
    G_POS_KP,
    G_POS_KI,
    G_POS_KD,
    G_POS_IMAX,
    G_ALT_KP,
    G_ALT_KI,
    G_ALT_KD,
    G_ALT_IMAX,
    G_ATT_KP,
    G_ATT_KI,
    G_ATT_IMAX,
    G_YAW_KP,
    G_YAW_KI,
    G_RATE_KP,
    G_RATE_KD,
    G_YAW_RATE_KP,
    G_MAX_RATE,
    G_MAX_YAW_RATE,
    G_TILT,
    G_MIN_COS,
) = range(20)
N_GAINS = 20


def gains_for(max_tilt_deg: float = 25.0) -> Gains:
    """The default gains with the given tilt limit."""
    return Gains(max_tilt_deg=max_tilt_deg)


@njit(cache=True, inline="always", error_model="numpy")
def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@njit(cache=True, inline="always", error_model="numpy")
def wrap_pi(angle: float) -> float:
    """Angle wrapped into [-pi, pi)."""
    if -math.pi <= angle < math.pi:
        return angle
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always", error_model="numpy")
def allocate(params: FloatArray, u: FloatArray, rotor_out: FloatArray) -> None:
    """Rotor speeds (4,) for wanted inputs `u` = (u1, u2, u3, u4), inside [w_min, w_max].

    Thrust has priority, then roll/pitch (scaled down together), then yaw. `u` is overwritten
    with the inputs actually produced (eqs 1-4 of the returned speeds).
    """
    kt = params[P_KT]
    inv_kt = 1.0 / kt
    arm = params[P_ARM]
    c = params[P_KQ] * inv_kt
    fmin = kt * params[P_WMIN] ** 2
    fmax = kt * params[P_WMAX] ** 2
    quarter = _clamp(u[0], 4.0 * fmin, 4.0 * fmax) * 0.25
    half_arm_inv = 0.5 / arm
    d0 = u[2] * half_arm_inv  # F1 = q + d0, F3 = q - d0
    d1 = -u[1] * half_arm_inv  # F2 = q + d1, F4 = q - d1
    ad0 = abs(d0)
    ad1 = abs(d1)
    # roll/pitch scale k: quarter +- k |d| must stay inside [fmin, fmax]
    k = 1.0
    dmax = max(ad0, ad1)
    room = min(fmax - quarter, quarter - fmin)
    if dmax > room:
        k = max(room / dmax, 0.0) if dmax > 0.0 else 0.0
    # yaw scale j: +y on rotors 1 and 3, -y on rotors 2 and 4
    y = u[3] / (4.0 * c)
    j = 1.0
    ay = abs(y)
    if ay > 0.0:
        if y > 0.0:
            room_y = min(fmax - quarter - k * ad0, quarter - k * ad1 - fmin)
        else:
            room_y = min(fmax - quarter - k * ad1, quarter - k * ad0 - fmin)
        if ay > room_y:
            j = max(room_y / ay, 0.0)
    f0 = _clamp(quarter + k * d0 + j * y, fmin, fmax)
    f1 = _clamp(quarter + k * d1 - j * y, fmin, fmax)
    f2 = _clamp(quarter - k * d0 + j * y, fmin, fmax)
    f3 = _clamp(quarter - k * d1 - j * y, fmin, fmax)
    rotor_out[0] = math.sqrt(f0 * inv_kt)
    rotor_out[1] = math.sqrt(f1 * inv_kt)
    rotor_out[2] = math.sqrt(f2 * inv_kt)
    rotor_out[3] = math.sqrt(f3 * inv_kt)
    u[0] = f0 + f1 + f2 + f3
    u[1] = arm * (f3 - f1)
    u[2] = arm * (f0 - f2)
    u[3] = c * (f0 - f1 + f2 - f3)


@njit(cache=True, inline="always", error_model="numpy")
def _outer(
    params: FloatArray,
    gains: FloatArray,
    mem: FloatArray,
    x: FloatArray,
    pos_ref_ned: FloatArray,
    vel_ref_ned: FloatArray,
    acc_ref_ned: FloatArray,
    dt_s: float,
) -> None:
    """Position and altitude loops: roll/pitch commands and the vertical acceleration demand
    into mem (M_PHI_CMD, M_THETA_CMD, M_AD)."""
    g = params[P_G]
    m = params[P_MASS]
    tilt = gains[G_TILT]
    psi = x[8]
    # --- position loop in the yaw-rotated frame ---
    en = pos_ref_ned[0] - x[0]
    ee = pos_ref_ned[1] - x[1]
    ed = pos_ref_ned[2] - x[2]
    evn = vel_ref_ned[0] - x[3]
    eve = vel_ref_ned[1] - x[4]
    evd = vel_ref_ned[2] - x[5]
    cpsi = math.cos(psi)
    spsi = math.sin(psi)
    ki = gains[G_POS_KI]
    imax = gains[G_POS_IMAX]
    ex_b = cpsi * en + spsi * ee
    ey_b = -spsi * en + cpsi * ee
    evx_b = cpsi * evn + spsi * eve
    evy_b = -spsi * evn + cpsi * eve
    ix_b = cpsi * mem[M_IN] + spsi * mem[M_IE]
    iy_b = -spsi * mem[M_IN] + cpsi * mem[M_IE]
    afx_b = cpsi * acc_ref_ned[0] + spsi * acc_ref_ned[1]
    afy_b = -spsi * acc_ref_ned[0] + cpsi * acc_ref_ned[1]
    ax = gains[G_POS_KP] * ex_b + _clamp(ki * ix_b, -imax, imax) + gains[G_POS_KD] * evx_b + afx_b
    ay = gains[G_POS_KP] * ey_b + _clamp(ki * iy_b, -imax, imax) + gains[G_POS_KD] * evy_b + afy_b
    theta_raw = math.atan2(-ax, g)
    theta_cmd = _clamp(theta_raw, -tilt, tilt)
    phi_raw = math.atan2(ay * math.cos(theta_cmd), g)
    phi_cmd = _clamp(phi_raw, -tilt, tilt)
    # integrate only unsaturated and near the reference (an integrator zone: large steps would
    # charge it and leave a slow tail after the overshoot)
    near = en * en + ee * ee < 4.0 and evn * evn + eve * eve < 1.0
    if near and theta_cmd == theta_raw and phi_cmd == phi_raw:
        mem[M_IN] += en * dt_s
        mem[M_IE] += ee * dt_s
        if ki > 0.0:  # keep the integrator inside what it may contribute
            lim = imax / ki
            mem[M_IN] = _clamp(mem[M_IN], -lim, lim)
            mem[M_IE] = _clamp(mem[M_IE], -lim, lim)
    # --- altitude loop: PID + gravity feed-forward (applied by the caller with the tilt) ---
    ki_z = gains[G_ALT_KI]
    imax_z = gains[G_ALT_IMAX]
    ad = gains[G_ALT_KP] * ed + _clamp(ki_z * mem[M_ID], -imax_z, imax_z) + gains[G_ALT_KD] * evd
    ad += acc_ref_ned[2]
    cos_tilt = max(math.cos(x[6]) * math.cos(x[7]), gains[G_MIN_COS])
    u1 = m * (g - ad) / cos_tilt
    kt = params[P_KT]
    if 4.0 * kt * params[P_WMIN] ** 2 < u1 < 4.0 * kt * params[P_WMAX] ** 2:
        mem[M_ID] += ed * dt_s
        if ki_z > 0.0:
            lim_z = imax_z / ki_z
            mem[M_ID] = _clamp(mem[M_ID], -lim_z, lim_z)
    mem[M_PHI_CMD] = phi_cmd
    mem[M_THETA_CMD] = theta_cmd
    mem[M_AD] = ad


@njit(cache=True, inline="always", error_model="numpy")
def control(
    params: FloatArray,
    gains: FloatArray,
    mem: FloatArray,
    x: FloatArray,
    pos_ref_ned: FloatArray,
    vel_ref_ned: FloatArray,
    acc_ref_ned: FloatArray,
    yaw_ref_rad: float,
    dt_s: float,
    rotor_out: FloatArray,
    u_out: FloatArray,
    outer: bool,
    outer_dt_s: float,
) -> None:
    """One controller update: rotor speed commands into `rotor_out` (4,), the produced inputs
    (u1..u4) into `u_out` (4,). `mem` (N_MEM,) holds integrators and the previous rates.
    The reference is a position, its velocity and its acceleration (feed-forward), NED.
    The position and altitude loops run when `outer` is true (with time step outer_dt_s);
    in between their last roll/pitch commands and vertical demand are held."""
    g = params[P_G]
    m = params[P_MASS]
    phi = x[6]
    theta = x[7]
    psi = x[8]
    if outer:
        _outer(params, gains, mem, x, pos_ref_ned, vel_ref_ned, acc_ref_ned, outer_dt_s)
    phi_cmd = mem[M_PHI_CMD]
    theta_cmd = mem[M_THETA_CMD]
    # thrust: gravity feed-forward plus the altitude PID, tilt-corrected at the inner rate
    cos_tilt = max(math.cos(phi) * math.cos(theta), gains[G_MIN_COS])
    kt = params[P_KT]
    u1 = _clamp(m * (g - mem[M_AD]) / cos_tilt, 4.0 * kt * params[P_WMIN] ** 2,
                4.0 * kt * params[P_WMAX] ** 2)  # fmt: skip
    # --- attitude loop ---
    e_phi = phi_cmd - phi
    e_theta = theta_cmd - theta
    e_psi = wrap_pi(yaw_ref_rad - psi)
    ia = gains[G_ATT_IMAX]
    # the attitude integrators only trim small steady errors (within ~2 deg): integrating the
    # lag behind a ramping command would overshoot it, past the tilt limit
    if abs(e_phi) < 0.035:
        mem[M_IPHI] = _clamp(mem[M_IPHI] + e_phi * dt_s, -1.0, 1.0)
    if abs(e_theta) < 0.035:
        mem[M_ITHETA] = _clamp(mem[M_ITHETA] + e_theta * dt_s, -1.0, 1.0)
    if abs(e_psi) < 0.035:
        mem[M_IPSI] = _clamp(mem[M_IPSI] + e_psi * dt_s, -1.0, 1.0)
    rmax = gains[G_MAX_RATE]
    ymax = gains[G_MAX_YAW_RATE]
    p_cmd = gains[G_ATT_KP] * e_phi + _clamp(gains[G_ATT_KI] * mem[M_IPHI], -ia, ia)
    q_cmd = gains[G_ATT_KP] * e_theta + _clamp(gains[G_ATT_KI] * mem[M_ITHETA], -ia, ia)
    r_cmd = gains[G_YAW_KP] * e_psi + _clamp(gains[G_YAW_KI] * mem[M_IPSI], -ia, ia)
    p_cmd = _clamp(p_cmd, -rmax, rmax)
    q_cmd = _clamp(q_cmd, -rmax, rmax)
    r_cmd = _clamp(r_cmd, -ymax, ymax)
    # --- rate loop: PD with the derivative on the measurement ---
    p = x[9]
    q = x[10]
    r = x[11]
    if mem[M_HAS_PREV] > 0.0:
        inv_dt = 1.0 / dt_s
        dp = (p - mem[M_PREV_P]) * inv_dt
        dq = (q - mem[M_PREV_Q]) * inv_dt
        dr = (r - mem[M_PREV_R]) * inv_dt
    else:
        dp = 0.0
        dq = 0.0
        dr = 0.0
    mem[M_PREV_P] = p
    mem[M_PREV_Q] = q
    mem[M_PREV_R] = r
    mem[M_HAS_PREV] = 1.0
    kd = gains[G_RATE_KD]
    u_out[0] = u1
    u_out[1] = params[P_JXX] * (gains[G_RATE_KP] * (p_cmd - p) - kd * dp)
    u_out[2] = params[P_JYY] * (gains[G_RATE_KP] * (q_cmd - q) - kd * dq)
    u_out[3] = params[P_JZZ] * (gains[G_YAW_RATE_KP] * (r_cmd - r) - kd * dr)
    mem[M_PSI_CMD] = yaw_ref_rad
    allocate(params, u_out, rotor_out)


def input_limits(params: FloatArray) -> tuple[float, float, float, float]:
    """(u1_min, u1_max, |u2|,|u3| max, |u4| max) reachable inside [w_min, w_max]."""
    kt = params[P_KT]
    fmin = kt * params[P_WMIN] ** 2
    fmax = kt * params[P_WMAX] ** 2
    u_rp = params[P_ARM] * (fmax - fmin)
    u_yaw = 2.0 * params[P_KQ] / kt * (fmax - fmin)
    return 4.0 * fmin, 4.0 * fmax, u_rp, u_yaw
