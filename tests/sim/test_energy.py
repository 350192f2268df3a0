"""The energy model: momentum theory by hand, the simulator against the closed forms, and
energy that grows with mass and with wind."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.energy import (
    battery_left_pct,
    cruise_power_w,
    hover_power_w,
    leg_energy_wh,
    sortie_energy_wh,
)
from sim.params import Q4T, SPRAYER_25KG
from sim.vehicle import Vehicle
from sim.wind import ConstantWind


def test_hover_power_is_momentum_theory_with_figure_of_merit() -> None:
    af = SPRAYER_25KG
    thrust = af.weight_n(10.0) / 4
    ideal = 4 * thrust**1.5 / math.sqrt(2 * af.air_density_kg_m3 * af.disk_area_m2)
    expected = ideal / af.figure_of_merit / af.drive_efficiency + af.avionics_power_w
    assert hover_power_w(af, tank_l=10.0) == pytest.approx(expected, rel=1e-12)
    assert hover_power_w(af, tank_l=10.0, pumping=True) == pytest.approx(expected + af.pump_power_w)


def test_power_grows_with_mass_wind_and_climb() -> None:
    af = SPRAYER_25KG
    assert hover_power_w(af, tank_l=0.0) < hover_power_w(af, tank_l=5.0) < hover_power_w(af)
    assert hover_power_w(af) < hover_power_w(af, wind_m_s=5.0) < hover_power_w(af, wind_m_s=10.0)
    assert cruise_power_w(af, 5.0) < cruise_power_w(af, 5.0, climb_m_s=1.0)
    pts = np.array([[0, 0, 4.0], [30, 0, 4.0], [30, 30, 10.0], [0, 30, 4.0]])
    calm = sortie_energy_wh(af, pts, speed_m_s=5.0, hold_s=5.0, spray_l=0.5, takeoff_up_m=0.0)
    windy = sortie_energy_wh(af, pts, speed_m_s=5.0, hold_s=5.0, spray_l=0.5, wind_m_s=5.0,
                             takeoff_up_m=0.0)  # fmt: skip
    light = sortie_energy_wh(af, pts, speed_m_s=5.0, hold_s=5.0, spray_l=0.5, tank_l=2.0,
                             takeoff_up_m=0.0)  # fmt: skip
    assert light < calm < windy
    assert leg_energy_wh(af, pts[0], pts[0], speed_m_s=5.0) == 0.0
    assert battery_left_pct(af, af.battery_wh / 4) == pytest.approx(75.0)


@pytest.mark.parametrize("airframe", [Q4T, SPRAYER_25KG])
def test_simulated_hover_energy_matches_the_closed_form(airframe) -> None:
    v = Vehicle(airframe)
    v.arm()
    v.set_position_target((0.0, 0.0, 5.0), speed_m_s=2.0)
    v.advance(10.0)
    e0 = v.energy_used_wh
    v.advance(60.0)
    power = (v.energy_used_wh - e0) * 3600.0 / 60.0
    assert power == pytest.approx(hover_power_w(airframe), rel=2e-3)
    assert v.battery_pct == pytest.approx(battery_left_pct(airframe, v.energy_used_wh))


def _flight_energy(tank_l: float, wind: ConstantWind | None) -> float:
    v = Vehicle(SPRAYER_25KG, tank_l=tank_l, wind=wind)
    v.arm()
    v.set_position_target((0.0, 0.0, 5.0), speed_m_s=2.0)
    v.advance(6.0)
    v.set_position_target((40.0, 0.0, 5.0), speed_m_s=5.0)
    v.advance(14.0)
    v.set_position_target((0.0, 0.0, 5.0), speed_m_s=5.0)
    v.advance(14.0)
    return v.energy_used_wh


def test_simulated_energy_grows_with_mass_and_wind() -> None:
    empty = _flight_energy(0.0, None)
    full = _flight_energy(10.0, None)
    windy = _flight_energy(10.0, ConstantWind(speed_m_s=5.0, from_deg=90.0))
    assert empty < full < windy
    assert full / empty > 1.4  # 25 kg against 15 kg: induced power goes as m^1.5
