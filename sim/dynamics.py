"""The paper's 6-DoF quadrotor model (Section II-B), integrated with fixed-step RK4.

Frames: NED ground frame ("G"), body frame x forward, y right, z down; ZYX Euler angles.
Rotors: 1 front (+x_b), 2 right (+y_b), 3 back, 4 left; rotor i gives thrust T_i = K_T w_i^2
along -z_b and a yaw reaction torque (-1)^(i+1) K_q w_i^2. The control inputs are eqs (1)-(4):

    u1 = sum K_T w_i^2            u2 = l (F4 - F2)            (roll)
    u3 = l (F1 - F3)  (pitch)     u4 = sum (-1)^(i+1) K_q w_i^2 (yaw)

Translational dynamics: m dv/dt = R_b^G(phi, theta, psi) (0, 0, -u1) + m g e_D - K_d (v - v_wind),
i.e. the paper's linear drag taken relative to the air, so wind acts through drag.
Rotational dynamics (eq 5): J dw/dt = tau_m - tau_g - w x J w with the propeller gyroscopic
torque tau_g = w x h_r, h_r = (0, 0, -J_r sum (-1)^(i+1) w_i): the paper's expression with the
spin sense that matches the reaction torques of eq (4) (a rotor whose drag torque pushes the body
in +z spins about -z). Euler angles follow from p, q, r through the usual kinematic matrix.
Motors are not modelled (the paper's assumption): rotor speeds are held over each step.

`step(params, state, u, dt, wind_ned)` is pure; `rk4_inplace` is the in-place form the vehicle
loop uses (its inner stages get sin/cos of the Euler angles from the step's start by the angle
addition formulas with a short series for the small increment: exact to rounding, 4x fewer
trigonometric calls). The state layout is in `sim.state`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sim.state import (
    P_ARM,
    P_G,
    P_JR,
    P_JXX,
    P_JYY,
    P_JZZ,
    P_KDX,
    P_KDY,
    P_KDZ,
    P_KQ,
    P_KT,
    P_MASS,
    P_WMAX,
    P_WMIN,
    FloatArray,
)


@njit(cache=True, inline="always", error_model="numpy")
def _derivatives_trig(
    params: FloatArray,
    x: FloatArray,
    wind_ned: FloatArray,
    out: FloatArray,
    sphi: float,
    cphi: float,
    sth: float,
    cth: float,
    spsi: float,
    cpsi: float,
    inv: FloatArray,
) -> None:
    """The derivatives with the trigonometry given, and inv = (1/m, 1/Jx, 1/Jy, 1/Jz, Kq/Kt)."""
    jx = params[P_JXX]
    jy = params[P_JYY]
    jz = params[P_JZZ]
    kt = params[P_KT]
    arm = params[P_ARM]
    inv_m = inv[0]
    w1 = x[12]
    w2 = x[13]
    w3 = x[14]
    w4 = x[15]
    f1 = kt * w1 * w1
    f2 = kt * w2 * w2
    f3 = kt * w3 * w3
    f4 = kt * w4 * w4
    u1 = f1 + f2 + f3 + f4
    u2 = arm * (f4 - f2)
    u3 = arm * (f1 - f3)
    u4 = inv[4] * (f1 - f2 + f3 - f4)
    p = x[9]
    q = x[10]
    r = x[11]
    # Third column of R_b^G (ZYX): the body z axis in the ground frame.
    zx = cpsi * sth * cphi + spsi * sphi
    zy = spsi * sth * cphi - cpsi * sphi
    zz = cth * cphi
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (-u1 * zx - params[P_KDX] * (x[3] - wind_ned[0])) * inv_m
    out[4] = (-u1 * zy - params[P_KDY] * (x[4] - wind_ned[1])) * inv_m
    out[5] = (-u1 * zz - params[P_KDZ] * (x[5] - wind_ned[2])) * inv_m + params[P_G]
    sec = 1.0 / cth
    qr = q * sphi + r * cphi
    out[6] = p + qr * sth * sec
    out[7] = q * cphi - r * sphi
    out[8] = qr * sec
    jr_omega = params[P_JR] * (w1 - w2 + w3 - w4)
    # tau_g = w x (0, 0, -J_r Omega) = (-q J_r Omega, p J_r Omega, 0)
    out[9] = (u2 + q * jr_omega - q * r * (jz - jy)) * inv[1]
    out[10] = (u3 - p * jr_omega - r * p * (jx - jz)) * inv[2]
    out[11] = (u4 - p * q * (jy - jx)) * inv[3]


@njit(cache=True, inline="always", error_model="numpy")
def _inverses(params: FloatArray, inv: FloatArray) -> None:
    inv[0] = 1.0 / params[P_MASS]
    inv[1] = 1.0 / params[P_JXX]
    inv[2] = 1.0 / params[P_JYY]
    inv[3] = 1.0 / params[P_JZZ]
    inv[4] = params[P_KQ] / params[P_KT]


@njit(cache=True, error_model="numpy")
def derivatives(params: FloatArray, x: FloatArray, wind_ned: FloatArray, out: FloatArray) -> None:
    """Write d(state[:12])/dt into out[:12] for state `x` (16,) with rotor speeds x[12:16]."""
    inv = np.empty(5)
    _inverses(params, inv)
    _derivatives_trig(
        params,
        x,
        wind_ned,
        out,
        math.sin(x[6]),
        math.cos(x[6]),
        math.sin(x[7]),
        math.cos(x[7]),
        math.sin(x[8]),
        math.cos(x[8]),
        inv,
    )


@njit(cache=True, inline="always", error_model="numpy")
def _shifted(s0: float, c0: float, d: float) -> tuple[float, float]:
    """(sin, cos) of a + d from sin a, cos a for a small d (|d| < 0.01: exact to ~1e-16)."""
    d2 = d * d
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 / 120.0))
    cd = 1.0 - d2 * (0.5 - d2 / 24.0)
    return s0 * cd + c0 * sd, c0 * cd - s0 * sd


@njit(cache=True, inline="always", error_model="numpy")
def _stage(
    params: FloatArray, x: FloatArray, base: FloatArray, trig: FloatArray, wind: FloatArray,
    out: FloatArray,
) -> None:  # fmt: skip
    """Derivatives at a stage state x whose angles are close to base's (trig holds base's)."""
    d0 = x[6] - base[6]
    d1 = x[7] - base[7]
    d2 = x[8] - base[8]
    if abs(d0) < 0.01 and abs(d1) < 0.01 and abs(d2) < 0.01:
        sphi, cphi = _shifted(trig[0], trig[1], d0)
        sth, cth = _shifted(trig[2], trig[3], d1)
        spsi, cpsi = _shifted(trig[4], trig[5], d2)
        _derivatives_trig(params, x, wind, out, sphi, cphi, sth, cth, spsi, cpsi, trig[6:])
    else:
        _derivatives_trig(
            params, x, wind, out, math.sin(x[6]), math.cos(x[6]), math.sin(x[7]),
            math.cos(x[7]), math.sin(x[8]), math.cos(x[8]), trig[6:],
        )  # fmt: skip


@njit(cache=True, inline="always", error_model="numpy")
def rk4_inplace(
    params: FloatArray,
    x: FloatArray,
    rotor_rad_s: FloatArray,
    dt_s: float,
    wind_ned: FloatArray,
    scratch: FloatArray,
) -> None:
    """Advance `x` (16,) by one RK4 step of `dt_s` in place; `scratch` is a (6, 16) work array.

    Rotor commands are clipped to [w_min, w_max] (a command <= 0 stops the rotor: disarmed)
    and held over the step.
    """
    wmin = params[P_WMIN]
    wmax = params[P_WMAX]
    for i in range(4):
        w = rotor_rad_s[i]
        if w <= 0.0:
            x[12 + i] = 0.0
        else:
            x[12 + i] = wmin if w < wmin else (wmax if w > wmax else w)
    k1 = scratch[0]
    k2 = scratch[1]
    k3 = scratch[2]
    k4 = scratch[3]
    tmp = scratch[4]
    for i in range(12, 16):
        tmp[i] = x[i]
    trig = scratch[5]
    trig[0] = math.sin(x[6])
    trig[1] = math.cos(x[6])
    trig[2] = math.sin(x[7])
    trig[3] = math.cos(x[7])
    trig[4] = math.sin(x[8])
    trig[5] = math.cos(x[8])
    inv = trig[6:]
    _inverses(params, inv)
    _derivatives_trig(
        params, x, wind_ned, k1, trig[0], trig[1], trig[2], trig[3], trig[4], trig[5], inv
    )
    half = 0.5 * dt_s
    for i in range(12):
        tmp[i] = x[i] + half * k1[i]
    _stage(params, tmp, x, trig, wind_ned, k2)
    for i in range(12):
        tmp[i] = x[i] + half * k2[i]
    _stage(params, tmp, x, trig, wind_ned, k3)
    for i in range(12):
        tmp[i] = x[i] + dt_s * k3[i]
    _stage(params, tmp, x, trig, wind_ned, k4)
    sixth = dt_s * (1.0 / 6.0)
    for i in range(12):
        x[i] += sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


@njit(cache=True, error_model="numpy")
def step(
    params: FloatArray,
    state: FloatArray,
    u: FloatArray,
    dt_s: float,
    wind_ned: FloatArray,
) -> FloatArray:
    """Pure RK4 step: the state (16,) after `dt_s` seconds with rotor speeds `u` (4,) rad/s
    (clipped to the airframe's [w_min, w_max]; <= 0 stops a rotor) in wind `wind_ned` (3,) m/s."""
    x = state.copy()
    scratch = np.empty((6, 16))
    rk4_inplace(params, x, u, dt_s, wind_ned, scratch)
    return x


@njit(cache=True, error_model="numpy")
def control_inputs(params: FloatArray, rotor_rad_s: FloatArray) -> FloatArray:
    """Eqs (1)-(4): (u1 N, u2 N m, u3 N m, u4 N m) from rotor speeds (4,) rad/s."""
    kt = params[P_KT]
    f = kt * rotor_rad_s * rotor_rad_s
    out = np.empty(4)
    out[0] = f[0] + f[1] + f[2] + f[3]
    out[1] = params[P_ARM] * (f[3] - f[1])
    out[2] = params[P_ARM] * (f[0] - f[2])
    out[3] = (params[P_KQ] / kt) * (f[0] - f[1] + f[2] - f[3])
    return out
