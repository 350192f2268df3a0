"""Monte-Carlo validation on the fast path: one run, reproducibility, a known answer, the CLI."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from montecarlo_helpers import tiny_problem

from gcs.cli import main
from gcs.validate.judge import ValidationLimits
from gcs.validate.montecarlo import monte_carlo, run_one, run_serial, summarise
from gcs.validate.montecarlo_flight import fly_run, mission_sorties
from gcs.validate.montecarlo_sitl import sample_seeds
from sim.scenario import Dist, Scenario

ROOT = Path(__file__).resolve().parents[2]
VINEYARD = ROOT / "missions" / "vineyard"
WINDY = Scenario(wind_speed_m_s=Dist(kind="uniform", mean=3.0, spread=1.0), gusts="light",
                 gnss_h_m=0.3, baro_m=0.2)  # fmt: skip


def test_a_calm_run_flies_the_mission_and_passes() -> None:
    problem = tiny_problem()
    legs = mission_sorties(problem.mission, problem.terrain)
    assert len(legs) == 1 and [leg.seqs for leg in legs[0]][:2] == [(1,), (2,)]
    flown = fly_run(problem, Scenario().draw(0))
    r = flown.report
    assert r["completed"] and r["waypoints_reached"] == r["waypoints_total"] == 3
    assert r["max_cross_track_m"] < 1.0 and 2.0 < r["min_terrain_clearance_m"] < 3.5
    assert all(flown.limits_passed.values())
    assert flown.flight.pos_enu[-1][2] == pytest.approx(0.0, abs=0.2)  # landed


def test_same_seed_same_flight_and_wind_moves_the_track() -> None:
    problem = tiny_problem()
    a, b = run_one(problem, WINDY, 4), run_one(problem, WINDY, 4)
    assert a.same_flight(b)
    calm = run_one(problem, Scenario(), 4)
    assert a.metrics["rms_cross_track_m"] > 1.5 * calm.metrics["rms_cross_track_m"]  # type: ignore[operator]
    assert a.params["wind_speed_m_s"] != calm.params["wind_speed_m_s"]


def test_half_the_runs_break_a_battery_reserve_set_at_the_median_capacity() -> None:
    """Calm, no navigation error: every run uses the same energy, so battery left is monotone
    in the drawn capacity; a reserve at the battery left of the median capacity is broken by
    exactly the runs whose capacity fell below the median."""
    spread = Scenario(battery_wh=Dist(kind="normal", mean=1300.0, spread=60.0))
    median = fly_run(tiny_problem(), Scenario().draw(0)).report["battery_left_pct"]
    problem = tiny_problem(ValidationLimits(min_battery_left_pct=float(median)))
    seeds = list(range(40))
    done, stopped = run_serial(problem, spread, seeds)
    assert not stopped and sorted(done) == seeds
    expected = {s for s in seeds if spread.draw(s).battery_wh >= 1300.0}
    assert {s for s, r in done.items() if r.limits["battery_reserve"]} == expected
    report = summarise(list(done.values()), limits=problem.limits)
    battery = report["limits"]["battery_reserve"]  # type: ignore[index]
    assert battery["passed"] == len(expected)
    assert battery["low"] < 0.5 < battery["high"]
    assert report["success"]["passed"] == len(expected)  # type: ignore[index]
    worst = report["worst_runs"][0]  # type: ignore[index]
    assert worst["seed"] not in expected and "battery_reserve" in worst["broken"]


def test_max_runtime_stops_and_says_so() -> None:
    result = monte_carlo(tiny_problem(), Scenario(), runs=500, serial=True, max_runtime_s=0.3)
    assert result.stopped_early and 0 < len(result.results) < 500
    assert result.report["stopped_early"] and "max-runtime" in result.report["note"]
    assert result.report["missing_seeds"] == 500 - len(result.results)


def test_sample_seeds_are_spread_and_deterministic() -> None:
    assert sample_seeds(range(100), 3) == [0, 50, 99] or sample_seeds(range(100), 3) == [0, 49, 99]
    assert sample_seeds([5, 1, 3], 5) == [1, 3, 5]
    assert sample_seeds(range(10), 0) == []


def _run_cli(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = main(argv)
    out = capsys.readouterr()
    return code, out.out, out.err


BASE = ["validate", str(VINEYARD / "mission.plan"), "--dem", str(VINEYARD / "dem.tif")]


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--runs", "-3"], "--runs"),
        (["--runs", "many"], "--runs"),
        (["--runs", "2", "--wind-speed", "7-3"], "--wind-speed"),
        (["--runs", "2", "--wind-from", "west"], "--wind-from"),
        (["--runs", "2", "--gusts", "hurricane"], "gusts"),
        (["--runs", "2", "--max-runtime", "0"], "--max-runtime"),
        (["--runs", "2", "--scheduler", "nowhere"], "--scheduler"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    extra: list[str], needle: str, capsys: pytest.CaptureFixture[str]
) -> None:
    code, out, err = _run_cli([*BASE, *extra], capsys)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and needle in err


def test_malformed_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "s.json"
    bad.write_text('{"wind_speed_m_s": {"kind": "uniform", "mean": 2, "spread": 5}}')
    code, _, err = _run_cli([*BASE, "--runs", "2", "--scenario", str(bad)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "scenario" in err
    bad.write_text("{")
    code, _, err = _run_cli([*BASE, "--runs", "2", "--scenario", str(bad)], capsys)
    assert code == 2 and "JSON" in err


@pytest.mark.slow  # the client waits its connect timeout (5 s)
def test_unreachable_scheduler(capsys: pytest.CaptureFixture[str]) -> None:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code, _, err = _run_cli([*BASE, "--runs", "2", "--sitl-sample", "0",
                             "--scheduler", f"tcp://127.0.0.1:{port}"], capsys)  # fmt: skip
    assert code == 2 and len(err.strip().splitlines()) == 1 and "scheduler" in err


@pytest.mark.slow  # four 5.5-minute flights of the demo mission and a replay: ~8-20 s
def test_cli_report_and_replay_of_the_worst_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = tmp_path / "forecast.json"
    scenario.write_text(json.dumps({"wind_speed_m_s": {"kind": "uniform", "mean": 5, "spread": 2},
                                    "wind_from_deg": {"kind": "uniform", "mean": 270,
                                                      "spread": 20},
                                    "gusts": "light", "limits": {"min_battery_left_pct": 20}}))
    report = tmp_path / "mc.json"
    code, out, _ = _run_cli([*BASE, "--runs", "3", "--serial", "--sitl-sample", "0",
                             "--scenario", str(scenario), "--seed", "10",
                             "--report", str(report), "--plots", str(tmp_path / "figs")],
                            capsys)  # fmt: skip
    assert code in (0, 1) and "success:" in out
    data = json.loads(report.read_text())
    assert data["runs"] == 3 and data["first_seed"] == 10 and data["limits_used"][
        "min_battery_left_pct"] == 20  # fmt: skip
    assert (tmp_path / "figs" / "histograms.png").stat().st_size > 10_000
    assert (tmp_path / "figs" / "worst_tracks.png").stat().st_size > 10_000
    worst = data["worst_runs"][0]
    assert f"--seed {worst['seed']}" in worst["replay"]
    one = tmp_path / "one.json"
    code, out, _ = _run_cli([*BASE, "--scenario", str(scenario), "--seed", str(worst["seed"]),
                             "--report", str(one), "--plots", str(tmp_path / "replay")],
                            capsys)  # fmt: skip
    replay = json.loads(one.read_text())
    for key in ("max_cross_track_m", "min_terrain_clearance_m", "battery_left_pct"):
        assert replay[key] == pytest.approx(worst["metrics"][key], abs=1e-9), key
    assert (tmp_path / "replay" / "flight.png").exists()
    assert np.isfinite(replay["energy_wh"])


def test_a_track_outside_the_uploaded_fence_breaks_the_fence_limit() -> None:
    import dataclasses

    from gcs.mission.fence import fence_items
    from planner.fence import Geofence

    problem = tiny_problem()
    ring = np.array([[-5.0, -5.0], [10.0, -5.0], [10.0, 20.0], [-5.0, 20.0]])  # x <= 10 m
    fenced = dataclasses.replace(
        problem.mission, fence=fence_items(Geofence(inclusion_enu=ring, alt_max_m=50.0),
                                           problem.terrain.origin))  # fmt: skip
    flown = fly_run(dataclasses.replace(problem, mission=fenced), Scenario().draw(0))
    east = float(flown.flight.pos_enu[:, 0].max())  # 15 m and the corner's overshoot
    assert flown.report["max_fence_breach_m"] == pytest.approx(east - 10.0, abs=0.05)
    from gcs.mission.fence import ceiling_for

    ceiling = ceiling_for(fenced)  # FENCE_ALT_MAX: 13 m; RTL kept FENCE_MARGIN under it
    assert ceiling is not None and ceiling < 15.0
    assert float(flown.flight.pos_enu[:, 2].max()) < ceiling - 1.5
    assert not flown.limits_passed["fence"]
    # FENCE_ACTION RTL abandons the mission at the breach: not a completed flight
    assert not flown.limits_passed["completion"] and flown.report["exit_status"] == "fence_rtl"
    assert any("geofence" in p for p in flown.problems)
    inside = fly_run(problem, Scenario().draw(0))
    assert inside.report["max_fence_breach_m"] is None and inside.limits_passed["fence"]


def test_a_run_that_raises_is_a_failed_record_not_a_lost_batch(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import gcs.validate.montecarlo as mc
    from gcs.validate.montecarlo import RunResult, run_seeds

    real = mc.fly_run

    def flaky(problem: object, params: object) -> object:
        if getattr(params, "seed", None) == 2:
            raise ValueError("boom")
        return real(problem, params)  # type: ignore[arg-type]

    monkeypatch.setattr(mc, "fly_run", flaky)
    records = [RunResult.from_json(r) for r in run_seeds(tiny_problem(), Scenario(), [1, 2, 3])]
    assert [r.seed for r in records] == [1, 2, 3]
    assert records[1].exit_status == "error" and "boom" in records[1].problems[0]
    assert records[0].passed and records[2].passed
    report = summarise(records, limits=ValidationLimits())
    assert report["worst_runs"][0]["seed"] == 2  # type: ignore[index]
    assert report["exit_status"] == {"complete": 2, "error": 1}


def test_rtl_returns_to_the_nearest_valid_rally_point() -> None:
    """AP_Rally: the nearest rally point within RALLY_LIMIT_KM unless home is nearer
    (RALLY_INCL_HOME 1); a rally point outside the uploaded fence is not valid."""
    import dataclasses

    from montecarlo_helpers import HOME

    from gcs.mission.fence import fence_items, rally_items
    from planner.fence import Geofence

    problem = tiny_problem()
    rally = rally_items(np.array([[2.0, 14.0, 10.0], [30.0, 30.0, 10.0]]), HOME)
    mission = dataclasses.replace(problem.mission, rally=rally)
    (legs,) = mission_sorties(mission, problem.terrain)
    assert legs[-1].pos_enu[:2] == pytest.approx((2.0, 14.0), abs=0.01)  # from (0, 10)
    flown = fly_run(dataclasses.replace(problem, mission=mission), Scenario().draw(0))
    assert flown.report["completed"]
    assert flown.flight.pos_enu[-1][:2] == pytest.approx((2.0, 14.0), abs=1.0)  # landed there
    ring = np.array([[-5.0, -5.0], [20.0, -5.0], [20.0, 12.0], [-5.0, 12.0]])  # y <= 12 m
    fenced = dataclasses.replace(mission, fence=fence_items(
        Geofence(inclusion_enu=ring, alt_max_m=50.0), HOME))  # fmt: skip
    (legs,) = mission_sorties(fenced, problem.terrain)
    assert legs[-1].pos_enu[:2] == pytest.approx((0.0, 0.0), abs=0.01)  # outside: home


def test_the_pump_on_the_way_to_a_hold_drains_the_tank_there() -> None:
    """tiny_mission turns the sprayer on before the 10 m leg to its 1 s hold: the SITL pumps
    on the way too, so the hold's dose is the leg's time and the hold's at 0.05 L/s."""
    problem = tiny_problem()
    (legs,) = mission_sorties(problem.mission, problem.terrain)
    hold = next(leg for leg in legs if leg.hold_s > 0.0)
    assert hold.spray_l == pytest.approx(0.05 * (1.0 + 10.0 / 5.0), rel=1e-6)


def test_a_refill_landing_moved_by_the_navigation_error_is_still_a_landing() -> None:
    """The judge leaves the touch-down at a refill stop out of the clearance checks within
    2.5 m of it; a 3 m GNSS error lands the vehicle farther off, where it was truly sent."""
    from montecarlo_helpers import flat_terrain, refill_mission

    from gcs.validate.montecarlo_flight import FastProblem

    problem = FastProblem(mission=refill_mission(), terrain=flat_terrain())
    scenario = Scenario(gnss_h_m=3.0)
    for seed in range(40):
        flown = fly_run(problem, scenario.draw(seed))
        east, north, _ = flown.nav_error_by_seq[3]  # the NAV_LAND
        if np.hypot(east, north) > 3.0:
            break
    else:  # pragma: no cover - the draws are pinned
        pytest.fail("no draw put the landing 3 m off")
    assert flown.report["completed"]
    assert flown.limits_passed["terrain_clearance"], flown.problems
    assert flown.report["min_terrain_clearance_m"] > 1.0
