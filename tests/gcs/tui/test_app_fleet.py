"""Two drones on one link (`gcs sim` with a vehicle at each plan's pad, system ids 1 and 2):
the drone field picks the vehicle for upload and flight (drone k is system k), and while drone 2
flies the map shows drone 1 too, in its drone's colour."""

from __future__ import annotations

import pytest
from tui_helpers import errors, gcs_sim, settle, until

from gcs.tui.app import SprayGcsApp
from gcs.tui.map_raster import DRONE_BASE, VEHICLE_GLYPH
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.mission_list import MissionList
from gcs.tui.widgets.params_form import ParamsForm
from planner.vineyard import write_vineyard


@pytest.mark.slow  # ~12 s: two uploads and a flight
async def test_two_drones_on_one_link_upload_fly_and_show_both(tmp_path) -> None:
    scenario = write_vineyard(tmp_path, n_targets=8, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets, obstacles=scenario.obstacles,
                      home=scenario.home_arg, mission_path=str(tmp_path / "m.plan"))  # fmt: skip
    async with app.run_test(size=(160, 50)) as pilot:
        await settle(app, pilot)
        app.query_one(ParamsForm).set_value("drones", "2")
        await pilot.press("p")
        await settle(app, pilot)
        planned = app.planned
        assert planned is not None and len(planned.result.missions) == 2
        await pilot.press("s")
        await pilot.pause()
        plans = (tmp_path / "m-1.plan", tmp_path / "m-2.plan")
        assert all(p.is_file() for p in plans)
        with gcs_sim(scenario.dem, speedup=10.0, plans=plans) as url:
            panel = app.query_one(ActionsPanel)
            panel.set_field("connect", url)
            app.query_one("#set-params").value = True
            for drone in (1, 2):
                panel.set_field("drone", str(drone))
                await pilot.press("u")
                await settle(app, pilot, timeout_s=30.0)
                line = str(app.query_one("#upload-result").render())
                items = len(planned.result.missions[drone - 1].items)
                assert line.startswith(f"upload: OK: {items} items"), line
                assert f"vehicle {drone} in" in line  # drone k went to system k
            await pilot.press("f", "f")  # drone 2, the one in the field
            await until(pilot, lambda: app.flight is not None and app.flight.status.armed, 30)
            assert app.flight.drone == 2
            assert str(app.query_one("#flight").render()).startswith("drone 2  ")
            await until(pilot, lambda: len(app.flight.others) == 1, 10)
            (other, pad_xy), = app.flight.others
            assert other == 1
            pad = planned.result.route.sorties[0].track_enu()[0, :2]  # drone 1's pad
            assert abs(pad_xy[0] - pad[0]) < 1.0 and abs(pad_xy[1] - pad[1]) < 1.0
            field_map = app.query_one(FieldMap)
            await until(pilot, lambda: field_map.raster.count(VEHICLE_GLYPH) == 2, 20)
            row, col = field_map.raster.projection.cell_of(pad_xy)
            assert field_map.raster.fg[row, col] == DRONE_BASE  # drone 1's colour
            assert "other drones" in str(app.query_one("#legend").render())
            await pilot.press("r", "r")
            await until(pilot, lambda: app.flight.status.mode == "RTL", 10)
            await settle(app, pilot, timeout_s=60.0)
            assert not errors(app)


@pytest.mark.slow  # ~20 s: two whole missions at 10x real time
async def test_both_drones_fly_at_once_and_complete(tmp_path) -> None:
    """F twice: both drones checked, armed and started (their staggered starts scaled to the
    SITL's speed-up), both on the map, ] switches the HUD and the item list between them, and
    both missions complete."""
    scenario = write_vineyard(tmp_path, n_targets=6, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets, obstacles=scenario.obstacles,
                      home=scenario.home_arg, mission_path=str(tmp_path / "m.plan"))  # fmt: skip
    app.start_delay_scale = 0.1  # the SITL runs 10x real time
    async with app.run_test(size=(160, 50)) as pilot:
        await settle(app, pilot)
        app.query_one(ParamsForm).set_value("drones", "2")
        await pilot.press("p")
        await settle(app, pilot)
        planned = app.planned
        assert planned is not None and len(planned.result.missions) == 2
        await pilot.press("s")
        await pilot.pause()
        plans = (tmp_path / "m-1.plan", tmp_path / "m-2.plan")
        with gcs_sim(scenario.dem, speedup=10.0, plans=plans) as url:
            panel = app.query_one(ActionsPanel)
            panel.set_field("connect", url)
            app.query_one("#set-params").value = True
            for drone in (1, 2):
                panel.set_field("drone", str(drone))
                await pilot.press("u")
                await settle(app, pilot, timeout_s=30.0)
                assert str(app.query_one("#upload-result").render()).startswith("upload: OK")
            panel.set_field("drone", "1")
            await pilot.press("F")
            assert "fly" not in app.busy  # once: only asks
            await pilot.press("F")
            await until(pilot, lambda: {1, 2} <= set(app.flights), 40)
            field_map = app.query_one(FieldMap)
            await until(pilot, lambda: field_map.raster.count(VEHICLE_GLYPH) == 2, 20)
            assert str(app.query_one("#flight").render()).startswith("drone 1  ")
            assert "drone 2 " in str(app.query_one("#flight").render())  # the others' line
            await pilot.press("right_square_bracket")  # watch drone 2
            items = app.query_one(MissionList)
            assert len(items.rows) == len(planned.result.missions[1].items)
            await until(pilot, lambda: str(app.query_one("#flight").render())
                        .startswith("drone 2  "), 5)  # fmt: skip
            await settle(app, pilot, timeout_s=90.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith("flight: 2/2 drones completed"), result
            assert not errors(app)
            total = sum(v.status.plants_total for v in app.flights.values())
            assert sum(v.status.sprayed for v in app.flights.values()) == total == 6
