"""GeoJSON and KML exports of a mission built over the real Riseholme vine positions."""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from gcs.errors import MissionFileError
from gcs.mission.build import MissionLeg, build_mission
from gcs.mission.exports import (
    ExportTarget,
    mission_geojson,
    mission_kml,
    route_points,
    spray_points,
    write_geojson,
    write_kml,
)
from gcs.mission.files import read_plan
from gcs.mission.items import MavCmd
from planner.geo import GeoOrigin, geodetic_to_enu
from planner.targets import read_targets

DATA = Path(__file__).resolve().parents[1] / "data"
KML = "{http://www.opengis.net/kml/2.2}"
HOME_AMSL = 60.0


@pytest.fixture(scope="module")
def vines():
    return read_targets(DATA / "riseholme_vineyard_lat_long_vines.csv")


def _mission(vines, *, n: int = 6, alt_frame: str = "relative"):
    origin = GeoOrigin(lat_deg=53.2680, lon_deg=-0.5245, alt_m=HOME_AMSL)
    enu = geodetic_to_enu(origin, vines.lat_deg[:n], vines.lon_deg[:n], HOME_AMSL)
    legs = [
        MissionLeg(
            path_enu=np.array([[p[0] / 2, p[1] / 2, 8.0]]),
            target_enu=[p[0], p[1], 4.0],
            target_id=vines.ids[k],
            hover_s=2.0,
            refill_after=k == 2,
        )
        for k, p in enumerate(enu)
    ]
    return build_mission(
        origin=origin,
        home_ground_amsl_m=HOME_AMSL,
        legs=legs,
        takeoff_alt_m=8.0,
        speed_m_s=3.0,
        alt_frame=alt_frame,  # type: ignore[arg-type]
        terrain_height_at=lambda xy: np.full(len(xy), 0.5),
    )


def test_route_points_follow_the_mission(vines) -> None:
    mission = _mission(vines)
    points = route_points(mission)
    assert points[0].seq == -1 and points[-1].seq == -1  # home, and back home after RTL
    nav = [
        i for i in mission.items
        if i.command in (MavCmd.NAV_WAYPOINT, MavCmd.NAV_TAKEOFF, MavCmd.NAV_LAND)
    ]  # fmt: skip
    assert len(points) == len(nav) + 2
    for p, item in zip(points[1:-1], nav, strict=True):
        assert (p.lat_deg, p.lon_deg) == (item.lat_deg, item.lon_deg)
        assert p.amsl_m == pytest.approx(item.alt_m + HOME_AMSL)
    sprays = spray_points(mission)
    assert len(sprays) == 6
    for s, lat, lon in zip(sprays, vines.lat_deg[:6], vines.lon_deg[:6], strict=True):
        assert (s.lat_deg, s.lon_deg) == pytest.approx((lat, lon), abs=1e-9)


def test_geojson_route_targets_and_sprays(vines, tmp_path: Path) -> None:
    mission = _mission(vines)
    path = write_geojson(mission, tmp_path / "route.geojson", targets=vines)
    doc = json.loads(path.read_text())
    assert doc["type"] == "FeatureCollection"
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("route") == 1 and kinds.count("spray") == 6
    assert kinds.count("target") == len(vines.ids) == 120
    route = doc["features"][0]
    assert route["geometry"]["type"] == "LineString"
    coords = route["geometry"]["coordinates"]
    assert len(coords) == len(route_points(mission))
    assert all(len(c) == 3 for c in coords)
    assert coords[0] == [mission.home_lon_deg, mission.home_lat_deg, HOME_AMSL]  # lon first
    targets = [f for f in doc["features"] if f["properties"]["kind"] == "target"]
    assert targets[0]["properties"]["id"] == "ROW01VINE01"
    assert targets[0]["geometry"]["coordinates"] == [-0.52427621, 53.26818125]


def test_terrain_frame_without_ground_is_2d(vines) -> None:
    mission = _mission(vines, alt_frame="terrain")
    doc = mission_geojson(mission)
    route = doc["features"][0]
    assert route["properties"]["altitude"] == "none"
    assert all(len(c) == 2 for c in route["geometry"]["coordinates"])
    assert 10 in route["properties"]["frames"]
    with_ground = mission_geojson(mission, ground_amsl_at=lambda lat, lon: HOME_AMSL + 0.5)
    coords = with_ground["features"][0]["geometry"]["coordinates"]
    assert all(len(c) == 3 for c in coords)
    relative = route_points(_mission(vines))
    for c, r in zip(coords, relative, strict=True):
        if r.command == MavCmd.NAV_LAND:  # lands at 0 m above ground vs 0 m above home
            assert c[2] == pytest.approx(r.amsl_m + 0.5)
            continue
        assert c[2] == pytest.approx(r.amsl_m, abs=1e-4)  # fake flat ground: curvature


def test_kml_parses_and_carries_the_route(vines, tmp_path: Path) -> None:
    mission = _mission(vines)
    path = write_kml(
        mission,
        tmp_path / "route.kml",
        targets=[ExportTarget(target_id="a<&>b", lat_deg=53.268, lon_deg=-0.5244)],
    )
    root = ET.parse(path).getroot()
    assert root.tag == f"{KML}kml"
    placemarks = root.findall(f".//{KML}Placemark")
    assert len(placemarks) == 1 + 6 + 1
    line = root.find(f".//{KML}LineString")
    assert line is not None
    assert line.findtext(f"{KML}altitudeMode") == "absolute"
    coords = [c.split(",") for c in line.findtext(f"{KML}coordinates", "").split()]
    points = route_points(mission)
    assert len(coords) == len(points)
    for c, p in zip(coords, points, strict=True):
        assert [float(v) for v in c] == pytest.approx([p.lon_deg, p.lat_deg, p.amsl_m])
    assert placemarks[-1].findtext(f"{KML}name") == "a<&>b"  # escaped, then parsed back


def test_kml_without_altitudes_clamps_to_ground(vines) -> None:
    text = mission_kml(_mission(vines, alt_frame="terrain"))
    line = ET.fromstring(text).find(f".//{KML}LineString")
    assert line is not None and line.findtext(f"{KML}altitudeMode") == "clampToGround"


def test_exports_of_a_real_plan(tmp_path: Path) -> None:
    mission = read_plan(DATA / "qgc_TerrainTest-ArduCopter.plan")
    doc = mission_geojson(mission)
    route = doc["features"][0]
    # an uncomputed AMSL altitude (null) and a terrain-frame waypoint: no 3-D route
    assert route["properties"]["altitude"] == "none"
    assert None in route["properties"]["altitudes_m"]
    assert spray_points(mission) == []
    json.dumps(doc, allow_nan=False)  # valid JSON: no NaN leaks out
    ET.fromstring(mission_kml(mission))
    assert math.isfinite(route["geometry"]["coordinates"][1][0])


def test_export_write_errors(vines, tmp_path: Path) -> None:
    with pytest.raises(MissionFileError):
        write_geojson(_mission(vines), tmp_path / "missing" / "route.geojson")
    assert not (tmp_path / "missing").exists()
