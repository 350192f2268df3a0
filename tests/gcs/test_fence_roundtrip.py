"""`gcs plan` fences the demo vineyard and the grid field (every item inside the inclusion
polygon, outside the building exclusions, under the ceiling); the fence and rally points
round-trip through QGC's .plan and, over real UDP, through `gcs upload` / `gcs download` with
the SITL; `--set-params` sets the FENCE_ parameters and the SITL then turns a breach into RTL."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_helpers import free_udp_port

from gcs.cli import main
from gcs.mavlink.link import Link
from gcs.mavlink.verify import verify_mission
from gcs.mission.fence import ceiling_for, mission_track_enu
from gcs.mission.files import plan_to_json, read_mission, write_plan
from gcs.mission.items import MavCmd, Mission
from planner.fence import Geofence, check_geofence
from planner.geo import GeoOrigin, enu_to_geodetic, geodetic_to_enu
from sim.sitl.sitl import Sitl, build_autopilot

MISSIONS = Path(__file__).resolve().parents[2] / "missions"
R = mavlink

SCENARIOS = {
    "vineyard": [
        "--dem", "vineyard/dem.tif", "--targets", "vineyard/targets.csv",
        "--obstacles", "vineyard/rows.geojson", "--home", "44.59994282,7.90011453",
    ],
    "grid": [
        "--dem", "grid/dem.tif", "--field", "grid/field.geojson", "--obstacles",
        "grid/wall.geojson", "--home", "44.59997424,7.90244502", "--spacing", "5",
        "--margin", "2",
    ],
}  # fmt: skip


def plan(tmp_path: Path, scenario: str, *extra: str) -> Path:
    args = [a if not a.endswith((".tif", ".csv", ".geojson")) else str(MISSIONS / a)
            for a in SCENARIOS[scenario]]  # fmt: skip
    out = tmp_path / f"{scenario}.plan"
    assert main(["plan", *args, "-o", str(out), "--no-progress", *extra]) == 0
    return out


def fence_of(mission: Mission, origin: GeoOrigin) -> Geofence:
    """The fence as read back from the file (independent of the writer's arrays)."""
    rings: dict[tuple[int, int], list[np.ndarray]] = {}
    k = 0
    for item in mission.fence:
        rings.setdefault((item.command, k), []).append(
            geodetic_to_enu(origin, item.lat_deg, item.lon_deg, origin.alt_m)[:2]
        )
        if len(rings[(item.command, k)]) == int(item.param1):
            k += 1
    inclusion = [np.array(v) for (c, _), v in rings.items() if c == 5001]
    exclusions = tuple(np.array(v) for (c, _), v in rings.items() if c == 5002)
    assert len(inclusion) == 1
    ceiling = ceiling_for(mission)
    assert ceiling is not None
    return Geofence(inclusion_enu=inclusion[0], exclusions_enu=exclusions, alt_max_m=ceiling)


@pytest.mark.parametrize("scenario", ["vineyard", "grid"])
def test_planned_fence_holds_every_item_and_roundtrips_the_plan_file(
    tmp_path: Path, scenario: str
) -> None:
    path = plan(tmp_path, scenario)
    doc = json.loads(path.read_text())
    polygons = doc["geoFence"]["polygons"]
    assert doc["geoFence"]["version"] == 2 and polygons[0]["inclusion"] is True
    excluded = [p for p in polygons if not p["inclusion"]]
    assert len(excluded) == (1 if scenario == "vineyard" else 0)  # the vineyard's building
    home = doc["mission"]["plannedHomePosition"]
    assert doc["rallyPoints"]["points"][0][:2] == pytest.approx(home[:2])
    mission = read_mission(path)
    origin = GeoOrigin(lat_deg=mission.home_lat_deg, lon_deg=mission.home_lon_deg,
                       alt_m=mission.home_alt_m)  # fmt: skip
    track = mission_track_enu(mission, origin, home_enu=(0.0, 0.0, 0.0))
    fence = fence_of(mission, origin)
    assert check_geofence(fence, track) == []
    for rally in mission.rally:  # rally points are inside too
        xy = geodetic_to_enu(origin, rally.lat_deg, rally.lon_deg, origin.alt_m)[:2]
        assert check_geofence(fence, np.array([[*xy, 1.0]])) == []
    # a waypoint moved 30 m out would breach: the fence is not just "everything"
    moved = track.copy()
    moved[len(track) // 2, 0] += 1e3
    assert any("outside the fence" in p for p in check_geofence(fence, moved))
    # the file round-trips byte for byte through the reader and writer
    assert plan_to_json(mission) == path.read_text()
    again = tmp_path / "again.plan"
    write_plan(mission, again)
    assert read_mission(again).matches(mission)


def test_no_fence_plans_without_fence_or_rally(tmp_path: Path) -> None:
    mission = read_mission(plan(tmp_path, "grid", "--no-fence"))
    assert mission.fence == () and mission.rally == ()


def _sitl_at(mission: Mission, url: str) -> Sitl:
    ap = build_autopilot(home_lat_lon=(mission.home_lat_deg, mission.home_lon_deg),
                         model="kinematic")  # fmt: skip
    sitl = Sitl(ap, url, speedup=8.0)
    sitl.start()
    return sitl


def test_upload_notes_then_sets_the_fence_params_and_downloads_the_same_fence(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = plan(tmp_path, "vineyard")
    mission = read_mission(path)
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    sitl = _sitl_at(mission, f"udpin:127.0.0.1:{port}")
    try:
        capsys.readouterr()
        assert main(["upload", str(path), "--connect", url, "--no-progress"]) == 0
        out = capsys.readouterr().out
        assert "note: the vehicle's fence parameters differ" in out and "FENCE_ENABLE 0" in out
        assert sitl.ap.params.get("FENCE_ENABLE") == 0  # noted, not changed
        assert main(["upload", str(path), "--connect", url, "--no-progress", "--set-params"]) == 0
        out = capsys.readouterr().out
        ceiling = ceiling_for(mission)
        assert ceiling is not None
        assert "set FENCE_ENABLE 0 -> 1" in out
        assert f"items + {len(mission.fence)} fence items + 1 rally point (" in out
        assert f"set FENCE_ALT_MAX 100 -> {round(ceiling)}" in out
        params = sitl.ap.params
        assert params.get("FENCE_ENABLE") == 1 and int(params.get("FENCE_TYPE")) & 5 == 5
        assert params.get("FENCE_ALT_MAX") == round(ceiling)
        assert len(sitl.ap.server.lists[1]) == len(mission.fence)
        assert len(sitl.ap.server.lists[2]) == len(mission.rally)
        back = tmp_path / "back.plan"
        assert main(["download", "--connect", url, "-o", str(back), "--no-progress"]) == 0
        downloaded = read_mission(back)
        # items as ArduPilot stores them (gcs.mavlink.verify); fence and rally exactly as sent
        verify_mission(mission, downloaded, firmware="ardupilot")
        assert len(downloaded.fence) == len(mission.fence) > 0 and downloaded.rally
        for sent, got in zip((*mission.fence, *mission.rally),
                             (*downloaded.fence, *downloaded.rally), strict=True):  # fmt: skip
            assert got.command == sent.command
            assert round(got.lat_deg * 1e7) == round(sent.lat_deg * 1e7)  # what the file says
            assert round(got.lon_deg * 1e7) == round(sent.lon_deg * 1e7)
            assert abs(got.lat_deg - sent.lat_deg) < 1e-9
            assert got.param1 == sent.param1 or got.command == MavCmd.NAV_RALLY_POINT
        assert [r.alt_m for r in downloaded.rally] == [r.alt_m for r in mission.rally]
        _breach_over_the_link(url, mission)
    finally:
        sitl.stop()


def _breach_over_the_link(url: str, mission: Mission) -> None:
    """GUIDED take-off, a goto 60 m east of the fence: the vehicle switches to RTL by itself."""
    inclusion = [i for i in mission.fence if i.command == MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION]
    origin = GeoOrigin(lat_deg=mission.home_lat_deg, lon_deg=mission.home_lon_deg)
    east = max(float(geodetic_to_enu(origin, i.lat_deg, i.lon_deg)[0]) for i in inclusion)
    lat, lon, _ = enu_to_geodetic(origin, np.array([east + 60.0, 0.0, 0.0]))
    with Link(url) as link:
        link.wait_vehicle(5.0)
        mav = link.mav

        def command(cmd: int, *p: float) -> None:
            q = [*p, 0, 0, 0, 0, 0, 0, 0][:7]
            link.send(mav.command_long_encode(1, 1, cmd, 0, *q))

        command(176, 1, 4)  # GUIDED
        command(400, 1)  # arm
        command(22, 0, 0, 0, 0, 0, 0, 8.0)
        time.sleep(1.5)
        link.send(mav.mission_item_encode(1, 1, 0, 3, 16, 2, 1, 0, 0, 0, 0, float(lat),
                                          float(lon), 8.0))  # fmt: skip
        texts: list[str] = []
        mode = None
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and mode != 6:
            msg = link.recv(0.5)
            if msg is None:
                continue
            if msg.get_type() == "STATUSTEXT":
                texts.append(msg.text)
            elif msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 1:
                mode = msg.custom_mode if msg.base_mode & R.MAV_MODE_FLAG_SAFETY_ARMED else None
        assert mode == 6, texts  # RTL
        assert "Polygon fence breached" in texts


def test_wanted_fence_params_keep_the_operators_choices_and_drop_a_small_home_circle() -> None:
    from gcs.mavlink.fence_params import wanted_fence_params
    from gcs.mission.items import MavFrame, MissionItem

    home = (44.6, 7.9)
    far = [MissionItem(command=5001, frame=0, param1=3.0, lat_deg=home[0] + d, lon_deg=home[1],
                       alt_m=0.0) for d in (0.004, 0.004, -0.001)]  # fmt: skip
    far[1] = MissionItem(command=5001, frame=0, param1=3.0, lat_deg=home[0], lon_deg=7.91,
                         alt_m=0.0)  # fmt: skip
    items = (MissionItem.takeoff(5.0), MissionItem.waypoint(home[0] + 0.001, home[1], 12.0))
    mission = Mission(items=items, home_lat_deg=home[0], home_lon_deg=home[1], home_alt_m=0.0,
                      fence=tuple(far))  # fmt: skip
    vehicle = {"FENCE_ENABLE": 0.0, "FENCE_TYPE": 7.0, "FENCE_ACTION": 2.0,
               "FENCE_ALT_MAX": 100.0, "FENCE_RADIUS": 300.0}  # fmt: skip
    wanted = wanted_fence_params(mission, vehicle)
    assert wanted["FENCE_TYPE"][0] == 5  # the 300 m circle would cut the fence (790 m)
    assert wanted["FENCE_ALT_MAX"][0] == 22  # 12 m + 10 m
    assert "FENCE_ACTION" not in wanted  # LAND chosen by the operator stays
    assert list(wanted)[-1] == "FENCE_ENABLE"  # enabled once the rest is set
    vehicle.update(FENCE_ENABLE=1.0, FENCE_TYPE=5.0, FENCE_ALT_MAX=22.0, FENCE_ACTION=0.0)
    assert wanted_fence_params(mission, vehicle) == {"FENCE_ACTION": (1.0, "RTL on a breach")}
    terrain = MissionItem.waypoint(home[0], home[1], 4.0)
    terrain = MissionItem(command=16, frame=MavFrame.GLOBAL_TERRAIN_ALT, lat_deg=terrain.lat_deg,
                          lon_deg=terrain.lon_deg, alt_m=4.0)  # fmt: skip
    on_terrain = Mission(items=(terrain,), home_lat_deg=home[0], home_lon_deg=home[1],
                         home_alt_m=0.0, fence=tuple(far))  # fmt: skip
    assert "FENCE_ALT_MAX" not in wanted_fence_params(on_terrain, {**vehicle, "FENCE_TYPE": 4.0})
