"""The Monte-Carlo sample flown both ways: the fast path and the SITL over loopback MAVLink,
with the run's whole draw (wind, airframe, navigation error) on both."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from montecarlo_helpers import HOME, flat_terrain, refill_mission, tiny_problem

from gcs.validate.montecarlo_flight import (
    FastProblem,
    fly_run,
    mission_sorties,
    nav_shifted_mission,
)
from gcs.validate.montecarlo_sitl import compare
from planner.geo import geodetic_to_enu
from sim.scenario import Dist, Scenario

#: a small battery (500 Wh instead of 1300) and a heavier frame: a SITL that flew the default
#: sprayer would land with ~96 % left instead of ~89 %
DRAW = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=3.0, spread=1.0),
                wind_from_deg=Dist(mean=270.0), gusts="light", gnss_h_m=1.0,
                dry_mass_kg=Dist(kind="uniform", mean=17.0, spread=1.0),
                battery_wh=Dist(kind="uniform", mean=500.0, spread=50.0))  # fmt: skip


def test_fast_path_and_sitl_agree_on_the_sample_with_the_whole_draw() -> None:
    sample = compare(tiny_problem(), DRAW, [0, 1])
    assert [s["seed"] for s in sample] == [0, 1]
    for s in sample:
        fast, sitl, d = s["fast"], s["sitl"], s["sitl_minus_fast"]
        assert sitl["completed"] and fast["completed"] and s["agree_completion"]
        assert sitl["flight_model"] == "Vehicle"
        assert fast["battery_left_pct"] < 92.0  # the drawn ~500 Wh battery, on both
        assert abs(d["battery_left_pct"]) < 2.5  # BATTERY_STATUS is whole percent
        assert abs(d["energy_wh"]) < 0.15 * fast["energy_wh"]
        assert s["nav_error_max_m"] > 0.3  # the navigation error moved the track on both
        assert abs(d["max_cross_track_m"]) < 0.6
        assert abs(d["min_terrain_clearance_m"]) < 0.3
        assert abs(d["distance_m"]) < 0.15 * fast["distance_m"]
        assert abs(d["flight_time_s"]) < 0.15 * fast["flight_time_s"]


def test_the_flown_mission_is_the_plan_less_the_navigation_error() -> None:
    problem = tiny_problem()
    flown = fly_run(problem, DRAW.draw(3))
    errors = flown.nav_error_by_seq
    assert set(errors) == {1, 2, 4, 6, 7}  # takeoff, the three waypoints, RTL's return
    moved = nav_shifted_mission(problem.mission, problem.terrain, errors)
    for seq in (2, 4, 6):
        a, b = problem.mission.items[seq - 1], moved.items[seq - 1]
        p = geodetic_to_enu(HOME, a.lat_deg, a.lon_deg, HOME.alt_m)
        q = geodetic_to_enu(HOME, b.lat_deg, b.lon_deg, HOME.alt_m)
        assert np.asarray(q - p)[:2] == pytest.approx(-np.asarray(errors[seq][:2]), abs=0.01)
        assert b.alt_m == pytest.approx(a.alt_m - errors[seq][2], abs=1e-9)
    assert nav_shifted_mission(problem.mission, problem.terrain, {}) is problem.mission


def test_a_refill_mission_is_two_sorties_on_both_paths() -> None:
    """NAV_LAND then NAV_TAKEOFF: the fast path flies two sorties (tank refilled, battery
    carried over), the SITL lands, refills and goes on (MIS_OPTIONS ContinueAfterLand)."""
    problem = FastProblem(mission=refill_mission(), terrain=flat_terrain())
    sorties = mission_sorties(problem.mission, problem.terrain)
    assert [[leg.seqs for leg in s] for s in sorties] == [[(1,), (2,), (3,)], [(4,), (5,), (),
                                                                             (6,)]]  # fmt: skip
    (s,) = compare(problem, Scenario(), [0])
    assert s["sitl"]["completed"] and s["fast"]["completed"]
    d = s["sitl_minus_fast"]
    assert abs(d["energy_wh"]) < 0.15 * s["fast"]["energy_wh"]
    assert abs(d["flight_time_s"]) < 0.1 * s["fast"]["flight_time_s"]


def test_rtl_lands_at_the_rally_point_on_both_paths() -> None:
    from gcs.mission.fence import rally_items
    from gcs.validate.run import validate_mission

    problem = tiny_problem()
    mission = dataclasses.replace(
        problem.mission, rally=rally_items(np.array([[2.0, 14.0, 10.0]]), HOME))
    fast = fly_run(dataclasses.replace(problem, mission=mission), Scenario().draw(0))
    sitl = validate_mission(mission, terrain=problem.terrain, speedup=1000.0)
    assert sitl.report["completed"] and fast.report["completed"]
    end_fast, end_sitl = fast.flight.pos_enu[-1], sitl.flight.pos_enu[-1]
    assert end_sitl[:2] == pytest.approx((2.0, 14.0), abs=1.0)
    assert float(np.hypot(*(end_sitl[:2] - end_fast[:2]))) < 1.0
