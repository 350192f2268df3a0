"""`gcs validate`: the SITL flies a mission over loopback MAVLink and the flight is judged."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs.cli import main
from gcs.mission.files import write_plan
from gcs.mission.items import Mission, MissionItem
from gcs.validate.run import validate_mission
from planner.geo import enu_to_geodetic
from planner.terrain import load_dem
from sim.metrics import KEYS


def hop_mission(scenario, agl_m: float) -> Mission:  # type: ignore[no-untyped-def]
    """Takeoff, three terrain-following waypoints `agl_m` above the hillside, land at home."""
    terrain = load_dem(scenario.dem, home_lat_lon=(scenario.home_lat_deg, scenario.home_lon_deg))
    items = [MissionItem.takeoff(6.0), MissionItem.sprayer(True)]
    for e, n in ((8.0, 10.0), (16.0, 20.0), (6.0, 28.0)):
        lat, lon, _ = enu_to_geodetic(terrain.origin, np.array([e, n, 0.0]))
        items.append(MissionItem.waypoint(float(lat), float(lon), agl_m, hold_s=1.0, frame=10))
    items += [MissionItem.sprayer(False), MissionItem.return_to_launch()]
    return Mission(
        items=tuple(items), home_lat_deg=scenario.home_lat_deg,
        home_lon_deg=scenario.home_lon_deg, home_alt_m=terrain.origin.alt_m,
    )  # fmt: skip


def test_short_validation_passes_and_reports_every_key(vineyard, tmp_path) -> None:  # type: ignore[no-untyped-def]
    mission = hop_mission(vineyard, 5.0)
    result = validate_mission(mission, dem_path=vineyard.dem, plots_dir=tmp_path, speedup=200)
    report = result.report
    assert set(KEYS) <= set(report)
    assert result.passed, result.problems
    assert report["completed"] and report["exit_status"] == "complete"
    assert report["waypoints_reached"] == report["waypoints_total"] == 3
    assert report["flight_model"] == "Vehicle"  # the 6-DoF model, not the kinematic stand-in
    assert 0.0 <= report["max_cross_track_m"] < 3.0
    assert 3.0 < report["min_terrain_clearance_m"] < 7.0
    assert report["energy_wh"] > 0 and 0 < report["battery_left_pct"] <= 100
    assert report["real_time_factor"] > 2  # the benchmark measures it; a cold numba cache is slow
    assert report["distance_m"] > 2 * 25.0
    # the flight followed the hillside: terrain frame resolved against the DEM
    reached = dict(result.flight.reached)
    t = result.flight.t_s
    window = (t >= reached[3]) & (t <= reached[5])  # wire seqs of the three waypoints
    assert np.all(np.abs(result.flight.agl_m[window] - 5.0) < 1.5)
    assert (tmp_path / "flight.png").stat().st_size > 10_000
    json.dumps(report, allow_nan=False)


def test_cli_validate_exit_codes_and_report(vineyard, tmp_path) -> None:  # type: ignore[no-untyped-def]
    low = tmp_path / "low.plan"
    write_plan(hop_mission(vineyard, 0.6), low)  # below the 1 m terrain clearance limit
    report = tmp_path / "out" / "low.json"
    report.parent.mkdir()  # the report's folder must exist (checked before the flight)
    code = main(["validate", str(low), "--dem", str(vineyard.dem), "--report", str(report)])
    assert code == 1
    data = json.loads(report.read_text())
    assert not data["passed"] and data["problems"]
    assert data["min_terrain_clearance_m"] is None or data["min_terrain_clearance_m"] < 1.0
    assert not list(report.parent.glob(".*"))  # written atomically, no temporary left


@pytest.mark.slow
@pytest.mark.parametrize("wind", [None, "5,270"])
def test_demo_plan_validates_in_calm_air_and_5_m_s_wind(vineyard, tmp_path, wind) -> None:  # type: ignore[no-untyped-def]
    plan = tmp_path / "mission.plan"
    assert main([
        "plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
        "--obstacles", str(vineyard.obstacles), "--home", vineyard.home_arg, "-o", str(plan),
    ]) == 0  # fmt: skip
    report = tmp_path / "validation.json"
    args = ["validate", str(plan), "--dem", str(vineyard.dem), "--obstacles",
            str(vineyard.obstacles), "--report", str(report), "--plots", str(tmp_path)]  # fmt: skip
    if wind:
        args += ["--wind", wind]
    assert main(args) == 0
    data = json.loads(report.read_text())
    assert data["completed"] and data["waypoints_reached"] == data["waypoints_total"] > 10
    assert data["min_obstacle_clearance_m"] is None or data["min_obstacle_clearance_m"] >= 0.5
    assert data["wind"]["speed_m_s"] == (5.0 if wind else 0.0)
    assert math.isfinite(data["real_time_factor"])


def test_a_flight_into_the_hillside_is_reported_as_a_crash(vineyard) -> None:  # type: ignore[no-untyped-def]
    mission = hop_mission(vineyard, -3.0)  # waypoints 3 m below the ground
    result = validate_mission(mission, dem_path=vineyard.dem, speedup=200)
    assert not result.passed and not result.report["completed"]
    assert result.report["exit_status"] in ("crash", "flyaway", "nan")
    assert result.problems[0].startswith("flight ended:")
    assert any("Vehicle lost" in text for text in result.flight.statustext)
