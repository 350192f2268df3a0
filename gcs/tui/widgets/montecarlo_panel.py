"""MonteCarloPanel: the progress of a Monte-Carlo validation, then its summary (below the map).

Attributes down: the app calls `running(...)` while the runs fly and `show(lines)` with the
summary lines of gcs.tui.montecarlo_job; the app shows and hides it (hidden until the first
Monte-Carlo of the session, `o` toggles it)."""

from __future__ import annotations

from rich.text import Text
from textual.widgets import Static


class MonteCarloPanel(Static):
    """A few lines of plain text (no markup: paths and ± stay as typed)."""

    def __init__(self, *, id: str | None = None) -> None:
        super().__init__("", id=id)
        self.lines: list[str] = []

    def running(self, drone: int, done: int, total: int, elapsed_s: float, scenario: str) -> None:
        self.show([
            f"Monte-Carlo drone {drone}: {done}/{total} runs, {elapsed_s:.0f} s elapsed "
            "(c cancels: the runs done are summarised)",
            f"scenario: {scenario}",
        ])  # fmt: skip

    def show(self, lines: list[str]) -> None:
        self.lines = list(lines)
        self.update(Text("\n".join(lines), no_wrap=False))
