"""The steppable Vehicle: hover, position steps under the tilt limit, landing, spraying, faults."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.errors import SimulationError
from sim.kernel import L_EULER, L_ROTORS
from sim.params import Q4T, SPRAYER_25KG, Airframe
from sim.vehicle import ExitStatus, Vehicle, make_vehicle
from sim.wind import ConstantWind


def hovering(airframe: Airframe, alt_m: float = 10.0, **kw: object) -> Vehicle:
    v = Vehicle(airframe, **kw)  # type: ignore[arg-type]
    v.arm()
    v.set_position_target((0.0, 0.0, alt_m), speed_m_s=3.0)
    v.advance(15.0)
    return v


@pytest.mark.parametrize("airframe", [Q4T, SPRAYER_25KG])
def test_takeoff_and_hover_at_the_hover_rotor_speed(airframe: Airframe) -> None:
    v = hovering(airframe)
    assert not v.landed and v.armed and v.exit_status is None
    np.testing.assert_allclose(v.pos_enu, [0, 0, 10.0], atol=0.02)
    np.testing.assert_allclose(v.vel_enu, 0.0, atol=0.01)
    w_hover = airframe.hover_rotor_rad_s(v.tank_l)
    np.testing.assert_allclose(v.rotor_rad_s, w_hover, rtol=2e-3)


@pytest.mark.parametrize("airframe", [Q4T, SPRAYER_25KG])
def test_position_step_settles_inside_the_tilt_limit(airframe: Airframe) -> None:
    v = hovering(airframe)
    v.start_log(5)
    v.hold_at((0.0, 20.0, 10.0))  # a raw 20 m step: the tilt limit binds
    v.advance(25.0)
    log = v.log_array()
    np.testing.assert_allclose(v.pos_enu, [0.0, 20.0, 10.0], atol=0.05)
    north = log[:, 1]
    assert north.max() < 20.0 + 1.0  # overshoot below 5 %
    tilt = np.degrees(np.abs(log[:, L_EULER : L_EULER + 2]))
    assert tilt.max() <= airframe.max_tilt_deg + 0.05
    assert tilt.max() > airframe.max_tilt_deg - 3.0  # the limit was really reached
    rotors = log[:, L_ROTORS : L_ROTORS + 4]
    assert rotors.min() >= airframe.rotor_min_rad_s and rotors.max() <= airframe.rotor_max_rad_s


def test_guided_target_is_flown_at_the_speed_limit() -> None:
    v = hovering(Q4T)
    v.start_log(10)
    v.set_position_target((0.0, 60.0, 10.0), speed_m_s=5.0)
    v.advance(20.0)
    speed = np.hypot(v.log_array()[:, 4], v.log_array()[:, 5])
    assert 4.7 < speed.max() < 5.3
    np.testing.assert_allclose(v.pos_enu, [0.0, 60.0, 10.0], atol=0.1)


def test_land_disarms_on_touchdown() -> None:
    v = hovering(Q4T, alt_m=6.0)
    v.land()
    v.advance(15.0)
    assert v.touched_down and v.landed and not v.armed
    assert v.pos_enu[2] == pytest.approx(0.0, abs=1e-9)
    assert v.exit_status is None


def test_spraying_drains_the_tank_and_lightens_the_vehicle() -> None:
    v = hovering(SPRAYER_25KG)
    w_full = v.rotor_rad_s.mean()
    v.set_spray(True, rate_l_s=0.5)
    v.advance(10.0)
    assert v.spraying
    assert v.tank_l == pytest.approx(5.0, abs=0.01)
    v.set_spray(False)
    v.advance(10.0)
    assert not v.spraying
    assert v.rotor_rad_s.mean() == pytest.approx(SPRAYER_25KG.hover_rotor_rad_s(5.0), rel=2e-3)
    assert v.rotor_rad_s.mean() < w_full
    v.set_spray(True, rate_l_s=1.0)
    v.advance(8.0)
    assert v.tank_l == 0.0 and not v.spraying  # an empty tank stops the pump


def test_disarming_in_the_air_crashes() -> None:
    v = hovering(Q4T, alt_m=8.0)
    v.disarm()
    v.advance(5.0)
    assert v.exit_status is ExitStatus.CRASH
    t = v.t_s
    v.advance(1.0)
    assert v.t_s == t  # a crashed vehicle no longer advances


def test_hold_against_wind_and_face_the_target() -> None:
    wind = ConstantWind(speed_m_s=8.0, from_deg=270.0)  # from the west: blows east
    v = hovering(Q4T, wind=wind, yaw_to_waypoint=True)
    v.advance(20.0)
    np.testing.assert_allclose(v.pos_enu, [0, 0, 10.0], atol=0.05)
    # leaning into the wind: right wing up when facing north (negative roll)
    assert v.euler_rad[0] < -0.02
    v.set_position_target((30.0, 30.0, 10.0), speed_m_s=4.0)
    v.advance(3.0)
    assert math.degrees(v.euler_rad[2]) == pytest.approx(45.0, abs=3.0)


def test_nan_state_is_reported() -> None:
    v = hovering(Q4T)
    v._x[9] = math.nan  # white-box: a numerical blow-up
    v.advance(0.1)
    assert v.exit_status is ExitStatus.NAN


def test_advance_carries_the_step_remainder_and_validates() -> None:
    v = Vehicle(Q4T, dt_s=0.001)
    v.advance(0.0004)
    assert v.t_s == 0.0
    v.advance(0.0007)
    assert v.t_s == pytest.approx(0.001)
    with pytest.raises(SimulationError):
        v.advance(-1.0)
    with pytest.raises(SimulationError):
        v.set_position_target((0.0, math.nan, 3.0), speed_m_s=2.0)
    with pytest.raises(SimulationError):
        Vehicle(Q4T, dt_s=0.5)


def test_make_vehicle_is_the_sprayer_standing_on_the_ground() -> None:
    v = make_vehicle(start_enu=(5.0, 6.0, 12.0))
    assert v.airframe is SPRAYER_25KG and v.landed and not v.armed
    assert v.tank_l == SPRAYER_25KG.tank_capacity_l
    v.arm()
    v.advance(1.0)
    np.testing.assert_allclose(v.pos_enu, [5.0, 6.0, 12.0])
    assert v.energy_used_wh > 0.0


def test_a_new_target_in_flight_keeps_the_speed() -> None:
    v = hovering(Q4T)
    v.set_position_target((0.0, 80.0, 10.0), speed_m_s=5.0)
    v.advance(8.0)
    assert np.hypot(*v.vel_enu[:2]) > 4.8
    v.start_log(10)
    v.set_position_target((0.0, 80.0, 10.0), speed_m_s=5.0)  # e.g. a DO_CHANGE_SPEED re-send
    v.advance(3.0)
    speed = np.hypot(v.log_array()[:, 4], v.log_array()[:, 5])
    assert speed.min() > 4.5


def test_inertia_falls_with_the_tank() -> None:
    from sim.params import dynamics_params
    from sim.state import P_JXX, P_JZZ, P_MASS

    full = dynamics_params(SPRAYER_25KG, 10.0)
    empty = dynamics_params(SPRAYER_25KG, 0.0)
    assert empty[P_MASS] == pytest.approx(15.0) and full[P_MASS] == pytest.approx(25.0)
    assert empty[P_JXX] < full[P_JXX] and empty[P_JZZ] < full[P_JZZ]
    v = hovering(SPRAYER_25KG)
    v.set_spray(True, rate_l_s=1.0)
    v.advance(4.0)
    np.testing.assert_allclose(v._params, dynamics_params(SPRAYER_25KG, v.tank_l), rtol=1e-12)
