"""flight_resume: the mission that finishes a stopped flight, from the first unsprayed plant,
over the demo vineyard's terrain and obstacles (the way there planned by the planner), checked by
flying it in the SITL (gcs.validate.run judges clearance to terrain and obstacles)."""

from __future__ import annotations

import dataclasses

import pytest

from gcs.errors import GcsError
from gcs.mavlink.flight import plants_of
from gcs.mavlink.flight_resume import planner_leg, resume_mission
from gcs.mission.items import spray_on_indices
from gcs.mission.planning import PlanRequest, plan
from gcs.validate.run import validate_mission


@pytest.fixture(scope="module")
def planned(vineyard):  # type: ignore[no-untyped-def]
    request = PlanRequest(dem=vineyard.dem, targets=vineyard.targets,
                          obstacles=vineyard.obstacles,
                          home=(vineyard.home_lat_deg, vineyard.home_lon_deg))  # fmt: skip
    return plan(request).missions[0]


def test_resume_through_the_planner_flies_clear(vineyard, planned) -> None:  # type: ignore[no-untyped-def]
    ids = [t.target_id for t in planned.spray_targets]
    assert len(ids) == 30
    leg = planner_leg(planned, dem_path=vineyard.dem, obstacles_path=vineyard.obstacles)
    resumed = resume_mission(planned, ids[:12], leg=leg)
    mission = resumed.mission
    assert (resumed.first_id, resumed.remaining, resumed.via) == (ids[12], 18, "planner")
    assert mission.items[0].command == 22 and mission.items[1].command == 178
    assert [t.target_id for t in mission.spray_targets] == ids[12:]
    assert len(spray_on_indices(mission.items)) == 18
    assert [p.target_id for p in plants_of(mission)] == ids[12:]
    assert len(mission.items) < len(planned.items)
    check = validate_mission(mission, dem_path=vineyard.dem, obstacles_path=vineyard.obstacles,
                             speedup=200, model="kinematic")  # fmt: skip
    assert check.passed, check.problems
    assert check.report["waypoints_reached"] == check.report["waypoints_total"]


def test_resume_along_the_original_path_sprays_only_the_rest(planned) -> None:  # type: ignore[no-untyped-def]
    ids = [t.target_id for t in planned.spray_targets]
    sprayed = ids[:5] + ids[7:9]  # not a prefix: plants 6 and 7 were missed
    resumed = resume_mission(planned, sprayed)
    mission = resumed.mission
    assert resumed.first_id == ids[5] and resumed.via == "original path"
    assert [t.target_id for t in mission.spray_targets] == [i for i in ids if i not in sprayed]
    ons = spray_on_indices(mission.items)
    offs = [k for k, i in enumerate(mission.items) if i.command == 216 and i.param1 < 0.5]
    assert len(ons) == len(offs) == 30 - len(sprayed)
    # every waypoint of the original is still flown (same order), only the hovers of the
    # sprayed plants are cut
    nav = [(i.lat_deg, i.lon_deg) for i in planned.items if i.command == 16]
    assert [(i.lat_deg, i.lon_deg) for i in mission.items if i.command == 16] == nav
    holds = sum(i.param1 for i in mission.items if i.command == 16)
    assert holds < sum(i.param1 for i in planned.items if i.command == 16)


def test_resume_refuses_what_it_cannot_tell(planned) -> None:  # type: ignore[no-untyped-def]
    ids = [t.target_id for t in planned.spray_targets]
    with pytest.raises(GcsError, match="sprayed already"):
        resume_mission(planned, ids)
    with pytest.raises(GcsError, match="does not name the plant"):
        resume_mission(dataclasses.replace(planned, spray_targets=()), ids[:3])
