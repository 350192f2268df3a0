"""A mission too long for the autopilot's storage, split at its refill landings: the parts each
fit, hold whole sorties, keep every item at its height above the sea when a part is armed at a
refill point away from home, and, flown one after another in the SITL with ArduCopter's storage
limit, spray every plant exactly once (the SITL's own sprayer log)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sitl_helpers import free_udp_port

from gcs.cli import main
from gcs.errors import GcsError, MissionError
from gcs.mavlink.flight import plants_of
from gcs.mavlink.link import upload
from gcs.mission.files import read_plan
from gcs.mission.items import MavCmd, MavFrame, Mission
from gcs.mission.planning import PlanRequest, plan, plan_files
from gcs.mission.storage_split import split_mission, stored_items
from planner.geo import GeoOrigin, enu_to_geodetic
from sim.sitl.autopilot import AutopilotConfig
from sim.sitl.sitl import Sitl, build_autopilot

MAX_ITEMS = 60


def _request(vineyard, **extra) -> PlanRequest:
    origin = GeoOrigin(lat_deg=vineyard.home_lat_deg, lon_deg=vineyard.home_lon_deg, alt_m=0.0)
    lat, lon, _ = enu_to_geodetic(origin, np.array([50.0, 30.0, 0.0]))  # a depot up the slope
    return PlanRequest(dem=vineyard.dem, targets=vineyard.targets, obstacles=vineyard.obstacles,
                       home=(vineyard.home_lat_deg, vineyard.home_lon_deg), tank_l=2.0,
                       refill=((float(lat), float(lon)),), **extra)  # fmt: skip


def _amsl(mission: Mission) -> list[float]:
    """Each relative-frame item's height above the sea (its altitude over its mission's home)."""
    return [mission.home_alt_m + i.alt_m for i in mission.items
            if i.frame == MavFrame.GLOBAL_RELATIVE_ALT and i.has_position
            and i.command != MavCmd.NAV_LAND]  # fmt: skip


def test_parts_fit_hold_whole_sorties_and_keep_every_height(vineyard) -> None:
    mission = plan(_request(vineyard)).missions[0]
    assert stored_items(mission) > MAX_ITEMS
    depot_ground: list[float] = []

    def ground(lat: float, lon: float) -> float:
        depot_ground.append(195.0)
        return 195.0

    parts = split_mission(mission, MAX_ITEMS, ground_amsl_at=ground)
    assert len(parts) > 1 and all(stored_items(p) <= MAX_ITEMS for p in parts)
    assert sum(len(p.items) for p in parts) == len(mission.items)
    assert [t.target_id for p in parts for t in p.spray_targets] == [
        t.target_id for t in mission.spray_targets
    ]
    for k, part in enumerate(parts):
        assert part.items[0].command == MavCmd.NAV_TAKEOFF
        assert part.items[1].command == MavCmd.DO_CHANGE_SPEED
        last = part.items[-1].command
        assert last == (MavCmd.NAV_RETURN_TO_LAUNCH if k == len(parts) - 1 else MavCmd.NAV_LAND)
        assert len(plants_of(part)) == len(part.spray_targets)
    for part in parts[1:]:  # armed at the depot: home there, relative heights re-based
        assert part.home_alt_m == 195.0
        assert abs(part.home_lat_deg - mission.home_lat_deg) > 1e-5
    assert np.allclose([h for p in parts for h in _amsl(p)], _amsl(mission), atol=1e-6)
    assert parts[1].rally[0].alt_m == pytest.approx(mission.rally[0].alt_m + mission.home_alt_m
                                                    - 195.0)  # fmt: skip
    with pytest.raises(MissionError, match="one sortie alone needs"):
        split_mission(mission, 20, ground_amsl_at=ground)
    assert split_mission(mission, 10_000, ground_amsl_at=ground) == (mission,)


def test_cli_writes_the_parts_and_removes_stale_ones(vineyard, tmp_path: Path, capsys) -> None:
    args = ["plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
            "--obstacles", str(vineyard.obstacles), "--home", vineyard.home_arg, "--tank", "2",
            "-o", str(tmp_path / "m.plan"), "--no-progress"]  # fmt: skip
    assert main([*args, "--max-items", str(MAX_ITEMS)]) == 0
    parts = sorted(tmp_path.glob("m-part*.plan"))
    assert len(parts) >= 2 and not (tmp_path / "m.plan").exists()
    assert "split at refill landings into" in capsys.readouterr().out
    assert main([*args, "--max-items", "5000"]) == 0  # fits now: one file, the parts removed
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]
    out = capsys.readouterr().out
    assert "removed" in out and "m-part1.plan" in out
    assert main([*args, "--max-items", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "one sortie alone needs" in err[0]


def test_the_parts_flown_in_turn_spray_every_plant_once(vineyard, tmp_path: Path) -> None:
    """The whole mission is refused by the vehicle's storage (NO_SPACE); its parts, uploaded
    and flown one after another (the later ones from the depot), spray each plant once."""
    result = plan_files(_request(vineyard, max_items=MAX_ITEMS), output=tmp_path / "m.plan")
    assert len(result.mission_paths) >= 2
    whole = result.missions[0]
    home = (vineyard.home_lat_deg, vineyard.home_lon_deg)
    config = AutopilotConfig(mission_capacity=MAX_ITEMS)
    autopilot = build_autopilot(home_lat_lon=home, dem_path=str(vineyard.dem), model="kinematic",
                                config=config)  # fmt: skip
    port = free_udp_port()
    sitl = Sitl(autopilot, f"udpin:127.0.0.1:{port}", speedup=50.0)
    sitl.start()
    url = f"udpout:127.0.0.1:{port}"
    sprayed: list[str] = []  # the plant of each spray-on the vehicle logged, by its mission seq
    heights: list[tuple[float, float]] = []  # flown and planned AMSL at the end of each hover
    hover_amsl = {(i.lat_deg, i.lon_deg): whole.home_alt_m + i.alt_m for i in whole.items
                  if i.command == MavCmd.NAV_WAYPOINT and i.param1 > 0}  # fmt: skip
    try:
        with pytest.raises(GcsError, match="NO_SPACE"):
            upload(url, whole, check_params=False)
        for k, path in enumerate(result.mission_paths, start=1):
            report = tmp_path / f"flight-{k}.json"
            assert main(["upload", str(path), "--connect", url, "--set-params"]) == 0, path
            before = len(sitl.ap.spray_log)
            rc = main(["fly", str(path), "--connect", url, "--yes", "--report", str(report)])
            assert rc == 0, path
            part = read_plan(path)
            by_seq = {p.on_index + 1: p.target_id for p in plants_of(part)}
            events = sitl.ap.spray_log[before:]
            sprayed += [by_seq[e.seq] for e in events if e.on and e.pumping]
            for off in (e for e in events if not e.on):  # at the end of a hover, over the plant
                hover = part.items[off.seq - 2]  # seq - 1 is the spray-off item itself
                heights.append((off.alt_m, hover_amsl[(hover.lat_deg, hover.lon_deg)]))
    finally:
        sitl.stop()
    assert sorted(sprayed) == sorted(t.target_id for t in whole.spray_targets)
    assert len(set(sprayed)) == len(sprayed) == 30
    # each hover at the height planned above the sea, also in the parts armed at the depot
    # (12 m higher than home): their relative altitudes were re-based
    assert len(heights) == 30
    assert max(abs(flown - planned) for flown, planned in heights) < 0.5


def test_a_part_ending_on_its_landing_validates_complete(vineyard, tmp_path: Path) -> None:
    """gcs validate of a part: its last NAV_LAND (no MISSION_ITEM_REACHED from ArduCopter) is
    reached by landing on it, the flight is complete and the descent is no clearance fault."""
    from gcs.validate.run import validate_mission

    result = plan_files(_request(vineyard, max_items=MAX_ITEMS), output=tmp_path / "m.plan")
    first = read_plan(result.mission_paths[0])
    assert first.items[-1].command == MavCmd.NAV_LAND
    check = validate_mission(first, terrain=result.inputs.terrain,
                             obstacles=result.inputs.obstacles, model="kinematic",
                             speedup=400.0)  # fmt: skip
    assert check.passed, check.problems
    assert check.report["waypoints_reached"] == check.report["waypoints_total"]


def test_a_mission_needing_several_batteries_is_split_one_battery_a_part(
    vineyard, tmp_path: Path
) -> None:
    """A refill landing keeps the motors armed (ContinueAfterLand takes off again at once):
    the battery is changed only between parts, so each part's sorties fit one battery."""
    result = plan_files(_request(vineyard, battery_wh=120.0), output=tmp_path / "m.plan")
    usable = result.usable_wh
    assert sum(result.energy_wh) > usable  # the whole mission needs more than one battery
    assert len(result.mission_paths) >= 2
    energy = iter(result.energy_wh)
    for path in result.mission_paths:
        part = read_plan(path)
        sorties = 1 + sum(1 for a, b in zip(part.items, part.items[1:], strict=False)
                          if a.command == MavCmd.NAV_LAND and b.command == MavCmd.NAV_TAKEOFF)
        assert sum(next(energy) for _ in range(sorties)) <= usable + 1e-9
    assert next(energy, None) is None  # every sortie in exactly one part
