"""The TUI's Monte-Carlo validation (M M): the summary panel shows gcs.validate.montecarlo's
numbers for the same seeds, fits 80x24, replays its worst run, and c keeps the runs done."""

from __future__ import annotations

import re
import shlex
import time
from pathlib import Path

import pytest
from tui_helpers import errors, settle, until

from gcs.tui.app import SprayGcsApp
from gcs.tui.montecarlo_job import LIMIT_NAMES, McOutcome, McRequest
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.help_screen import HelpScreen
from gcs.tui.widgets.montecarlo_panel import MonteCarloPanel
from gcs.tui.widgets.params_form import ParamsForm
from gcs.tui.widgets.plan_summary import PlanSummary
from planner.vineyard import write_vineyard

pytest.importorskip("gcs.validate.montecarlo")

#: 5 plants, planned 0.55 m from the canopy at 3.4 m: in 4-14 m/s severe gusts from any
#: westerly bearing one run of seeds 0-5 (seed 4) comes within 0.5 m of a vine row
PARAMS = {"clearance_m": "0.55", "spray_height_m": "3.4"}
MC = {"mc-runs": "6", "mc-wind": "4-14", "mc-from": "270+-90", "mc-gusts": "severe"}
_PCT = r"(\d+\.\d)% \((\d+\.\d)-(\d+\.\d)%\) (\d+)/(\d+)"


def _app(folder: Path, monkeypatch: pytest.MonkeyPatch) -> tuple[SprayGcsApp, object]:
    scenario = write_vineyard(folder / "v", n_targets=5, seed=2)
    monkeypatch.chdir(folder)  # s writes mission.plan here
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets, obstacles=scenario.obstacles,
                      home=scenario.home_arg)  # fmt: skip
    return app, scenario


def _same(parsed: tuple[str, ...], interval: dict[str, object]) -> None:
    """The panel's 'p% (low-high%) passed/runs' is the library's interval, to 0.1 %."""
    p, low, high, passed, runs = parsed
    for shown, key in ((p, "p"), (low, "low"), (high, "high")):
        assert abs(float(shown) - 100 * float(interval[key])) <= 0.051, (key, shown, interval)  # type: ignore[arg-type]
    assert (int(passed), int(runs)) == (interval["passed"], interval["runs"])


