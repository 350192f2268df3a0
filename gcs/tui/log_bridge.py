"""While the TUI runs, log records go to the screen as notifications instead of stderr (which
would scribble over the terminal UI): warnings and errors as toasts, the rest to Textual's log."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from textual.app import App

from gcs.tui.messages import LogLine


class NotifyHandler(logging.Handler):
    """Posts each record (at `level` or above) to the app as a LogLine message; thread-safe."""

    def __init__(self, app: App[Any], level: int = logging.WARNING) -> None:
        super().__init__(level)
        self.app = app

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = f"{record.name}: {record.getMessage()}"  # one line, never a traceback
            self.app.post_message(LogLine(record.levelno, text))
        except Exception:  # a handler must never raise
            self.handleError(record)


@contextmanager
def log_to_app(app: App[Any], level: int = logging.WARNING) -> Iterator[NotifyHandler]:
    """Swap the root logger's stream handlers for a NotifyHandler until the block ends."""
    root = logging.getLogger()
    streams = [
        h for h in root.handlers
        if isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
    ]  # fmt: skip
    for h in streams:
        root.removeHandler(h)
    handler = NotifyHandler(app, level)
    root.addHandler(handler)
    try:
        yield handler
    finally:
        root.removeHandler(handler)
        for h in streams:
            root.addHandler(h)
