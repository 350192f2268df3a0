"""The 6-DoF model against an independent numpy/scipy implementation and physical checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from sim.dynamics import control_inputs, derivatives, step
from sim.params import Q4T, SPRAYER_25KG, Airframe, dynamics_params
from sim.state import GRAVITY_M_S2


def reference_derivatives(
    af: Airframe, tank_l: float, x: np.ndarray, wind: np.ndarray
) -> np.ndarray:
    """The paper's equations written out with scipy rotations and numpy cross products."""
    m = af.mass_kg(tank_l)
    j = np.diag(af.inertia_kg_m2(tank_l))
    w = x[12:16]
    f = af.k_thrust_n_s2 * w**2
    u1 = f.sum()
    tau = np.array(
        [
            af.arm_m * (f[3] - f[1]),
            af.arm_m * (f[0] - f[2]),
            af.k_torque_n_m_s2 * np.dot([1, -1, 1, -1], w**2),
        ]
    )
    phi, theta, psi = x[6:9]
    r_bg = Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()
    force = r_bg @ np.array([0.0, 0.0, -u1]) + np.array([0, 0, m * GRAVITY_M_S2])
    force -= np.array(af.drag_n_s_m) * (x[3:6] - wind)
    omega = x[9:12]
    h_r = np.array([0.0, 0.0, -af.rotor_inertia_kg_m2 * np.dot([1, -1, 1, -1], w)])
    omega_dot = np.linalg.solve(j, tau - np.cross(omega, h_r) - np.cross(omega, j @ omega))
    kin = np.array(
        [
            [1, math.sin(phi) * math.tan(theta), math.cos(phi) * math.tan(theta)],
            [0, math.cos(phi), -math.sin(phi)],
            [0, math.sin(phi) / math.cos(theta), math.cos(phi) / math.cos(theta)],
        ]
    )
    return np.concatenate([x[3:6], force / m, kin @ omega, omega_dot])


finite = st.floats(-3.0, 3.0)


@settings(max_examples=60, deadline=None)
@given(
    pos=st.lists(st.floats(-50, 50), min_size=3, max_size=3),
    vel=st.lists(st.floats(-10, 10), min_size=3, max_size=3),
    angles=st.tuples(st.floats(-1.2, 1.2), st.floats(-1.2, 1.2), st.floats(-3.1, 3.1)),
    rates=st.lists(finite, min_size=3, max_size=3),
    rotors=st.lists(st.floats(60.0, 520.0), min_size=4, max_size=4),
    wind=st.lists(st.floats(-8, 8), min_size=3, max_size=3),
    tank=st.floats(0.0, 10.0),
)
def test_derivatives_match_independent_model(pos, vel, angles, rates, rotors, wind, tank) -> None:
    x = np.array([*pos, *vel, *angles, *rates, *rotors], dtype=np.float64)
    w = np.array(wind)
    out = np.zeros(12)
    derivatives(dynamics_params(SPRAYER_25KG, tank), x, w, out)
    expected = reference_derivatives(SPRAYER_25KG, tank, x, w)
    np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("airframe", "tank"), [(Q4T, 0.0), (SPRAYER_25KG, 10.0), (SPRAYER_25KG, 0.0)]
)
def test_hover_equilibrium(airframe: Airframe, tank: float) -> None:
    w_hover = math.sqrt(airframe.mass_kg(tank) * GRAVITY_M_S2 / (4 * airframe.k_thrust_n_s2))
    assert w_hover == pytest.approx(airframe.hover_rotor_rad_s(tank))
    params = dynamics_params(airframe, tank)
    x = np.zeros(16)
    x[2] = -10.0
    x[12:16] = w_hover
    u = np.full(4, w_hover)
    for _ in range(2000):
        x = step(params, x, u, 0.001, np.zeros(3))
    np.testing.assert_allclose(x[:12], [0, 0, -10.0] + [0.0] * 9, atol=1e-9)
    # 1 % more speed on every rotor climbs; 1 % less sinks
    up = step(params, x, u * 1.01, 0.01, np.zeros(3))
    down = step(params, x, u * 0.99, 0.01, np.zeros(3))
    assert up[5] < 0.0 < down[5]


