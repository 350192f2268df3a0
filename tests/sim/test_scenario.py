"""sim.scenario: seeded draws, their order, the JSON form, navigation errors; Dryden intensities."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.scenario import Dist, RunParams, Scenario, ScenarioError
from sim.wind import ConstantWind, DrydenGusts, dryden_low_altitude

FORECAST = Scenario(
    wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0),
    wind_from_deg=Dist(kind="uniform", mean=270.0, spread=20.0),
    gusts="moderate", gnss_h_m=0.6, baro_m=0.4,
    battery_wh=Dist(kind="normal", mean=1300.0, spread=50.0),
)  # fmt: skip


def test_same_seed_same_run_and_seeds_differ() -> None:
    a, b = FORECAST.draw(7), FORECAST.draw(7)
    assert a == b
    assert a.to_json() == b.to_json()
    others = {FORECAST.draw(s).wind_speed_m_s for s in range(20)}
    assert len(others) == 20


def test_draws_stay_in_their_ranges() -> None:
    runs = [FORECAST.draw(s) for s in range(400)]
    speed = np.array([r.wind_speed_m_s for r in runs])
    bearing = np.array([r.wind_from_deg for r in runs])
    battery = np.array([r.battery_wh for r in runs])
    assert speed.min() >= 3.0 and speed.max() <= 7.0
    assert speed.min() < 3.3 and speed.max() > 6.7  # the whole range is used
    off = (bearing - 270.0 + 180.0) % 360.0 - 180.0
    assert np.abs(off).max() <= 20.0 + 1e-9
    assert battery.min() >= 1300.0 - 150.0 and battery.max() <= 1300.0 + 150.0
    assert abs(battery.std() - 50.0) < 8.0  # normal, sd 50


def test_a_new_spread_does_not_shift_the_other_draws() -> None:
    """Every quantity consumes its draw even when fixed (the documented order)."""
    plain = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0))
    more = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0),
                    dry_mass_kg=Dist(kind="normal", mean=15.0, spread=0.5))  # fmt: skip
    for seed in range(10):
        a, b = plain.draw(seed), more.draw(seed)
        assert a.wind_speed_m_s == b.wind_speed_m_s
        assert a.gust_seed == b.gust_seed and a.nav_seed == b.nav_seed
        assert a.dry_mass_kg == 15.0 and b.dry_mass_kg != 15.0


def test_json_round_trip_and_numbers_as_fixed_values() -> None:
    again = Scenario.from_json(__import__("json").dumps(FORECAST.to_json()))
    assert again == FORECAST
    s = Scenario.from_json('{"wind_speed_m_s": 4, "gusts": "light", "limits": {}}')
    assert s.wind_speed_m_s == Dist(kind="fixed", mean=4.0)


@pytest.mark.parametrize(
    "text",
    [
        "{not json",
        "[1, 2]",
        '{"wind_speed": 3}',
        '{"wind_speed_m_s": {"kind": "uniform", "mean": 1, "spread": 3}}',
        '{"wind_speed_m_s": {"kind": "gamma", "mean": 1}}',
        '{"battery_wh": {"kind": "normal", "mean": 100, "spread": -1}}',
        '{"gusts": "hurricane"}',
        '{"gnss_h_m": "big"}',
        '{"airframe": "jumbo"}',
    ],
)
def test_malformed_scenarios_are_refused(text: str) -> None:
    with pytest.raises(ScenarioError):
        Scenario.from_json(text)


def test_negative_seed_is_refused() -> None:
    with pytest.raises(ScenarioError):
        FORECAST.draw(-1)


def test_navigation_error_is_a_reproducible_gauss_markov_process() -> None:
    run = FORECAST.draw(3)
    t = np.arange(0.0, 20000.0, 5.0)
    e = run.nav_error_enu(t)
    assert np.array_equal(e, run.nav_error_enu(t))
    assert abs(e[:, 0].std() - 0.6) < 0.08 and abs(e[:, 2].std() - 0.4) < 0.06
    # correlation over one time constant (60 s horizontally): exp(-1)
    lag = 12  # 60 s at 5 s
    rho = np.corrcoef(e[:-lag, 0], e[lag:, 0])[0, 1]
    assert abs(rho - math.exp(-1.0)) < 0.08


def test_airframe_takes_the_drawn_mass_and_battery() -> None:
    run: RunParams = FORECAST.draw(5)
    frame = run.airframe_params()
    assert frame.battery_wh == run.battery_wh
    assert frame.dry_mass_kg == run.dry_mass_kg


def test_dryden_low_altitude_forms() -> None:
    """MIL-F-8785C low altitude at h = 4 m (13.1 ft), light: W20 = 15 kt."""
    h_ft = 4.0 / 0.3048
    sigma_w = 0.1 * 15.0 * 0.514444
    sigma_u = sigma_w / (0.177 + 0.000823 * h_ft) ** 0.4
    length_u = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048
    g = dryden_low_altitude("light", alt_m=4.0, mean=ConstantWind(speed_m_s=5.0, from_deg=270.0),
                            airspeed_m_s=5.0, seed=2)  # fmt: skip
    assert isinstance(g, DrydenGusts)
    assert g.sigma_m_s == pytest.approx(sigma_u)
    assert g.sigma_m_s * g.vertical_ratio == pytest.approx(sigma_w)
    assert g.length_m == pytest.approx(length_u)
    v = g.velocity_ned_many(np.arange(0.0, 4000.0, 0.05), np.zeros(3))
    assert v[:, 1].mean() == pytest.approx(5.0, abs=0.15)  # blowing to the east
    assert v[:, 0].std() == pytest.approx(sigma_u, rel=0.1)
    severe = dryden_low_altitude("severe", alt_m=4.0, mean=ConstantWind(speed_m_s=0.0),
                                 airspeed_m_s=5.0, seed=2)  # fmt: skip
    assert severe.sigma_m_s == pytest.approx(3.0 * sigma_u)
    with pytest.raises(ValueError):
        dryden_low_altitude("storm", alt_m=4.0, mean=ConstantWind(speed_m_s=0.0),
                            airspeed_m_s=5.0, seed=0)  # fmt: skip


def test_draws_are_pinned_across_machines() -> None:
    """The draws of a seed are fixed numbers (PCG64 and SeedSequence are specified bit for bit
    by numpy, the same on every platform): a change here changes every published run."""
    s = Scenario(
        wind_speed_m_s=Dist(kind="uniform", mean=5.0, spread=2.0),
        wind_from_deg=Dist(kind="uniform", mean=270.0, spread=20.0),
        gusts="light", gnss_h_m=0.5, battery_wh=Dist(kind="normal", mean=1300.0, spread=50.0),
    )  # fmt: skip
    r = s.draw(7)
    assert r.wind_speed_m_s == pytest.approx(4.025380394340642, abs=1e-12)
    assert r.wind_from_deg == pytest.approx(258.6146348351928, abs=1e-10)
    assert r.battery_wh == pytest.approx(1303.7106329252924, abs=1e-9)
    assert (r.gust_seed, r.nav_seed) == (1457365217, 998521589)
    e = r.nav_error_enu(np.array([0.0, 30.0]))[1]
    assert e.tolist() == pytest.approx([-0.1936694490804268, 0.637026639777502, 0.0], abs=1e-12)
