"""The Fly screen's mission item list: the operator's words for each item of a built mission
(take-off, plants sprayed, a refill landing or hover at the depot, RTL), and the widget
following the current item and ticking the reached ones."""

from __future__ import annotations

import numpy as np
import pytest
from textual.app import App, ComposeResult

from gcs.mission.build import MissionLeg, build_mission
from gcs.tui.mission_rows import mission_rows
from gcs.tui.widgets.mission_list import CURRENT_MARK, REACHED_MARK, MissionList
from planner.geo import GeoOrigin

ORIGIN = GeoOrigin(lat_deg=45.0, lon_deg=7.0, alt_m=200.0)


def _mission(refill: str):
    legs = [
        MissionLeg(path_enu=np.array([[3.0, 4.0, 6.0]]), target_enu=np.array([10.0, 5.0, 3.0]),
                   target_id="T1", hover_s=4.0, litres=0.2, refill_after=True),
        MissionLeg(path_enu=np.zeros((0, 3)), target_enu=np.array([12.0, 9.0, 3.0]),
                   target_id="T12", hover_s=2.5, litres=0.3),
    ]  # fmt: skip
    return build_mission(origin=ORIGIN, home_ground_amsl_m=200.0, legs=legs, takeoff_alt_m=10.0,
                         speed_m_s=4.0, refill=refill, refill_time_s=30.0)  # fmt: skip


def test_every_item_is_numbered_and_said_in_the_operators_words() -> None:
    mission = _mission("land")
    rows = mission_rows(mission)
    assert [r.number for r in rows] == list(range(1, len(mission.items) + 1))
    what = [r.what for r in rows]
    assert what[0] == "take-off 10 m" and rows[0].command == "TAKEOFF"
    assert what[1] == "speed 4 m/s"
    assert what.count("spray plant T1 4 s") == 1 and what.count("spray plant T12 2.5 s") == 1
    assert "over plant T1" in what and "pump on (T12)" in what and "pump off" in what
    land = what.index("land at depot: refill")
    assert rows[land].command == "LAND"
    assert what[land - 1] == "to the depot"
    assert what[land + 1] == "take-off 10 m (refilled)"
    assert what[-1].startswith("RTL") and rows[-1].command == "RTL"
    # the hover with the pump on comes after the plant's spray-on, as the vehicle flies it
    hover = what.index("spray plant T1 4 s")
    assert what.index("pump on (T1)") < hover < what.index("land at depot: refill")


def test_a_loiter_refill_is_a_refill_at_the_depot() -> None:
    rows = mission_rows(_mission("loiter"))
    assert "refill at depot (hover 30 s)" in [r.what for r in rows]
    assert not any(r.command == "LAND" for r in rows)


class _ListApp(App[None]):
    def compose(self) -> ComposeResult:
        yield MissionList(id="items")


async def test_the_list_follows_the_current_item_and_ticks_the_reached_ones() -> None:
    rows = mission_rows(_mission("land"))
    app = _ListApp()
    async with app.run_test(size=(60, 12)) as pilot:
        widget = app.query_one(MissionList)
        widget.show("drone 1 (flight)", rows)
        await pilot.pause()
        table = widget.query_one("#items-table")
        assert table.row_count == len(rows)
        assert "drone 1 (flight): " in str(widget.query_one("#items-title").render())
        last = len(rows)
        widget.follow(last - 1, [1, 3, 5])
        await pilot.pause()
        assert table.cursor_row == last - 2  # the current item highlighted, scrolled into view
        assert table.get_cell(str(last - 1), "mark") == CURRENT_MARK
        marks = [table.get_cell(str(k), "mark") for k in (1, 2, 3)]
        assert marks == [REACHED_MARK, " ", REACHED_MARK]
        assert table.scroll_offset.y > 0
        widget.follow(2, [1])  # a fresh report: only what it says stays marked
        await pilot.pause()
        assert table.get_cell(str(last - 1), "mark") == " "
        assert table.get_cell("3", "mark") == " " and table.get_cell("2", "mark") == CURRENT_MARK
        widget.follow(0, [99])  # outside 1..N: nothing current, nothing marked
        assert widget.current == 0 and widget.reached == frozenset()


@pytest.mark.parametrize("refill", ["land", "loiter"])
def test_rows_of_px4_missions_count_the_same(refill: str) -> None:
    mission = _mission(refill)
    px4 = type(mission)(items=mission.items, home_lat_deg=mission.home_lat_deg,
                        home_lon_deg=mission.home_lon_deg, home_alt_m=mission.home_alt_m,
                        firmware="px4", spray_targets=mission.spray_targets)  # fmt: skip
    assert mission_rows(px4) == mission_rows(mission)  # numbering is the mission's own
