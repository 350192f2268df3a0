"""Log records reach the screen as notifications (not stderr) while the TUI runs."""

from __future__ import annotations

import logging

from textual.app import App

from gcs.tui.log_bridge import log_to_app
from gcs.tui.messages import LogLine


class _Recorder(App[None]):
    def __init__(self) -> None:
        super().__init__()
        self.lines: list[tuple[int, str]] = []

    def on_log_line(self, message: LogLine) -> None:
        self.lines.append((message.level, message.text))


async def test_warnings_become_messages_and_stderr_handlers_come_back() -> None:
    root = logging.getLogger()
    stream = logging.StreamHandler()
    root.addHandler(stream)
    app = _Recorder()
    try:
        async with app.run_test() as pilot:
            with log_to_app(app):
                assert stream not in root.handlers
                logging.getLogger("planner.terrain").warning("columns %d", 7)
                logging.getLogger("x").info("too quiet to show")
                try:
                    raise ValueError("boom")
                except ValueError:
                    logging.getLogger("y").exception("failed")
                await pilot.pause()
            assert stream in root.handlers
        assert app.lines == [(logging.WARNING, "planner.terrain: columns 7"),
                             (logging.ERROR, "y: failed")]  # fmt: skip
    finally:
        root.removeHandler(stream)
