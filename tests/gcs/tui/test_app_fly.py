"""The TUI flies the uploaded mission against a `gcs sim` over real UDP: the flight panel and
the map follow the telemetry, and RTL (pressed twice) brings the vehicle home."""

from __future__ import annotations

from tui_helpers import errors, settle, until

from gcs.tui.app import SprayGcsApp
from gcs.tui.map_raster import SPRAYED_GLYPH, VEHICLE_GLYPH
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from planner.vineyard import write_vineyard
from sim.sitl.modes import Mode
from sim.sitl.sitl import Sitl, build_autopilot


async def test_fly_watch_and_rtl_from_the_tui(tmp_path) -> None:
    from sitl_helpers import free_udp_port

    scenario = write_vineyard(tmp_path, n_targets=8, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets,
                      obstacles=scenario.obstacles, home=scenario.home_arg)  # fmt: skip
    port = free_udp_port()
    home = (scenario.home_lat_deg, scenario.home_lon_deg)
    autopilot = build_autopilot(home_lat_lon=home, dem_path=str(scenario.dem), model="kinematic")
    sitl = Sitl(autopilot, f"udpin:127.0.0.1:{port}", speedup=5.0)
    sitl.start()
    try:
        async with app.run_test(size=(160, 50)) as pilot:
            await settle(app, pilot)
            await pilot.press("p")
            await settle(app, pilot)
            assert app.planned is not None
            panel = app.query_one(ActionsPanel)
            panel.set_field("connect", f"udpout:127.0.0.1:{port}")
            app.query_one("#set-params").value = True  # the fence's FENCE_* parameters
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            assert str(app.query_one("#upload-result").render()).startswith("upload: OK")

            await pilot.press("r")  # nothing flying yet: a note, no action
            assert "fly" not in app.busy
            await pilot.press("f")  # once: only asks
            await pilot.pause(0.2)
            assert "fly" not in app.busy
            await pilot.press("f")  # twice: checks, arms and starts
            await until(pilot, lambda: app.flight is not None and app.flight.status.armed, 30)
            field_map = app.query_one(FieldMap)
            hud = str(app.query_one("#flight").render())
            assert "ARMED" in hud and "sprayed" in hud and "battery" in hud
            await until(pilot, lambda: app.flight.status.sprayed >= 1, 60)
            await until(pilot, lambda: field_map.raster.count(SPRAYED_GLYPH) >= 1, 10)
            assert field_map.raster.count(VEHICLE_GLYPH) == 1
            sprayed_before = app.flight.status.sprayed
            await pilot.press("r")  # once: only asks
            await pilot.pause(0.3)
            assert autopilot.mode != Mode.RTL
            await pilot.press("r")  # twice: RTL
            await until(pilot, lambda: autopilot.mode == Mode.RTL, 10)
            await settle(app, pilot, timeout_s=90.0)
            result = str(app.query_one("#flight-result").render())
            assert result.startswith("flight: NOT completed"), result
            assert app.flight.status.sprayed < app.flight.status.plants_total
            assert app.flight.status.sprayed >= sprayed_before
            assert not errors(app)
            assert any("sent: return to launch" in line for line in app.events)
    finally:
        sitl.stop()
