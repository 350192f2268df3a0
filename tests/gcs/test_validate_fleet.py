"""Several drones validated together: one SITL, one link, min_separation_m from telemetry."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs.cli import main
from gcs.mission.files import read_plan
from gcs.validate.separation import DroneTrack, closest_airborne_approach
from planner.geo import GeoOrigin, enu_to_geodetic

ORIGIN = GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=100.0)


def _track(drone: int, t: np.ndarray, enu: np.ndarray, agl: np.ndarray) -> DroneTrack:
    lat, lon, alt = enu_to_geodetic(ORIGIN, enu)
    return DroneTrack(drone=drone, t_s=t, lat_deg=np.asarray(lat), lon_deg=np.asarray(lon),
                      alt_m=np.asarray(alt), agl_m=agl)  # fmt: skip


def test_closest_approach_is_time_aligned_and_airborne_only() -> None:
    t = np.arange(0.0, 20.0, 0.25)
    # drone 1 flies east along y = 0 at 10 m; drone 2 flies west along y = 3 m, sampled at
    # other instants: they pass each other at t = 10 s, 3 m apart
    a = np.column_stack([t - 10.0, np.zeros_like(t), np.full_like(t, 10.0)])
    t2 = t + 0.125
    b = np.column_stack([10.0 - t2, np.full_like(t2, 3.0), np.full_like(t2, 10.0)])
    found = closest_airborne_approach(
        [_track(1, t, a, np.full_like(t, 10.0)), _track(2, t2, b, np.full_like(t2, 10.0))]
    )
    assert found is not None and found.drones == (1, 2)
    assert found.distance_m == pytest.approx(3.0, abs=0.05)
    assert found.t_s == pytest.approx(10.0, abs=0.1)
    # the same paths at the same place but 30 s apart in time never come close
    late = closest_airborne_approach(
        [_track(1, t, a, np.full_like(t, 10.0)), _track(2, t2 + 30.0, b, np.full_like(t2, 10.0))]
    )
    assert late is None  # never two in the air at once
    # standing on the ground next to each other does not count
    ground = closest_airborne_approach(
        [_track(1, t, np.zeros((len(t), 3)), np.zeros_like(t)),
         _track(2, t, np.tile([1.0, 0.0, 0.0], (len(t), 1)), np.zeros_like(t))]
    )  # fmt: skip
    assert ground is None


def _plan_two(vineyard, tmp_path):  # type: ignore[no-untyped-def]
    assert main([
        "plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
        "--obstacles", str(vineyard.obstacles), "--home", vineyard.home_arg,
        "--drones", "2", "-o", str(tmp_path / "mission.plan"),
        "--report", str(tmp_path / "plan.json"),
    ]) == 0  # fmt: skip
    return tmp_path / "mission-1.plan", tmp_path / "mission-2.plan"


def test_two_drones_fly_the_vineyard_together_and_keep_apart(vineyard, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """The 30-plant vineyard planned for 2 drones, flown at once in one SITL over real UDP:
    each completes, and the closest two airborne drones came is at least the separation."""
    one, two = _plan_two(vineyard, tmp_path)
    homes = {(m.home_lat_deg, m.home_lon_deg) for m in map(read_plan, (one, two))}
    assert len(homes) == 2  # each drone from its own pad
    report = tmp_path / "fleet.json"
    code = main([
        "validate", str(one), str(two), "--dem", str(vineyard.dem),
        "--obstacles", str(vineyard.obstacles), "--plan-report", str(tmp_path / "plan.json"),
        "--report", str(report), "--speedup", "200",
    ])  # fmt: skip
    out = capsys.readouterr().out
    data = json.loads(report.read_text())
    assert code == 0, (out, data["problems"])
    assert data["drones"] == 2 and data["passed"] and data["completed"]
    assert data["separation"]["required_m"] == 5.0
    # the pads are 5 m apart: at the takeoff they are that close, to the telemetry's 2 cm
    assert data["min_separation_m"] is not None and data["min_separation_m"] >= 5.0 - 0.02
    assert data["separation"]["drones"] == [1, 2]
    for k, r in enumerate(data["reports"], start=1):
        assert r["completed"] and r["exit_status"] == "complete", r["problems"]
        assert r["waypoints_reached"] == r["waypoints_total"] > 10
        assert r["link"]["system_id"] == k
        assert r["min_separation_m"] == data["min_separation_m"]  # DESIGN.md key, each report
        assert r["start_delay_s"] == 0.0 and r["takeoff_at_s"] < 10.0  # started together
    # both on one link: the SITL heard both drones' traffic on the same port
    assert data["reports"][0]["link"]["url"] == data["reports"][1]["link"]["url"]
    assert "min_separation_m" in out and out.count("PASSED") == 3


@pytest.mark.slow
def test_staggered_start_and_a_separation_not_kept(vineyard, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    """Drone 2 started 40 s after drone 1 takes off 40 s later (from telemetry); asking for
    more separation than the pads allow fails the validation and names the pair."""
    one, two = _plan_two(vineyard, tmp_path)
    report = tmp_path / "fleet.json"
    code = main([
        "validate", str(one), str(two), "--dem", str(vineyard.dem),
        "--obstacles", str(vineyard.obstacles), "--start-delays", "0,40",
        "--separation", "60", "--report", str(report), "--model", "kinematic",
    ])  # fmt: skip
    data = json.loads(report.read_text())
    assert code == 1 and not data["passed"]
    assert data["start_delays_s"] == {"1": 0.0, "2": 40.0}
    assert data["completed"]  # both flew to the end; only the separation failed
    assert any("drones 1 and 2 came" in p for p in data["problems"])
    assert data["min_separation_m"] < 60.0
    first, second = (r["takeoff_at_s"] for r in data["reports"])
    assert first < 10.0  # airborne (> 1 m above the ground) within seconds of its start
    assert second - first == pytest.approx(40.0, abs=2.0)  # measured from telemetry
    assert "FAILED" in capsys.readouterr().out


def test_several_missions_with_runs_is_refused_in_one_line(vineyard, tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    from gcs.mission.files import write_plan
    from gcs.mission.items import Mission, MissionItem

    m = Mission(items=(MissionItem.takeoff(5.0), MissionItem.return_to_launch()),
                home_lat_deg=vineyard.home_lat_deg, home_lon_deg=vineyard.home_lon_deg,
                home_alt_m=0.0)  # fmt: skip
    a, b = write_plan(m, tmp_path / "a.plan"), write_plan(m, tmp_path / "b.plan")
    code = main(["validate", str(a), str(b), "--dem", str(vineyard.dem), "--runs", "3"])
    err = capsys.readouterr().err
    assert code == 2 and "--runs / --seed take one mission file" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_demo_with_two_drones_flies_them_together(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--drones", "2"])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "drones flown together: min_separation_m" in printed
    reports = [json.loads((out / n).read_text()) for n in ("validation.json", "validation-2.json")]
    for r in reports:
        assert r["completed"] and r["passed"], r["problems"]
        assert r["min_separation_m"] >= 5.0 - 0.02 and r["separation"]["required_m"] == 5.0
    assert reports[0]["link"]["system_id"] == 1 and reports[1]["link"]["system_id"] == 2
    assert (out / "flight.png").exists() and (out / "flight-2.png").exists()


def test_separation_verdict_allows_only_the_telemetry_resolution() -> None:
    from gcs.validate.fleet import _verdict
    from gcs.validate.judge import FlightLog
    from gcs.validate.run import ValidationResult
    from gcs.validate.separation import Approach

    def result() -> ValidationResult:
        empty = np.zeros((0, 3))
        flight = FlightLog(
            t_s=np.zeros(0), pos_enu=empty, agl_m=np.zeros(0), att_t_s=np.zeros(0),
            euler_rad=empty, reached=(), planned_enu=empty,
        )  # fmt: skip
        report = {"completed": True, "exit_status": "complete", "waypoints_reached": 3,
                  "waypoints_total": 3, "problems": [], "passed": True,
                  "start_delay_s": 0.0, "takeoff_at_s": 1.0}  # fmt: skip
        return ValidationResult(report=report, passed=True, problems=(), flight=flight)

    def verdict(d: float):  # type: ignore[no-untyped-def]
        near = Approach(distance_m=d, t_s=2.0, drones=(1, 2))
        return _verdict([result(), result(), result()], near, [0.0] * 3, 5.0, 100.0, 1.0)

    assert verdict(4.99).passed  # within the 1e-7 degree quantisation of two positions
    low = verdict(4.9)
    assert not low.passed and low.problems == ("drones 1 and 2 came 4.9 m apart at 2 s (< 5 m)",)
    assert [r.passed for r in low.results] == [False, False, True]  # the pair fails, not 3
    assert low.results[0].report["min_separation_m"] == 4.9
