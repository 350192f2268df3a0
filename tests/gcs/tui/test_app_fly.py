"""The TUI flies the uploaded mission against `gcs sim` over real UDP: the flight panel and
the map follow the telemetry, RTL (r pressed twice) brings the vehicle home, and LAND (n twice)
sets it down where it is."""

from __future__ import annotations

from textual.pilot import Pilot
from tui_helpers import errors, gcs_sim, settle, until

from gcs.tui.app import SprayGcsApp
from gcs.tui.map_raster import SPRAYED_GLYPH, VEHICLE_GLYPH
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from planner.vineyard import write_vineyard


async def _upload_and_fly(app: SprayGcsApp, pilot: Pilot, url: str) -> None:
    """Plan, upload, then f twice; returns once the first plant is sprayed."""
    await settle(app, pilot)
    await pilot.press("p")
    await settle(app, pilot)
    assert app.planned is not None
    app.query_one(ActionsPanel).set_field("connect", url)
    app.query_one("#set-params").value = True  # the fence's FENCE_* parameters
    await pilot.press("u")
    await settle(app, pilot, timeout_s=30.0)
    assert str(app.query_one("#upload-result").render()).startswith("upload: OK")
    await pilot.press("r")  # nothing flying yet: the key is inactive
    assert "fly" not in app.busy and not any("RTL" in e for e in app.events)
    await pilot.press("f")  # once: only asks
    await pilot.pause(0.2)
    assert "fly" not in app.busy and "arm and start" in app.events[-1]
    await pilot.press("f")  # twice: checks, arms and starts
    await until(pilot, lambda: app.flight is not None and app.flight.status.armed, 30)
    field_map = app.query_one(FieldMap)
    hud = str(app.query_one("#flight").render())
    assert "ARMED" in hud and "sprayed" in hud and "battery" in hud and "n land" in hud
    await until(pilot, lambda: app.flight.status.sprayed >= 1, 60)
    await until(pilot, lambda: field_map.raster.count(SPRAYED_GLYPH) >= 1, 10)
    assert field_map.raster.count(VEHICLE_GLYPH) == 1


def _app(tmp_path) -> tuple[SprayGcsApp, object]:
    scenario = write_vineyard(tmp_path, n_targets=8, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets,
                      obstacles=scenario.obstacles, home=scenario.home_arg)  # fmt: skip
    return app, scenario


async def test_fly_watch_and_rtl_from_the_tui(tmp_path) -> None:
    app, scenario = _app(tmp_path)
    with gcs_sim(scenario.dem, scenario.home_arg, speedup=10.0) as url:
        async with app.run_test(size=(160, 50)) as pilot:
            await _upload_and_fly(app, pilot, url)
            sprayed_before = app.flight.status.sprayed
            await pilot.press("r")  # once: only asks
            await pilot.pause(0.3)
            assert app.flight.status.mode == "AUTO"
            await pilot.press("r")  # twice: RTL
            await until(pilot, lambda: app.flight.status.mode == "RTL", 10)
            await settle(app, pilot, timeout_s=90.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith("flight: NOT completed (landed)"), result
            status = app.flight.status
            assert sprayed_before <= status.sprayed < status.plants_total
            assert not status.armed and status.distance_home_m < 1.5  # home again
            assert not errors(app)
            assert any("sent: return to launch" in line for line in app.events)


async def test_land_sets_the_vehicle_down_where_it_is(tmp_path) -> None:
    app, scenario = _app(tmp_path)
    with gcs_sim(scenario.dem, scenario.home_arg, speedup=10.0) as url:
        async with app.run_test(size=(160, 50)) as pilot:
            await _upload_and_fly(app, pilot, url)
            await pilot.press("n", "n")
            await until(pilot, lambda: app.flight.status.mode == "LAND", 10)
            where = app.flight.vehicle_xy
            await settle(app, pilot, timeout_s=90.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith("flight: NOT completed (landed)"), result
            status = app.flight.status
            assert not status.armed  # landed (on the slope: its height above home varies)
            assert status.distance_home_m > 2.0  # down in the field, not at home
            assert where is not None and app.flight.vehicle_xy is not None
            dx = app.flight.vehicle_xy[0] - where[0]
            dy = app.flight.vehicle_xy[1] - where[1]
            assert (dx * dx + dy * dy) ** 0.5 < 3.0  # straight down (the brake run aside)
            assert not errors(app)
            assert any("sent: land here (LAND)" in line for line in app.events)
