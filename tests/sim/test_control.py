"""The cascaded PID controller: saturation properties, allocation, gains validation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.control import (
    M_PHI_CMD,
    M_THETA_CMD,
    N_MEM,
    Gains,
    allocate,
    control,
    gains_for,
    input_limits,
)
from sim.dynamics import control_inputs
from sim.errors import SimulationError
from sim.params import Q4T, SPRAYER_25KG, dynamics_params

AIRFRAMES = {"q4t": Q4T, "sprayer": SPRAYER_25KG}
vec3 = st.lists(st.floats(-200.0, 200.0), min_size=3, max_size=3)


@settings(max_examples=200, deadline=None)
@given(
    name=st.sampled_from(sorted(AIRFRAMES)),
    tank=st.floats(0.0, 1.0),
    pos=vec3,
    vel=st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3),
    angles=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.14, 3.14)),
    rates=st.lists(st.floats(-6.0, 6.0), min_size=3, max_size=3),
    ref=vec3,
    vel_ref=st.lists(st.floats(-15.0, 15.0), min_size=3, max_size=3),
    acc_ref=st.lists(st.floats(-5.0, 5.0), min_size=3, max_size=3),
    yaw_ref=st.floats(-10.0, 10.0),
    steps=st.integers(1, 30),
)
def test_controller_output_stays_within_saturation(
    name, tank, pos, vel, angles, rates, ref, vel_ref, acc_ref, yaw_ref, steps
) -> None:
    af = AIRFRAMES[name]
    params = dynamics_params(af, tank * af.tank_capacity_l)
    gains = gains_for(af.max_tilt_deg).as_array()
    mem = np.zeros(N_MEM)
    x = np.array([*pos, *vel, *angles, *rates, 0, 0, 0, 0], dtype=np.float64)
    rotor = np.zeros(4)
    u = np.zeros(4)
    u1_min, u1_max, u_rp, u_yaw = input_limits(params)
    tilt = math.radians(af.max_tilt_deg)
    for _ in range(steps):  # repeated calls exercise the integrators and the rate derivative
        control(params, gains, mem, x, np.array(ref), np.array(vel_ref), np.array(acc_ref),
                yaw_ref, 0.001, rotor, u, True, 0.001)  # fmt: skip
        assert np.all(rotor >= af.rotor_min_rad_s - 1e-9)
        assert np.all(rotor <= af.rotor_max_rad_s + 1e-9)
        assert u1_min - 1e-6 <= u[0] <= u1_max + 1e-6
        assert abs(u[1]) <= u_rp + 1e-6 and abs(u[2]) <= u_rp + 1e-6
        assert abs(u[3]) <= u_yaw + 1e-6
        np.testing.assert_allclose(u, control_inputs(params, rotor), rtol=1e-9, atol=1e-9)
        assert abs(mem[M_PHI_CMD]) <= tilt + 1e-12
        assert abs(mem[M_THETA_CMD]) <= tilt + 1e-12
        x[9:12] *= 0.9


def test_allocation_is_exact_when_feasible() -> None:
    params = dynamics_params(Q4T, 0.0)
    hover = Q4T.weight_n(0.0)
    wanted = np.array([hover, 0.3, -0.2, 0.02])
    u = wanted.copy()
    rotor = np.zeros(4)
    allocate(params, u, rotor)
    np.testing.assert_allclose(u, wanted, rtol=1e-12)
    np.testing.assert_allclose(control_inputs(params, rotor), wanted, rtol=1e-12)


def test_allocation_gives_up_yaw_before_thrust_and_tilt() -> None:
    params = dynamics_params(Q4T, 0.0)
    hover = Q4T.weight_n(0.0)
    u = np.array([hover, 1.0, 0.0, 50.0])  # impossible yaw torque
    rotor = np.zeros(4)
    allocate(params, u, rotor)
    assert u[0] == pytest.approx(hover)
    assert u[1] == pytest.approx(1.0)
    assert 0.0 < u[3] < 50.0
    u = np.array([4 * hover, 100.0, 0.0, 0.0])  # saturating roll at high thrust
    allocate(params, u, rotor)
    u1_min, u1_max, u_rp, _ = input_limits(params)
    assert u[0] == pytest.approx(min(4 * hover, u1_max))
    assert 0.0 <= u[1] <= u_rp


def test_gains_are_validated_and_packed() -> None:
    g = Gains(max_tilt_deg=20.0)
    assert g.as_array()[18] == pytest.approx(math.radians(20.0))
    with pytest.raises(SimulationError):
        Gains(pos_kp=-1.0)
    with pytest.raises(SimulationError):
        Gains(max_tilt_deg=80.0)
    with pytest.raises(SimulationError):
        Gains(alt_kd=float("nan"))
