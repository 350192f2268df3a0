"""The Monte-Carlo sample flown both ways: the fast path and the SITL over loopback MAVLink."""

from __future__ import annotations

from montecarlo_helpers import tiny_problem

from gcs.validate.montecarlo_sitl import compare
from sim.scenario import Dist, Scenario


def test_fast_path_and_sitl_agree_on_the_sample() -> None:
    scenario = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=3.0, spread=1.0),
                        wind_from_deg=Dist(mean=270.0), gusts="light", gnss_h_m=0.3)  # fmt: skip
    sample = compare(tiny_problem(), scenario, [0, 1])
    assert [s["seed"] for s in sample] == [0, 1]
    for s in sample:
        assert s["sitl"]["completed"] and s["fast_wind_only"]["completed"]
        assert s["agree_completion"]
        d = s["sitl_minus_fast"]
        assert abs(d["max_cross_track_m"]) < 1.5
        assert abs(d["min_terrain_clearance_m"]) < 0.5
        assert abs(d["battery_left_pct"]) < 2.0
        assert abs(d["distance_m"]) < 0.15 * s["fast_wind_only"]["distance_m"]
        assert abs(d["flight_time_s"]) < 0.2 * s["fast_wind_only"]["flight_time_s"]


def test_a_refill_mission_is_two_sorties_on_both_paths() -> None:
    """NAV_LAND then NAV_TAKEOFF: the fast path flies two sorties (tank refilled, battery
    carried over), the SITL lands, refills and goes on (MIS_OPTIONS ContinueAfterLand)."""
    from montecarlo_helpers import flat_terrain, refill_mission

    from gcs.validate.montecarlo_flight import FastProblem, mission_sorties

    problem = FastProblem(mission=refill_mission(), terrain=flat_terrain())
    sorties = mission_sorties(problem.mission, problem.terrain)
    assert [[leg.seqs for leg in s] for s in sorties] == [[(1,), (2,), (3,)], [(4,), (5,), (),
                                                                             (6,)]]  # fmt: skip
    (s,) = compare(problem, Scenario(), [0])
    assert s["sitl"]["completed"] and s["fast_wind_only"]["completed"]
    d = s["sitl_minus_fast"]
    assert abs(d["energy_wh"]) < 0.15 * s["fast_wind_only"]["energy_wh"]
    assert abs(d["flight_time_s"]) < 0.1 * s["fast_wind_only"]["flight_time_s"]
