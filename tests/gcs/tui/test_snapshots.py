"""Snapshots of the TUI (pytest-textual-snapshot; `pytest --snapshot-update` rewrites them after a
deliberate change of the screen; the SVGs in __snapshots__/ show what changed).

Deterministic: the demo vineyard's fixed seed, inputs given as paths relative to the working
folder (no temporary folder's name on screen), no notification toasts (they time out), the
planning times in the totals line fixed (wall-clock measurements) and the sorties' flight times
too (the speed-profile model's estimate, tested against `gcs plan` in test_app: a change of the
model is not a change of the screen), and the event log emptied (its lines start with the time
of day)."""

from __future__ import annotations

import dataclasses
from importlib.metadata import version
from pathlib import Path

import pytest
from textual.pilot import Pilot
from tui_helpers import errors, settle

from gcs.mavlink.flight import FlightStatus
from gcs.tui.app import SprayGcsApp
from gcs.tui.fly_job import FlightView
from gcs.tui.messages import FlightUpdate
from gcs.tui.montecarlo_job import McOutcome, McRequest, replay_base
from gcs.tui.widgets.plan_summary import PlanSummary
from planner.vineyard import write_vineyard

pytest.importorskip("pytest_textual_snapshot")

# Textual draws the same screen a little differently from one release to the next; the SVGs
# in __snapshots__/ were drawn by this one (pyproject asks only for textual>=0.60)
RECORDED_WITH = "8.2.8"
if version("textual") != RECORDED_WITH:
    pytest.skip(f"the snapshots were recorded with Textual {RECORDED_WITH}, this is "
                f"{version('textual')}: check them and rerun with --snapshot-update",
                allow_module_level=True)  # fmt: skip

_TIMES = ("planning_time_s", "tsp_time_s", "path_time_s")


def _app(folder: Path, monkeypatch: pytest.MonkeyPatch) -> SprayGcsApp:
    scenario = write_vineyard(folder, n_targets=30, seed=0)
    monkeypatch.chdir(folder)
    return SprayGcsApp(dem=Path(scenario.dem.name), targets=Path(scenario.targets.name),
                       obstacles=Path(scenario.obstacles.name), home=scenario.home_arg)  # fmt: skip


async def _planned(pilot: Pilot) -> None:
    app = pilot.app
    assert isinstance(app, SprayGcsApp)
    await settle(app, pilot)
    await pilot.press("p")
    await settle(app, pilot)
    assert app.planned is not None and not errors(app)
    report = app.planned.report
    sorties = [{**sortie, "flight_time_s": 300.0} for sortie in report["sorties"]]
    fixed = {**report, **dict.fromkeys(_TIMES, 0.0), "sorties": sorties}
    app.query_one(PlanSummary).show(fixed)
    app.clear_notifications()
    app.query_one("#events").clear()
    await pilot.pause()


def test_at_80x24_the_map_comes_first(snap_compare, tmp_path, monkeypatch) -> None:
    """80x24 after planning: the side panel and the item list folded, the map, the legend,
    the sorties and the footer's keys."""
    assert snap_compare(_app(tmp_path, monkeypatch), terminal_size=(80, 24), run_before=_planned)


def test_at_80x24_with_the_mission_items(snap_compare, tmp_path, monkeypatch) -> None:
    """80x24 with i: the mission item list beside the map."""

    async def run_before(pilot: Pilot) -> None:
        await _planned(pilot)
        await pilot.press("i")

    assert snap_compare(_app(tmp_path, monkeypatch), terminal_size=(80, 24), run_before=run_before)


def test_at_120x40_with_a_plan(snap_compare, tmp_path, monkeypatch) -> None:
    """120x40 with a plan: inputs, parameters and actions, the map, the sorties, the items."""
    assert snap_compare(_app(tmp_path, monkeypatch), terminal_size=(120, 40), run_before=_planned)


def test_at_80x24_flying(snap_compare, tmp_path, monkeypatch) -> None:
    """80x24 while a flight is watched (a fixed telemetry snapshot, no vehicle): the HUD, the
    vehicle, its track and three sprayed plants on the map, and the footer's flight keys."""

    async def run_before(pilot: Pilot) -> None:
        await _planned(pilot)
        app = pilot.app
        assert isinstance(app, SprayGcsApp) and app.planned is not None
        route = app.planned.result.route
        assert app._start("fly")  # as action_fly does: the flight keys replace the ground keys
        points = route.spray_points_enu[:4, :2]
        status = FlightStatus(
            mode="AUTO", armed=True, item=14, items_total=130, sprayed=3, plants_total=30,
            litres_to_spray_l=6.75, battery_pct=87.0, height_m=4.1, distance_home_m=35.0,
            link_quality_pct=100.0, heartbeat_age_s=0.2, flight_time_s=62.0,
        )  # fmt: skip
        for k in range(1, len(points) + 1):  # a short flown track, then where it is now
            view = FlightView(
                status=status, vehicle_xy=(float(points[k - 1, 0]), float(points[k - 1, 1])),
                sprayed_ids=tuple(route.target_ids[: min(k, 3)]),
                reached_items=tuple(range(1, 14)),
            )  # fmt: skip
            app.post_message(FlightUpdate(view))
            await pilot.pause()
        app.clear_notifications()

    assert snap_compare(_app(tmp_path, monkeypatch), terminal_size=(80, 24), run_before=run_before)


def _fixed_outcome() -> McOutcome:
    """A Monte-Carlo summary with fixed numbers: 20 made-up runs (no flight, no wall time)
    summarised by gcs.validate.montecarlo.summarise; 2 break the cross-track limit, 1 the
    battery reserve."""
    from gcs.validate.judge import ValidationLimits
    from gcs.validate.montecarlo import LIMITS, RunResult, summarise

    runs = []
    for seed in range(20):
        cross = 3.4 + 0.1 * seed if seed in (7, 12) else 1.0 + 0.05 * seed
        battery = 12.0 if seed == 3 else 40.0 - seed
        limits = dict.fromkeys(LIMITS, True)
        limits["cross_track"] = cross <= 3.0
        limits["battery_reserve"] = battery >= 15.0
        metrics: dict[str, float | None] = {
            "max_cross_track_m": cross, "min_terrain_clearance_m": 3.0,
            "min_obstacle_clearance_m": 2.0, "battery_left_pct": battery,
            "max_fence_breach_m": -5.0,
        }  # fmt: skip
        runs.append(RunResult(seed=seed, completed=True, passed=all(limits.values()),
                              limits=limits, metrics=metrics, params={},
                              exit_status="landed"))  # fmt: skip
    request = McRequest(runs=20, wind_speed="3-7", wind_from="270+-20", gusts="light")
    base = replay_base(Path("mission.plan"), Path("dem.tif"), Path("rows.geojson"), request)
    outcome = McOutcome(report={}, request=request, drone=1, cancelled=False, elapsed_s=8.0,
                        replay_base=base)  # fmt: skip
    report = summarise(runs, limits=ValidationLimits(), replay=outcome.replay)
    return dataclasses.replace(outcome, report=report)


def test_at_80x24_the_monte_carlo_summary(snap_compare, tmp_path, monkeypatch) -> None:
    """80x24 after a Monte-Carlo (fixed numbers): the summary panel in place of the sorties,
    below the map."""

    async def run_before(pilot: Pilot) -> None:
        await _planned(pilot)
        app = pilot.app
        assert isinstance(app, SprayGcsApp)
        app.show_montecarlo(_fixed_outcome())
        app.clear_notifications()
        await pilot.pause()

    assert snap_compare(_app(tmp_path, monkeypatch), terminal_size=(80, 24), run_before=run_before)
