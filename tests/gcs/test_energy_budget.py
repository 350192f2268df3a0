"""The battery budget: every sortie's energy, by the simulator's energy model, fits the usable
battery; a battery too small for any plant is refused by name."""

from __future__ import annotations

import pytest

from gcs.mission.energy_budget import airframe_for, sortie_energy
from gcs.mission.planning import PlanRequest, plan
from planner.errors import CapacityError


def _request(vineyard, **extra) -> PlanRequest:
    return PlanRequest(
        dem=vineyard.dem,
        targets=vineyard.targets,
        obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg),
        **extra,
    )


def test_default_battery_takes_the_demo_in_one_sortie(vineyard) -> None:
    result = plan(_request(vineyard))
    assert len(result.route.sorties) == 1
    af = airframe_for("sprayer")
    assert 0 < result.energy_wh[0] < af.usable_energy_wh
    # Heavier and longer: the same route costs more with the sprayer than with the 5 kg quad.
    light = sortie_energy(result.route, result.route.sorties[0], airframe_for("q4t"), 0.0)
    assert light < result.energy_wh[0]


def test_small_battery_splits_the_route_into_sorties_that_fit(vineyard) -> None:
    big = plan(_request(vineyard))
    small = plan(_request(vineyard, battery_wh=95.0))
    usable = airframe_for("sprayer", 95.0).usable_energy_wh
    assert len(small.route.sorties) > len(big.route.sorties)
    assert max(small.energy_wh) <= usable
    visited = sorted(t for s in small.route.sorties for t in s.target_ids)
    assert visited == sorted(big.route.target_ids)


def test_battery_too_small_for_any_plant(vineyard) -> None:
    with pytest.raises(CapacityError, match="battery"):
        plan(_request(vineyard, battery_wh=10.0))


def test_flight_time_limit_holds_by_the_simulator_profile(vineyard) -> None:
    result = plan(_request(vineyard, max_sortie_s=120.0))
    assert len(result.route.sorties) >= 2
    assert max(result.flight_time_s) <= 120.0
    # The simulator's profile (braking into 30 stops) is slower than length / speed + hovers.
    route = result.route
    assert all(
        t > s.flight_time_s for t, s in zip(result.flight_time_s, route.sorties, strict=True)
    )


def test_the_paper_q4t_without_a_tank_plans_too(vineyard) -> None:
    result = plan(_request(vineyard, airframe="q4t"))
    assert len(result.route.sorties) == 1
    assert 0 < result.energy_wh[0] < airframe_for("q4t").usable_energy_wh
