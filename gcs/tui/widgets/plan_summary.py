"""PlanSummary: the table of sorties and a line of plan totals."""

from __future__ import annotations

from typing import Any

from textual.app import ComposeResult
from textual.containers import Vertical
from textual.widgets import DataTable, Static

COLUMNS = ("drone", "trip", "targets", "litres", "length m", "time min")


def totals_text(report: dict[str, Any]) -> str:
    """One line of totals from a plan report (gcs.mission.planning.plan_report)."""
    return (
        f"{report['targets']} targets, {report['litres']:.2f} L, {len(report['sorties'])} "
        f"sortie(s) by {report['drones']} drone(s), solver {report['solver']} | tour "
        f"{report['tour_length_m']:.1f} m, path {report['path_length_m']:.1f} m, "
        f"{report['detoured_legs']} legs detoured | planning {report['planning_time_s']:.2f} s "
        f"(tsp {report['tsp_time_s']:.2f} s, paths {report['path_time_s']:.2f} s) | "
        f"{report['items']} mission items"
    )


class PlanSummary(Vertical):
    """Attributes down: the app calls `show(report)` with a plan report, or `clear()`."""

    def compose(self) -> ComposeResult:
        table: DataTable[str] = DataTable(id="sorties", cursor_type="row", zebra_stripes=True)
        table.add_columns(*COLUMNS)
        yield table
        yield Static("no plan yet: press p to plan", id="totals")

    def show(self, report: dict[str, Any]) -> None:
        table = self.query_one("#sorties", DataTable)
        table.clear()
        for s in report["sorties"]:
            table.add_row(
                str(s["drone"]), str(s["trip"]), str(len(s["targets"])), f"{s['litres']:.2f}",
                f"{s['length_m']:.0f}", f"{s['flight_time_s'] / 60.0:.1f}",
            )  # fmt: skip
        self.query_one("#totals", Static).update(totals_text(report))

    def clear(self) -> None:
        self.query_one("#sorties", DataTable).clear()
        self.query_one("#totals", Static).update("no plan yet: press p to plan")
