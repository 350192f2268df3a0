"""A mission with refill landings (gcs plan --tank, refill mode "land") flies to the end in the
SITL over MAVLink: it lands at home, stays armed while the tank is refilled, takes off again."""

from __future__ import annotations

from gcs.mission.planning import PlanRequest, plan
from gcs.validate.run import validate_mission


def test_refill_landings_do_not_end_the_flight(vineyard) -> None:
    request = PlanRequest(
        dem=vineyard.dem,
        targets=vineyard.targets,
        obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg),
        tank_l=3.0,
    )
    result = plan(request)
    trips = len(result.route.sorties)
    assert trips >= 3
    mission = result.missions[0]
    assert [item.command for item in mission.items].count(21) == trips - 1
    check = validate_mission(mission, dem_path=vineyard.dem, speedup=200)
    assert check.report["exit_status"] == "complete", check.problems
    assert check.report["waypoints_reached"] == check.report["waypoints_total"]
    assert check.flight.statustext.count("Landed for refill") == trips - 1
    assert check.passed, check.problems
