"""MissionList: the mission's items (number, command, what it does) with the current item
highlighted and followed, and the items the vehicle reported reached ticked.

Attributes down: the app calls `show(title, rows)` when a mission is planned, uploaded, flown
or validated, and `follow(current, reached)` at each telemetry snapshot."""

from __future__ import annotations

from collections.abc import Iterable

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import DataTable, Label

from gcs.tui.mission_rows import ItemRow

CURRENT_MARK = "▶"
REACHED_MARK = "✓"
CONTEXT_ROWS = 3  # items shown above the current one
WHAT_WIDTH = 24  # fixed: an automatic width would depend on when the rows arrive


class MissionList(Vertical):
    """A title line and a table; `current` and `reached` hold what it shows (1..N)."""

    def __init__(self, *, id: str | None = None, classes: str | None = None) -> None:
        super().__init__(id=id, classes=classes)
        self.rows: tuple[ItemRow, ...] = ()
        self.current = 0
        self.reached: frozenset[int] = frozenset()

    def compose(self) -> ComposeResult:
        yield Label("mission items: no plan yet", id="items-title")
        table: DataTable[str] = DataTable(id="items-table", cursor_type="row", show_cursor=True)
        table.add_column(" ", key="mark", width=1)
        table.add_column("#", key="number", width=3)
        table.add_column("command", key="command", width=8)
        table.add_column("what", key="what", width=WHAT_WIDTH)
        yield table

    def show(self, title: str, rows: tuple[ItemRow, ...]) -> None:
        """A new list (a new mission): nothing reached, the cursor on the first item."""
        self.rows = rows
        self.current = 0
        self.reached = frozenset()
        self.query_one("#items-title", Label).update(f"{title}: {len(rows)} items")
        table = self.query_one("#items-table", DataTable)
        table.clear()
        for row in rows:
            table.add_row(" ", str(row.number), row.command, row.what, key=str(row.number))

    def follow(self, current: int, reached: Iterable[int]) -> None:
        """Mark the items reached and move the highlight to `current` (1..N), scrolling it
        into view; items outside 1..N are ignored."""
        table = self.query_one("#items-table", DataTable)
        count = len(self.rows)
        reached_now = frozenset(k for k in reached if 1 <= k <= count)
        changed = (reached_now ^ self.reached) | {self.current, current}
        self.reached = reached_now
        self.current = current if 1 <= current <= count else 0
        for number in sorted(k for k in changed if 1 <= k <= count):
            table.update_cell(str(number), "mark", self.mark(number))
        if self.current:  # highlighted, with the last items reached above it in view
            table.move_cursor(row=self.current - 1, animate=False, scroll=False)
            table.scroll_to(y=max(self.current - 1 - CONTEXT_ROWS, 0), animate=False)

    def mark(self, number: int) -> str:
        if number == self.current:
            return CURRENT_MARK
        return REACHED_MARK if number in self.reached else " "
