"""The Fly screen flies a mission to its end against `gcs sim` over real UDP: the map (vehicle,
flown track, sprayed plants), the HUD and the mission item list follow the telemetry; b twice
pauses (BRAKE: the vehicle holds, nothing more is sprayed), g twice goes on (AUTO) and the
mission completes with every plant sprayed (slow); a short mission to the end (default)."""

from __future__ import annotations

import math

import pytest
from tui_helpers import errors, gcs_sim, settle, until

from gcs.tui.app import SprayGcsApp
from gcs.tui.map_raster import SPRAYED_GLYPH, VEHICLE_GLYPH
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.mission_list import REACHED_MARK, MissionList
from planner.vineyard import write_vineyard

SPEEDUP = 10.0
PLANTS = 3


@pytest.mark.slow  # ~15 s: a whole mission at 10x real time, after the pause
async def test_a_mission_flown_to_the_end_with_pause_and_resume(tmp_path) -> None:
    scenario = write_vineyard(tmp_path, n_targets=PLANTS, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets,
                      obstacles=scenario.obstacles, home=scenario.home_arg)  # fmt: skip
    with gcs_sim(scenario.dem, scenario.home_arg, speedup=SPEEDUP) as url:
        async with app.run_test(size=(160, 50)) as pilot:
            await settle(app, pilot)
            await pilot.press("p")
            await settle(app, pilot)
            planned = app.planned
            assert planned is not None and len(planned.result.missions) == 1
            mission = planned.result.missions[0]
            app.query_one(ActionsPanel).set_field("connect", url)
            app.query_one("#set-params").value = True
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            assert str(app.query_one("#upload-result").render()).startswith("upload: OK")

            field_map = app.query_one(FieldMap)
            seen: list[tuple[int, str]] = []  # (track points, HUD text) at each map update
            app.watch(field_map, "map_layers", lambda layers: seen.append(
                (len(layers.flown_xy), str(app.query_one("#flight").render()))), init=False)
            assert not app.check_action("flight_action", ("pause",))  # not flying: inactive
            await pilot.press("f", "f")
            await until(pilot, lambda: app.flight is not None and app.flight.status.armed, 30)
            assert app.check_action("flight_action", ("pause",))
            assert not app.check_action("plan", ())  # no re-planning under a flying vehicle
            await until(pilot, lambda: app.flight.status.mode == "AUTO", 10)

            # pause early in the mission: BRAKE, the vehicle holds and sprays nothing more
            await pilot.press("b")
            assert "press again" in app.events[-1]  # one press only asks
            await pilot.press("b")
            await until(pilot, lambda: app.flight.status.mode == "BRAKE", 10)
            await pilot.pause(0.5)  # 5 simulated seconds: the brake has stopped it
            held, sprayed = app.flight.vehicle_xy, app.flight.status.sprayed
            await pilot.pause(0.5)
            assert app.flight.status.mode == "BRAKE" and app.flight.vehicle_xy is not None
            assert math.dist(held, app.flight.vehicle_xy) < 0.3
            assert app.flight.status.sprayed == sprayed < PLANTS
            assert f"item {app.flight.status.item}/" in str(app.query_one("#flight").render())

            # go on: AUTO resumes at the current item and the mission completes
            await pilot.press("g", "g")
            await until(pilot, lambda: app.flight.status.mode == "AUTO", 10)
            await settle(app, pilot, timeout_s=60.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith(f"flight: completed: {PLANTS}/{PLANTS} plants"), result
            assert not errors(app)
            assert any("sent: pause (BRAKE)" in e for e in app.events)
            assert any("sent: continue (AUTO)" in e for e in app.events)
            assert not app.check_action("flight_action", ("rtl",))  # landed: keys inactive

            # the map and the HUD moved with the flight
            tracks = [n for n, _ in seen]
            assert tracks == sorted(tracks) and tracks[-1] >= 10
            assert len({hud for _, hud in seen}) >= 5
            assert f"sprayed {PLANTS}/{PLANTS}" in seen[-1][1]
            route = planned.result.route
            rows, cols = field_map.raster.projection.cell_of(route.spray_points_enu[:, :2])
            cells = len(set(zip(rows.tolist(), cols.tolist(), strict=True)))
            await until(pilot, lambda: field_map.raster.count(SPRAYED_GLYPH) == cells, 5)
            assert field_map.raster.count(VEHICLE_GLYPH) == 1

            # the item list: every plant's hover ticked, the current item followed to the end
            items = app.query_one(MissionList)
            assert len(items.rows) == len(mission.items)
            hovers = [r.number for r in items.rows if r.what.startswith("spray plant")]
            assert len(hovers) == PLANTS and set(hovers) <= items.reached
            table = items.query_one("#items-table")
            assert all(table.get_cell(str(k), "mark") == REACHED_MARK for k in hovers)
            assert items.current == app.flight.status.item > hovers[-1]
            assert table.cursor_row == items.current - 1


async def test_a_short_mission_flown_to_the_end(tmp_path) -> None:
    """Two plants at 10x real time, no pause: the whole flight in the default suite."""
    scenario = write_vineyard(tmp_path, n_targets=2, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets,
                      obstacles=scenario.obstacles, home=scenario.home_arg)  # fmt: skip
    with gcs_sim(scenario.dem, scenario.home_arg, speedup=10.0) as url:
        async with app.run_test(size=(160, 50)) as pilot:
            await settle(app, pilot)
            await pilot.press("p")
            await settle(app, pilot)
            assert app.planned is not None
            app.query_one(ActionsPanel).set_field("connect", url)
            app.query_one("#set-params").value = True
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            field_map = app.query_one(FieldMap)
            huds: list[str] = []
            app.watch(field_map, "map_layers", lambda _layers: huds.append(
                str(app.query_one("#flight").render())), init=False)  # fmt: skip
            await pilot.press("f", "f")
            await settle(app, pilot, timeout_s=60.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith("flight: completed: 2/2 plants"), result
            assert not errors(app)
            assert len(set(huds)) >= 3 and "sprayed 2/2" in huds[-1]
            assert field_map.raster.count(VEHICLE_GLYPH) == 1
            assert field_map.raster.count(SPRAYED_GLYPH) >= 1
            assert len(field_map.map_layers.flown_xy) >= 5
            items = app.query_one(MissionList)
            hovers = [r.number for r in items.rows if r.what.startswith("spray plant")]
            assert len(hovers) == 2 and set(hovers) <= items.reached
