"""The TUI on a small terminal (80x24), its help screen, its event log and cancelling a wait."""

from __future__ import annotations

import time

from tui_helpers import errors, settle

from gcs.tui.app import SprayGcsApp
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.help_screen import HelpScreen


async def test_at_80x24_the_map_comes_first_and_help_and_log_open() -> None:
    app = SprayGcsApp()
    async with app.run_test(size=(80, 24)) as pilot:
        await settle(app, pilot)
        side = app.query_one("#side")
        assert not side.display  # folded: the map has the width
        field_map = app.query_one(FieldMap)
        assert field_map.size.width >= 76 and field_map.size.height >= 8
        assert not app.query_one("#events").display
        await pilot.press("p")
        await settle(app, pilot)
        assert app.planned is not None and errors(app) == []
        await pilot.press("question_mark")
        await pilot.pause()
        assert isinstance(app.screen, HelpScreen)
        keys = str(app.screen.query_one("#help-keys").render())
        assert "validate" in keys and "cancel" in keys
        assert "(LAND)" in keys and "return to launch" in keys and "arm and start" in keys
        flying = str(app.screen.query_one("#help-flying").render())
        assert "slide to start" in flying and "DISARM_DELAY" in flying  # why f does both
        await pilot.press("escape")
        await pilot.pause()
        assert not isinstance(app.screen, HelpScreen)
        await pilot.press("l")
        await pilot.pause()
        log_widget = app.query_one("#events")
        assert log_widget.display and log_widget.size.height >= 3
        assert any("plan ready" in line for line in app.events)
        await pilot.press("m")
        await pilot.pause()
        assert side.display


async def test_errors_stay_in_the_event_log() -> None:
    app = SprayGcsApp()
    async with app.run_test(size=(160, 50)) as pilot:
        await settle(app, pilot)
        app.error("something the operator must read later")
        await pilot.pause()
        assert app.events[-1].endswith("error: something the operator must read later")
        lines = app.query_one("#events").lines
        assert any("something the operator must read later" in line for line in lines)


async def test_c_cancels_an_upload_waiting_for_a_heartbeat() -> None:
    from sitl_helpers import free_udp_port

    app = SprayGcsApp()
    async with app.run_test(size=(160, 50)) as pilot:
        await settle(app, pilot)
        await pilot.press("p")
        await settle(app, pilot)
        panel = app.query_one(ActionsPanel)
        panel.set_field("connect", f"udpout:127.0.0.1:{free_udp_port()}")
        app.upload_timeout_s = 60.0  # nobody answers: only the cancel can end it soon
        started = time.monotonic()
        await pilot.press("u")
        await pilot.pause(0.5)
        assert "upload" in app.busy
        await pilot.press("c")
        await settle(app, pilot, timeout_s=10.0)
        assert time.monotonic() - started < 5.0
        line = str(app.query_one("#upload-result").render())
        assert line.startswith("upload: FAILED") and "cancel" in line
