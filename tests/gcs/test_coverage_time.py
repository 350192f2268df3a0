"""The plan's flight time is the flight's: a coverage mission of the grid field (README "Grid
coverage: gcs plan --field") and the demo vineyard planned, then flown by `gcs validate`'s SITL
(the 6-DoF model over loopback MAVLink), within 5 %. Lanes are a few items each."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.mission.planning import PlanRequest, plan
from gcs.tui.jobs import DEMO_SEED, DEMO_TARGETS, make_plan
from gcs.validate.run import validate_mission
from planner.vineyard import write_grid_field, write_vineyard


def flown_s(result) -> float:  # type: ignore[no-untyped-def]
    total = 0.0
    for mission in result.missions:
        check = validate_mission(
            mission, terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
            speedup=1000,
        )  # fmt: skip
        assert check.passed, check.problems
        total += check.report["flight_time_s"]
    return total


@pytest.fixture(scope="module")
def grid_request(tmp_path_factory: pytest.TempPathFactory) -> PlanRequest:
    files = write_grid_field(tmp_path_factory.mktemp("grid"))
    return PlanRequest(
        dem=files.dem, field=files.field, obstacles=files.obstacles, spacing_m=5.0, margin_m=2.0
    )


# slow (~18 s): the grid field flown in the 6-DoF SITL; the demo vineyard stays in the default suite
@pytest.mark.slow
def test_grid_field_planned_time_is_within_5_percent_of_the_flight(grid_request) -> None:  # type: ignore[no-untyped-def]
    result = plan(grid_request)
    planned = sum(result.flight_time_s)
    flown = flown_s(result)
    assert abs(planned - flown) / flown <= 0.05, (planned, flown)


def test_lanes_are_few_items_that_follow_the_terrain(grid_request) -> None:  # type: ignore[no-untyped-def]
    result = plan(grid_request)
    terrain = result.inputs.terrain
    h = grid_request.spray_height_m
    lanes = [leg for leg in result.route.sorties[0].legs if leg.spray]
    assert len(lanes) == 8
    # 56 m lanes were one item every 2 m (30 each); the terrain needs a handful
    assert all(len(leg.path_enu) <= 12 for leg in lanes)
    assert sum(len(m.items) for m in result.missions) < 120  # was 264
    t = np.linspace(0.0, 1.0, 100)[:, None]
    for leg in lanes:
        if leg.detoured:  # over the wall: the path planner's clearance, not the spray height
            continue
        dense = np.vstack([a + t * (b - a) for a, b in itertools.pairwise(leg.path_enu)])
        agl = dense[:, 2] - terrain.height_at(dense[:, :2])
        assert np.abs(agl - h).max() <= 0.5 + 1e-6


def test_tui_shows_the_plan_reports_time(grid_request) -> None:  # type: ignore[no-untyped-def]
    planned = make_plan(grid_request)
    times = planned.result.flight_time_s
    assert [s["flight_time_s"] for s in planned.report["sorties"]] == [round(t, 1) for t in times]
    assert "energy_wh" in planned.report["sorties"][0]


def test_demo_vineyard_planned_time_is_within_5_percent_of_the_flight(tmp_path) -> None:  # type: ignore[no-untyped-def]
    files = write_vineyard(tmp_path, n_targets=DEMO_TARGETS, seed=DEMO_SEED)
    request = PlanRequest(
        dem=files.dem, targets=files.targets, obstacles=files.obstacles,
        home=(files.home_lat_deg, files.home_lon_deg),
    )  # fmt: skip
    result = plan(request)
    planned = sum(result.flight_time_s)
    flown = flown_s(result)
    assert abs(planned - flown) / flown <= 0.05, (planned, flown)