async def test_the_summary_panel_shows_the_library_summary_at_80x24(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from gcs.mission.files import read_mission
    from gcs.validate.montecarlo import load_problem, monte_carlo, run_one

    app, scenario = _app(tmp_path, monkeypatch)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(app, pilot)
        for key, value in PARAMS.items():
            app.query_one(ParamsForm).set_value(key, value)
        await pilot.press("p")
        await settle(app, pilot)
        assert app.planned is not None and errors(app) == []
        actions = app.query_one(ActionsPanel)
        for key, value in MC.items():
            actions.set_field(key, value)
        await pilot.press("M")  # the first press says what would fly
        await pilot.pause()
        assert "montecarlo" not in app.busy
        assert "6 Monte-Carlo runs of drone 1 (wind 4-14 m/s from 270±90°" in app.events[-1]
        await pilot.press("M")
        await settle(app, pilot, timeout_s=60.0)
        assert errors(app) == [] and app.montecarlo is not None, app.events
        lines = app.query_one(MonteCarloPanel).lines

        # the library, the same mission and seeds, its own serial loop
        mission = app.planned.result.missions[0]
        request = McRequest(runs=6, wind_speed="4-14", wind_from="270+-90", gusts="severe")
        problem = load_problem(mission, dem_path=scenario.dem, obstacles_path=scenario.obstacles)  # type: ignore[attr-defined]
        expected = monte_carlo(problem, request.scenario(), runs=6, serial=True).report

        head = re.fullmatch(r"Monte-Carlo drone 1: 6 runs in [\d.]+ s, success " + _PCT, lines[0])
        assert head, lines[0]
        _same(head.groups(), expected["success"])
        assert lines[1] == "scenario: wind 4-14 m/s from 270±90°, severe gusts, seeds 0-5"
        shown = {m.group(1): m.groups()[1:] for line in lines[2:5]
                 for m in re.finditer(r"([a-z-]+) +" + _PCT, line)}  # fmt: skip
        assert set(shown) == set(LIMIT_NAMES.values())
        for key, name in LIMIT_NAMES.items():
            _same(shown[name], expected["limits"][key])
        worst = expected["worst_runs"]
        assert expected["success"]["passed"] < 6 and worst[0]["broken"]  # the case is a mix
        assert lines[5].startswith("worst seeds: ")
        listed = re.findall(r"(\d+) ([a-z,-]+) \(([+-]\d+\.\d\d)\)", lines[5])
        assert [int(s) for s, _, _ in listed] == [w["seed"] for w in worst[:3]]
        for (_, broken, margin), w in zip(listed, worst, strict=False):
            assert broken == (",".join(LIMIT_NAMES[k] for k in w["broken"]) or "passed")
            assert abs(float(margin) - w["margin"]) <= 0.0051
        assert "obstacles" in listed[0][1]

        # the event log's one line, and the panel fits below the map at 80x24
        assert any(f"success {head.group(1)}% (95% interval" in e and "worst seed" in e
                   for e in app.events[-2:])  # fmt: skip
        panel = app.query_one(MonteCarloPanel)
        await until(pilot, lambda: panel.region.height >= len(lines))
        assert panel.region.bottom <= 23 and panel.region.height <= 10  # above the footer
        assert app.query_one(FieldMap).size.height >= 8
        assert not app.query_one(PlanSummary).display  # short terminal: in place of the sorties
        await pilot.press("o")
        await pilot.pause()
        assert not panel.display and app.query_one(PlanSummary).display

        # the replay command replays the worst run once s has saved the mission
        replay = " ".join(lines[6:]).split(": ", 1)
        assert replay[0] == "replay (save it with s first)"
        await pilot.press("s")
        await pilot.pause()
        argv = shlex.split(replay[1])
        from gcs.cli import build_parser

        args = build_parser().parse_args(argv[1:])
        assert (args.seed, args.plots) == (str(worst[0]["seed"]), f"replay-{worst[0]['seed']}")
        assert (args.wind_speed, args.wind_from, args.gusts) == ("4-14", "270+-90", "severe")
        saved = load_problem(read_mission(args.mission), dem_path=args.dem,
                             obstacles_path=args.obstacles)  # fmt: skip
        again = run_one(saved, request.scenario(), int(args.seed))
        assert again.metrics == worst[0]["metrics"] and not again.passed


async def test_c_cancels_and_the_runs_done_are_summarised(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    app, _ = _app(tmp_path, monkeypatch)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(app, pilot)
        await pilot.press("p")
        await settle(app, pilot)
        actions = app.query_one(ActionsPanel)
        actions.set_field("mc-runs", "abc")
        await pilot.press("M")
        await pilot.pause()
        assert errors(app) == ["monte-carlo runs: 'abc' is not a whole number"]
        actions.set_field("mc-runs", "500")  # minutes of runs: only the cancel ends it soon
        await pilot.press("M", "M")
        panel = app.query_one(MonteCarloPanel)
        def counting() -> bool:
            m = re.match(r"Monte-Carlo drone 1: (\d+)/500 runs, \d+ s elapsed", panel.lines[0])
            return m is not None and int(m.group(1)) >= 2

        await until(pilot, counting, timeout_s=20.0)
        await pilot.press("f")  # no real flight while the runs hold the CPU
        await pilot.pause()
        assert errors(app)[-1].startswith("a Monte-Carlo validation is running: wait for it")
        started = time.monotonic()
        await pilot.press("c")
        await settle(app, pilot, timeout_s=10.0)
        assert time.monotonic() - started < 5.0
        outcome = app.montecarlo
        assert isinstance(outcome, McOutcome) and outcome.cancelled
        runs = outcome.report["runs"]
        assert 2 <= runs < 500
        seeds = [w["seed"] for w in outcome.report["worst_runs"]]
        assert len(set(seeds)) == len(seeds) == min(runs, 5) and max(seeds) < runs  # 0..runs-1
        assert outcome.report["success"]["runs"] == runs
        assert f"{runs} runs (cancelled: {runs} of 500)" in panel.lines[0]
        assert f"cancelled after {runs} of 500 runs" in str(
            app.query_one("#montecarlo-result").render()
        )
        await pilot.press("question_mark")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        keys = str(app.screen.query_one("#help-keys").render())
        assert "M M" in keys and "Monte-Carlo" in keys


async def test_the_runs_of_a_plan_replaced_while_they_fly_are_not_shown(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    app, _ = _app(tmp_path, monkeypatch)
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(app, pilot)
        await pilot.press("p")
        await settle(app, pilot)
        app.query_one(ActionsPanel).set_field("mc-runs", "500")
        panel = app.query_one(MonteCarloPanel)
        await pilot.press("M", "M")
        await until(pilot, lambda: "montecarlo" in app.busy and "/500 runs" in panel.lines[0])
        await pilot.press("p")
        await until(pilot, lambda: "plan" not in app.busy, timeout_s=30.0)
        await pilot.press("c")
        await settle(app, pilot, timeout_s=10.0)
        assert app.montecarlo is None and not panel.display
        assert "monte-carlo of the previous plan" in app.events[-1]
        assert str(app.query_one("#montecarlo-result").render()) == (
            "monte-carlo: not run on this plan"
        )
