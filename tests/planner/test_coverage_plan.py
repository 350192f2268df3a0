"""Coverage of the paper's Section V-A grid field: lanes inside the field, terrain followed,
the wall across the field kept at the clearance, and a mission that sprays only on the lanes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from matplotlib.path import Path as MplPath

from gcs.mission.planning import PlanRequest, plan
from planner.obstacles import read_obstacles
from planner.terrain import load_dem
from planner.vineyard import write_grid_field


@pytest.fixture(scope="module")
def grid_plan(tmp_path_factory: pytest.TempPathFactory):
    files = write_grid_field(tmp_path_factory.mktemp("grid"))
    request = PlanRequest(
        dem=files.dem,
        field=files.field,
        obstacles=files.obstacles,
        home=(files.home_lat_deg, files.home_lon_deg),
        spacing_m=5.0,
        margin_m=2.0,
        clearance_m=1.0,
    )
    return files, plan(request)


def test_lanes_cover_the_field_inside_its_margin(grid_plan) -> None:
    files, result = grid_plan
    route = result.route
    field = result.inputs.field_enu
    lanes = [leg for leg in route.sorties[0].legs if leg.spray]
    assert len(lanes) == 8  # (40 m - 2 x 2 m margin) / 5 m lanes
    inside = MplPath(field).contains_points(np.vstack([leg.path_enu[:, :2] for leg in lanes]))
    assert inside.all()
    length = sum(np.linalg.norm(leg.path_enu[-1, :2] - leg.path_enu[0, :2]) for leg in lanes)
    assert length == pytest.approx(8 * 56.0, rel=0.03)  # 60 m wide less the margins


def test_every_segment_keeps_clearance_from_ground_and_wall(grid_plan) -> None:
    files, result = grid_plan
    terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
    wall = read_obstacles(files.obstacles, terrain.origin).items[0]
    track = result.route.sorties[0].track_enu()
    t = np.linspace(0.0, 1.0, 50)[:, None]
    dense = np.vstack([a + t * (b - a) for a, b in itertools.pairwise(track)])
    agl = dense[:, 2] - terrain.height_at(dense[:, :2])
    assert agl[5:-5].min() >= 1.0 - 1e-6  # takeoff/landing ends excepted
    near_wall = wall.distance_to(dense[:, :2]) < 1.0
    over = dense[near_wall, 2] - (terrain.height_at(dense[near_wall, :2]) + wall.height_m)
    assert (over >= 1.0 - 1e-6).all()  # lanes cross the wall over its top with the clearance
    assert result.route.detoured_legs >= 1


def test_coverage_mission_sprays_only_on_lanes(grid_plan) -> None:
    _, result = grid_plan
    commands = [item.command for item in result.missions[0].items]
    assert commands[0] == 22 and commands[-1] == 20
    sprayer = [item for item in result.missions[0].items if item.command == 216]
    assert [item.param1 for item in sprayer] == [1.0, 0.0] * 8
