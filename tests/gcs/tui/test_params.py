"""Parsing the TUI's parameter texts into a PlanRequest (pure)."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.errors import GcsError
from gcs.mission.planning import PlanRequest
from gcs.tui.params import CHOICES, FIELDS, plan_request

PATHS = {"dem": "a/dem.tif", "targets": "t.csv", "obstacles": "", "home": ""}


def test_defaults_give_the_cli_defaults() -> None:
    request = plan_request(PATHS, {})
    expected = PlanRequest(dem=Path("a/dem.tif"), targets=Path("t.csv"))
    assert request == expected
    assert {s.key for s in FIELDS} | set(CHOICES) <= set(PlanRequest.__slots__)


def test_every_field_reaches_the_request() -> None:
    values = {"clearance_m": "0", "voxel_m": "0.25", "speed_m_s": "3", "spray_height_m": "5",
              "tank_l": "10", "dose_l": "0.4", "drones": "3", "seed": "-4", "solver": "ga",
              "refill_mode": "loiter", "alt_frame": "terrain", "spray_action": "relay",
              "firmware": "px4"}  # fmt: skip
    paths = {**PATHS, "obstacles": "rows.geojson", "home": "44.6, 7.9"}
    r = plan_request(paths, values)
    assert (r.clearance_m, r.voxel_m, r.speed_m_s, r.spray_height_m) == (0.0, 0.25, 3.0, 5.0)
    assert (r.tank_l, r.dose_l, r.drones, r.seed) == (10.0, 0.4, 3, -4)
    assert (r.solver, r.refill_mode, r.alt_frame, r.spray_action, r.firmware) == (
        "ga", "loiter", "terrain", "relay", "px4")  # fmt: skip
    assert r.obstacles == Path("rows.geojson") and r.home == (44.6, 7.9)


@pytest.mark.parametrize(
    ("key", "text", "words"),
    [
        ("clearance_m", "-1", "clearance (m): must be >= 0"),
        ("voxel_m", "0", "voxel (m): must be > 0"),
        ("speed_m_s", "fast", "speed (m/s): 'fast' is not a number"),
        ("drones", "1.5", "drones: '1.5' is not a whole number"),
        ("drones", "0", "drones: must be >= 1"),
        ("dose_l", "nan", "dose (L/plant): must be finite"),
        ("spray_height_m", "", "spray height (m): a value is needed"),
        ("solver", "magic", "solver: 'magic' is not one of auto, ga, nn"),
    ],
)
def test_bad_values_name_the_field(key: str, text: str, words: str) -> None:
    with pytest.raises(GcsError) as info:
        plan_request(PATHS, {key: text})
    assert words in str(info.value)


def test_paths_and_home_are_checked() -> None:
    with pytest.raises(GcsError, match="DEM: give a file path"):
        plan_request({**PATHS, "dem": " "}, {})
    with pytest.raises(GcsError, match="not a valid LAT,LON"):
        plan_request({**PATHS, "home": "95,7"}, {})
    assert plan_request({**PATHS, "tank": ""}, {"tank_l": "  "}).tank_l is None
