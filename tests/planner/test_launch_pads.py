"""Several drones take off from their own pads, --separation apart, and every trip of a drone
starts and ends at its pad."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from gcs.mission.planning import PlanRequest, plan
from planner.errors import PlanningError
from planner.geo import GeoOrigin
from planner.obstacles import Obstacle, Obstacles
from planner.route import RouteOptions, launch_pads
from planner.terrain import Terrain


def test_three_drones_fly_from_three_pads(vineyard) -> None:
    request = PlanRequest(
        dem=vineyard.dem, targets=vineyard.targets, obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg), drones=3, separation_m=6.0,
    )  # fmt: skip
    result = plan(request)
    route = result.route
    assert route.launch_enu is not None and len(route.launch_enu) == 3
    pads = route.launch_enu
    assert np.allclose(pads[0, :2], route.home_enu[:2])
    for a in range(3):
        for b in range(a + 1, 3):
            assert np.hypot(*(pads[a, :2] - pads[b, :2])) >= 6.0 - 1e-9
    for sortie in route.sorties:
        pad = route.launch_of(sortie.drone)
        track = sortie.track_enu()
        assert np.allclose(track[0, :2], pad[:2]) and np.allclose(track[-1, :2], pad[:2])
    for k, mission in enumerate(result.missions, start=1):
        pad = route.launch_of(k)
        home = np.array([mission.home_lat_deg, mission.home_lon_deg])
        from planner.geo import enu_to_geodetic

        lat, lon, _ = enu_to_geodetic(route.origin, pad)
        assert home == pytest.approx([float(lat), float(lon)], abs=1e-7)


def test_pads_keep_off_obstacles_and_refuse_when_boxed_in() -> None:
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=100.0)
    terrain = Terrain(origin=origin, x0_m=-30, y0_m=-30, cell_m=1.0, heights_m=np.zeros((61, 61)))
    footprint = np.array([[3.0, -2.0], [8.0, -2.0], [8.0, 2.0], [3.0, 2.0]])
    shed = Obstacle(kind="building", name="shed", height_m=4.0, polygon_enu=footprint)
    pads = launch_pads(terrain, Obstacles(items=(shed,)), np.zeros(3), 3, RouteOptions())
    assert pads[1, 0] < 0  # east is the shed: the line goes west
    walls = Obstacles(items=tuple(
        Obstacle(kind="wall", name=f"wall {k}", height_m=3.0, width_m=0.5,
                 line_enu=np.array([[x0, y0], [x1, y1]]))
        for k, (x0, y0, x1, y1) in enumerate([(-4, -4, 4, -4), (4, -4, 4, 4), (4, 4, -4, 4),
                                               (-4, 4, -4, -4)])
    ))  # fmt: skip
    with pytest.raises(PlanningError, match="no room for 3 launch pads"):
        launch_pads(terrain, walls, np.zeros(3), 3, RouteOptions())


def test_cli_separation_reaches_the_report(vineyard, tmp_path) -> None:
    report = tmp_path / "plan.json"
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(vineyard.dem), "--targets",
         str(vineyard.targets), "--home", vineyard.home_arg, "--drones", "2", "--separation",
         "8", "-o", str(tmp_path / "m.plan"), "--report", str(report), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    launch = json.loads(report.read_text())["launch"]
    assert [p["from_home_m"] for p in launch] == [0.0, 9.0]  # 8 m + the GNSS margin


def test_drone_two_is_validated_from_its_pad_with_the_plans_terrain(vineyard) -> None:
    from gcs.validate.run import validate_mission

    request = PlanRequest(
        dem=vineyard.dem, targets=vineyard.targets, obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg), drones=2,
    )  # fmt: skip
    result = plan(request)
    check = validate_mission(
        result.missions[1], terrain=result.inputs.terrain, obstacles=result.inputs.obstacles,
        model="kinematic", speedup=400.0,
    )  # fmt: skip
    report = check.report
    assert report["completed"] and report["waypoints_reached"] == report["waypoints_total"]
    # it took off from its pad, the origin of the re-anchored frame, not from the plan's home
    assert np.hypot(*check.flight.pos_enu[0, :2]) < 1.0
    assert check.terrain is not None
    pad = result.route.launch_of(2)
    assert check.terrain.origin.alt_m == pytest.approx(
        result.inputs.terrain.origin.alt_m + pad[2], abs=0.05
    )


def _pad_options(pads: tuple[tuple[float, float], ...]) -> RouteOptions:
    return RouteOptions(separation_m=5.0, pads_enu=pads)


def test_the_operators_launch_points_are_the_pads_when_they_are_sound() -> None:
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=100.0)
    slope = np.add.outer(np.arange(61) * 0.1, np.zeros(61))  # rises 0.1 m per metre north
    terrain = Terrain(origin=origin, x0_m=-30, y0_m=-30, cell_m=1.0, heights_m=slope)
    footprint = np.array([[3.0, -2.0], [8.0, -2.0], [8.0, 2.0], [3.0, 2.0]])
    shed = Obstacles(items=(Obstacle(kind="building", name="shed", height_m=4.0,
                                     polygon_enu=footprint),))  # fmt: skip
    home = np.array([0.0, 0.0, float(terrain.height_at(np.zeros(2)))])
    pads = launch_pads(terrain, shed, home, 3, _pad_options(((0.0, 12.0), (-9.0, -3.0))))
    assert np.allclose(pads[:, :2], [[0.0, 0.0], [0.0, 12.0], [-9.0, -3.0]])
    assert np.allclose(pads[:, 2], terrain.height_at(pads[:, :2]))  # on the ground
    bad = {
        "2 launch points .* for 3 drones": ((0.0, 12.0),),
        "drone 3's launch point is 3.0 m from drone 1's": ((0.0, 12.0), (0.0, -3.0)),
        "drone 2's launch point is outside the DEM": ((0.0, 90.0), (-9.0, -3.0)),
        "drone 2's launch point is within the clearance of shed": ((5.0, 0.0), (-9.0, -3.0)),
    }
    for message, chosen in bad.items():
        with pytest.raises(PlanningError, match=message):
            launch_pads(terrain, shed, home, 3, _pad_options(chosen))


def test_cli_home_per_drone_gives_each_mission_its_home(vineyard, tmp_path) -> None:
    from planner.geo import enu_to_geodetic, geodetic_to_enu

    origin = GeoOrigin(lat_deg=vineyard.home_lat_deg, lon_deg=vineyard.home_lon_deg, alt_m=0.0)
    lat2, lon2, _ = enu_to_geodetic(origin, np.array([-7.0, 0.0, 0.0]))
    report = tmp_path / "plan.json"
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(vineyard.dem), "--targets",
         str(vineyard.targets), "--home", vineyard.home_arg, "--home",
         f"{float(lat2):.8f},{float(lon2):.8f}", "--drones", "2", "-o", str(tmp_path / "m.plan"),
         "--report", str(report), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    launch = json.loads(report.read_text())["launch"]
    assert [p["from_home_m"] for p in launch] == pytest.approx([0.0, 7.0], abs=0.01)
    home2 = json.loads((tmp_path / "m-2.plan").read_text())["mission"]["plannedHomePosition"]
    xy = geodetic_to_enu(origin, home2[0], home2[1])[:2]
    assert xy == pytest.approx([-7.0, 0.0], abs=0.01)
    refused = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(vineyard.dem), "--targets",
         str(vineyard.targets), "--home", vineyard.home_arg, "--home", vineyard.home_arg,
         "--drones", "2", "-o", str(tmp_path / "n.plan"), "--no-progress"],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert refused.returncode == 2 and "Traceback" not in refused.stderr
    assert refused.stderr.count("\n") == 1 and "0.0 m from drone 1's" in refused.stderr
    assert not (tmp_path / "n-1.plan").exists()


def test_a_refill_point_in_the_vine_rows_is_refused(vineyard) -> None:
    """A refill point is landed on: one 0.2 m from a vine row would put the drone on the
    canopy (the validation saw it come 0.1 m from the row), so it is refused by name."""
    from planner.geo import enu_to_geodetic

    origin = GeoOrigin(lat_deg=vineyard.home_lat_deg, lon_deg=vineyard.home_lon_deg, alt_m=0.0)
    request = PlanRequest(
        dem=vineyard.dem, targets=vineyard.targets, obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg), tank_l=2.0,
    )  # fmt: skip
    lat, lon, _ = enu_to_geodetic(origin, np.array([30.0, 25.0, 0.0]))
    with pytest.raises(PlanningError, match=r"refill point 1 is 0\.\d m from row 07"):
        plan(dataclasses.replace(request, refill=((float(lat), float(lon)),)))
    lat, lon, _ = enu_to_geodetic(origin, np.array([50.0, 30.0, 0.0]))  # 10 m from the rows
    assert len(plan(dataclasses.replace(request, refill=((float(lat), float(lon)),))).missions)
