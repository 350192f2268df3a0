"""pymavlink's mavwp (MAVProxy's and DroneKit's waypoint loader, written by nobody here) reads
our QGC WPL 110 files, and we read what it writes: the demo vineyard's spraying mission both
ways, item by item."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from pymavlink import mavwp

from gcs.mission.files import read_wpl, write_wpl
from gcs.mission.items import Mission
from gcs.mission.planning import PlanRequest, plan


@pytest.fixture(scope="module")
def demo_mission(vineyard) -> Mission:
    request = PlanRequest(dem=vineyard.dem, targets=vineyard.targets,
                          obstacles=vineyard.obstacles,
                          home=(vineyard.home_lat_deg, vineyard.home_lon_deg))  # fmt: skip
    return plan(request).missions[0]


def _same(ours: float, theirs: float, tol: float) -> bool:
    return (math.isnan(ours) and math.isnan(theirs)) or abs(ours - theirs) <= tol


def test_mavwp_loads_our_wpl_item_for_item(demo_mission: Mission, tmp_path: Path) -> None:
    path = write_wpl(demo_mission, tmp_path / "mission.waypoints")
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(demo_mission.items) + 1  # home is row 0
    home = loader.wp(0)
    assert (home.x, home.y) == pytest.approx((demo_mission.home_lat_deg,
                                              demo_mission.home_lon_deg), abs=1e-9)  # fmt: skip
    for k, item in enumerate(demo_mission.items, start=1):
        w = loader.wp(k)
        assert (w.seq, w.command, w.frame, w.autocontinue) == (k, item.command, item.frame, 1)
        for ours, theirs in zip(item.params, (w.param1, w.param2, w.param3, w.param4),
                                strict=True):  # fmt: skip
            assert _same(ours, theirs, 1e-6), (k, item, w)
        if item.has_position:
            assert (w.x, w.y, w.z) == pytest.approx((item.lat_deg, item.lon_deg, item.alt_m),
                                                    abs=1e-9)  # fmt: skip
    sprays = [loader.wp(k) for k in range(loader.count()) if loader.wp(k).command == 216]
    assert len(sprays) == 2 * 30  # on and off for each of the 30 plants


def test_we_read_what_mavwp_writes(demo_mission: Mission, tmp_path: Path) -> None:
    ours = write_wpl(demo_mission, tmp_path / "ours.waypoints")
    loader = mavwp.MAVWPLoader()
    loader.load(str(ours))
    theirs = tmp_path / "theirs.waypoints"
    loader.save(str(theirs))  # printf %f: six decimals of a degree, about 0.1 m
    back = read_wpl(theirs)
    assert len(back.items) == len(demo_mission.items)
    for a, b in zip(demo_mission.items, back.items, strict=True):
        assert (a.command, a.frame) == (b.command, b.frame)
        assert all(_same(x, y, 1e-6) for x, y in zip(a.params, b.params, strict=True))
        if a.has_position:
            assert b.lat_deg == pytest.approx(a.lat_deg, abs=1e-6)
            assert b.lon_deg == pytest.approx(a.lon_deg, abs=1e-6)
            assert b.alt_m == pytest.approx(a.alt_m, abs=1e-6)