def test_inputs_follow_equations_1_to_4_and_rotor_layout() -> None:
    params = dynamics_params(Q4T, 0.0)
    w_h = Q4T.hover_rotor_rad_s(0.0)
    base = np.full(4, w_h)
    u = control_inputs(params, base)
    assert u[0] == pytest.approx(4 * Q4T.k_thrust_n_s2 * w_h**2)
    assert u[1:] == pytest.approx([0.0, 0.0, 0.0], abs=1e-12)
    x = np.zeros(16)
    x[2] = -10.0
    for rotor, axis, sign in [
        (0, 10, +1),
        (2, 10, -1),
        (3, 9, +1),
        (1, 9, -1),
        (0, 11, +1),
        (1, 11, -1),
    ]:
        w = base.copy()
        w[rotor] *= 1.05
        nxt = step(params, x, w, 0.01, np.zeros(3))
        # front rotor faster pitches the nose up (q > 0), left rotor faster rolls right (p > 0),
        # rotors 1 and 3 give positive yaw torque, 2 and 4 negative (eq 4)
        assert np.sign(nxt[axis]) == sign, (rotor, axis)


def test_free_fall_and_terminal_velocity() -> None:
    params = dynamics_params(Q4T, 0.0)
    x = np.zeros(16)
    x[2] = -1000.0
    x = step(params, x, np.zeros(4), 0.001, np.zeros(3))
    assert x[5] == pytest.approx(GRAVITY_M_S2 * 0.001, rel=1e-3)
    for _ in range(200):
        x = step(params, x, np.zeros(4), 0.5, np.zeros(3))
    terminal = Q4T.mass_kg(0) * GRAVITY_M_S2 / Q4T.drag_n_s_m[2]
    assert x[5] == pytest.approx(terminal, rel=1e-3)


def test_wind_acts_through_drag() -> None:
    params = dynamics_params(Q4T, 0.0)
    x = np.zeros(16)
    x[2] = -10.0
    x[12:16] = Q4T.hover_rotor_rad_s(0.0)
    wind = np.array([0.0, 6.0, 0.0])  # air moving east
    nxt = step(params, x, x[12:16].copy(), 0.001, wind)
    accel = (nxt[4] - x[4]) / 0.001
    assert accel == pytest.approx(Q4T.drag_n_s_m[1] * 6.0 / Q4T.mass_kg(0), rel=1e-3)
    moving = x.copy()
    moving[4] = 6.0  # flying with the air: no drag
    nxt = step(params, moving, x[12:16].copy(), 0.001, wind)
    assert nxt[4] == pytest.approx(6.0, abs=1e-9)


def test_rk4_is_fourth_order_and_pure() -> None:
    params = dynamics_params(SPRAYER_25KG, 5.0)
    x0 = np.zeros(16)
    x0[6:12] = [0.3, -0.2, 0.5, 1.0, -0.7, 0.4]
    x0[12:16] = [300.0, 320.0, 340.0, 310.0]
    frozen = x0.copy()
    u = x0[12:16].copy()

    def integrate(dt: float, t: float = 0.4) -> np.ndarray:
        x = x0.copy()
        for _ in range(round(t / dt)):
            x = step(params, x, u, dt, np.zeros(3))
        return x

    fine = integrate(0.0005)
    e1 = np.abs(integrate(0.02) - fine).max()
    e2 = np.abs(integrate(0.01) - fine).max()
    assert 10.0 < e1 / e2 < 22.0
    np.testing.assert_array_equal(x0, frozen)


def test_rotor_commands_are_clipped_and_zero_stops() -> None:
    params = dynamics_params(Q4T, 0.0)
    x = step(params, np.zeros(16), np.array([1e4, 1.0, 0.0, -5.0]), 0.001, np.zeros(3))
    assert list(x[12:16]) == [Q4T.rotor_max_rad_s, Q4T.rotor_min_rad_s, 0.0, 0.0]
