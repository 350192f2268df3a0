"""Whole missions through sim.loop.run: the paper's grid and 30-target hillside vineyard at
5 m/s, in calm air and in a 5 m/s wind; crashes into a hillside and into a wall; time-outs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from sim_scenarios import grid, terrain_following, vineyard

from planner.obstacles import read_obstacles
from planner.terrain import Terrain, load_dem
from planner.vineyard import write_grid_field
from planner.voxels import voxelize
from sim.control import Gains
from sim.energy import sortie_energy_wh, sortie_time_s
from sim.errors import SimulationError
from sim.guidance import Waypoint
from sim.loop import ExitStatus, Flight, run
from sim.metrics import KEYS, energy_by_leg_wh, validation_metrics
from sim.params import Q4T, SPRAYER_25KG
from sim.wind import ConstantWind, DrydenGusts


@pytest.fixture(scope="module")
def vineyard_route(tmp_path_factory: pytest.TempPathFactory) -> tuple[Terrain, list[Waypoint]]:
    return vineyard(tmp_path_factory.mktemp("vineyard"), n_targets=30, hold_s=2.0, spray_l=0.1)


@pytest.fixture(scope="module")
def grid_route(tmp_path_factory: pytest.TempPathFactory) -> tuple[Terrain, list[Waypoint]]:
    return grid(tmp_path_factory.mktemp("grid"))


def check_accurate(flight: Flight, terrain: Terrain) -> dict[str, object]:
    m = validation_metrics(flight, terrain=terrain)
    assert m["completed"], m
    assert m["waypoints_reached"] == m["waypoints_total"]
    assert m["max_cross_track_m"] < 1.0
    assert m["min_terrain_clearance_m"] > 1.0
    speed = np.linalg.norm(flight.vel_enu[:, :2], axis=1)
    assert 4.5 < speed.max() < 5.5  # it really flew at 5 m/s
    return m


def test_grid_pattern_calm(grid_route) -> None:
    terrain, wps = grid_route
    flight = run(Q4T, wps, terrain=terrain)
    m = check_accurate(flight, terrain)
    assert (
        flight.distance_m > 0.95 * np.linalg.norm(np.diff(flight.planned_enu, axis=0), axis=1).sum()
    )
    assert set(m) == set(KEYS)
    json.dumps(m)  # the report is JSON-ready


@pytest.mark.parametrize("airframe", [Q4T, SPRAYER_25KG], ids=["q4t", "sprayer"])
def test_vineyard_30_targets_calm(vineyard_route, airframe) -> None:
    terrain, wps = vineyard_route
    flight = run(airframe, wps, terrain=terrain)
    check_accurate(flight, terrain)
    targets = sum(1 for w in wps if w.hold_s > 0)
    assert targets == 30
    if airframe.tank_capacity_l > 0:  # sprayed 0.1 l at each of the 30 targets
        assert flight.tank_left_l == pytest.approx(airframe.tank_capacity_l - 3.0, abs=1e-6)
    assert flight.real_time_factor > 50.0
    legs = energy_by_leg_wh(flight)
    assert len(legs["legs_wh"]) == len(wps) - 1 and min(legs["legs_wh"]) > 0.0
    total = legs["takeoff_wh"] + sum(legs["legs_wh"]) + legs["landing_wh"]
    assert total == pytest.approx(flight.energy_used_wh, rel=1e-3)
    # the planner's closed-form estimate agrees with the simulated flight
    pts = np.array([w.pos_enu for w in wps])
    sprays = [w.spray_l if airframe.tank_capacity_l > 0 else 0.0 for w in wps]
    ground = float(terrain.height_at(pts[0, :2]))
    holds = [w.hold_s for w in wps]
    estimate = sortie_energy_wh(
        airframe, pts, speed_m_s=5.0, hold_s=holds, spray_l=sprays, takeoff_up_m=ground
    )
    assert estimate == pytest.approx(flight.energy_used_wh, rel=0.05)
    # and so does its flight time, from the same speed profile
    duration = sortie_time_s(pts, speed_m_s=5.0, hold_s=holds, takeoff_up_m=ground)
    assert duration == pytest.approx(flight.flight_time_s, rel=0.05)


def test_vineyard_in_wind_completes_and_costs_more(vineyard_route) -> None:
    terrain, wps = vineyard_route
    calm = run(SPRAYER_25KG, wps, terrain=terrain)
    windy = run(
        SPRAYER_25KG, wps, terrain=terrain, wind=ConstantWind(speed_m_s=5.0, from_deg=250.0)
    )
    gusts = DrydenGusts(mean=ConstantWind(speed_m_s=5.0, from_deg=250.0), seed=3)
    gusty = run(SPRAYER_25KG, wps, terrain=terrain, wind=gusts)
    pts = np.array([w.pos_enu for w in wps])
    estimate = sortie_energy_wh(SPRAYER_25KG, pts, speed_m_s=5.0, hold_s=[w.hold_s for w in wps],
                                spray_l=[w.spray_l for w in wps], wind_m_s=5.0,
                                takeoff_up_m=float(terrain.height_at(pts[0, :2])))  # fmt: skip
    assert estimate > 0.97 * windy.energy_used_wh  # the headwind assumption errs on the safe side
    for flight in (windy, gusty):
        m = validation_metrics(flight, terrain=terrain)
        assert m["completed"] and m["waypoints_reached"] == m["waypoints_total"], m
        assert m["max_cross_track_m"] < 1.5 and m["min_terrain_clearance_m"] > 1.0
        assert flight.energy_used_wh > calm.energy_used_wh
    assert validation_metrics(windy)["wind"] == {
        "model": "constant",
        "speed_m_s": 5.0,
        "from_deg": 250.0,
    }


def test_mission_into_the_hillside_crashes(vineyard_route) -> None:
    terrain, _ = vineyard_route
    # level flight 4 m above home, heading up the slope to the north
    wps = [Waypoint(pos_enu=(0.0, 0.0, 4.0)), Waypoint(pos_enu=(0.0, 60.0, 4.0))]
    flight = run(Q4T, wps, terrain=terrain)
    assert flight.exit_status is ExitStatus.CRASH
    assert not flight.completed
    assert flight.waypoints_reached == 1
    ground = terrain.height_at(flight.pos_enu[-1, :2])
    assert flight.pos_enu[-1, 2] == pytest.approx(float(ground), abs=0.1)
    assert validation_metrics(flight, terrain=terrain)["exit_status"] == "crash"


@pytest.fixture(scope="module")
def walled_field(tmp_path_factory: pytest.TempPathFactory):
    files = write_grid_field(tmp_path_factory.mktemp("walled"))
    terrain = load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))
    obstacles = read_obstacles(files.obstacles, terrain.origin)
    voxels = voxelize(terrain, obstacles, voxel_m=0.5, clearance_h_m=1.0, clearance_v_m=1.0)
    return terrain, voxels


def test_wall_is_crashed_into_low_and_cleared_high(walled_field) -> None:
    terrain, voxels = walled_field
    xy = np.array([[15.0, 25.0], [55.0, 25.0]])  # across the 6 m wall at x = 35
    low = [Waypoint(pos_enu=tuple(p)) for p in terrain_following(terrain, xy, 3.0, step_m=1e9)]
    crash = run(Q4T, low, terrain=terrain, solid=voxels)
    assert crash.exit_status is ExitStatus.CRASH
    assert 33.0 < crash.pos_enu[-1, 0] < 36.0
    high = [Waypoint(pos_enu=tuple(p)) for p in terrain_following(terrain, xy, 9.0, step_m=1e9)]
    flight = run(Q4T, high, terrain=terrain, solid=voxels)
    m = validation_metrics(flight, terrain=terrain, solid=voxels)
    assert m["completed"]
    assert 2.0 < m["min_obstacle_clearance_m"] < 3.5  # 9 m over the ground, wall 6 m


def test_timeout_and_flyaway() -> None:
    wps = [Waypoint(pos_enu=(0.0, 0.0, 5.0)), Waypoint(pos_enu=(50.0, 0.0, 5.0))]
    short = run(Q4T, wps, terrain=None, max_time_s=4.0)
    assert short.exit_status is ExitStatus.TIMEOUT and short.sim_time_s == pytest.approx(4.0)
    limp = Gains(pos_kp=0.0, pos_ki=0.0, pos_kd=0.0)  # no position control: the wind takes it
    gone = run(Q4T, wps, terrain=None, gains=limp, flyaway_m=10.0,
               wind=ConstantWind(speed_m_s=10.0, from_deg=0.0), max_time_s=120.0)  # fmt: skip
    assert gone.exit_status is ExitStatus.FLYAWAY


def test_run_validates_its_input(vineyard_route) -> None:
    terrain, _ = vineyard_route
    with pytest.raises(SimulationError):
        run(Q4T, [], terrain=terrain)
    with pytest.raises(SimulationError, match="outside"):
        run(Q4T, [Waypoint(pos_enu=(5000.0, 0.0, 4.0))], terrain=terrain)


def test_flight_plots_are_written(vineyard_route, tmp_path: Path) -> None:
    from gcs.validate.paper_plots import write_flight_plots

    terrain, wps = vineyard_route
    flight = run(Q4T, wps[:12], terrain=terrain, log_every=20)
    ideal = flight.planned_enu
    paths = write_flight_plots(flight, tmp_path / "plots", terrain=terrain, ideal_enu=ideal)
    for path in paths.values():
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 20_000


def test_flat_ground_without_terrain() -> None:
    wps = [Waypoint(pos_enu=(0.0, 0.0, 5.0)), Waypoint(pos_enu=(20.0, 0.0, 5.0))]
    flight = run(Q4T, wps, terrain=None)
    assert flight.completed
    assert flight.pos_enu[0, 2] == pytest.approx(0.0, abs=0.01)
    assert flight.pos_enu[:, 2].max() == pytest.approx(5.0, abs=0.15)
    assert flight.pos_enu[-1, 2] == pytest.approx(0.0, abs=0.01)
    np.testing.assert_allclose(flight.pos_enu[-1, :2], [20.0, 0.0], atol=0.3)


def test_obstacle_voxels_are_the_wall_not_the_ground(walled_field) -> None:
    from sim.metrics import obstacle_voxels_enu

    terrain, voxels = walled_field
    centres = obstacle_voxels_enu(voxels, terrain)
    assert len(centres) > 50
    assert np.all(np.abs(centres[:, 0] - 35.0) < 1.5)  # the wall runs north-south at x = 35
    agl = centres[:, 2] - terrain.height_at(centres[:, :2])
    assert agl.min() > -0.3 and agl.max() < 6.5


def test_heading_control_option_flies_the_grid(grid_route) -> None:
    terrain, wps = grid_route
    flight = run(Q4T, wps, terrain=terrain, yaw_to_waypoint=True)
    check_accurate(flight, terrain)
    # at speed the nose points where the vehicle goes (yaw = course, a NED heading)
    fast = np.linalg.norm(flight.vel_enu[:, :2], axis=1) > 4.0
    yaw = np.degrees(flight.euler_rad[fast, 2])
    assert np.all((yaw >= -180.0) & (yaw < 180.0))
    course = np.degrees(np.arctan2(flight.vel_enu[fast, 0], flight.vel_enu[fast, 1]))
    assert np.all(np.abs((yaw - course + 180.0) % 360.0 - 180.0) < 10.0)
    assert np.any(np.abs(np.abs(yaw) - 90.0) < 5.0) and np.any(np.abs(yaw) < 5.0)
