"""Hypothesis properties of every reader: arbitrary bytes, JSON or CSV give the reader's object
or its one typed error, never anything else (no KeyError, TypeError, RecursionError ...)."""

from __future__ import annotations

import contextlib
import copy
import json
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.errors import MissionFileError
from gcs.mission.files import read_mission, read_plan_text, read_wpl_text
from gcs.mission.items import Mission
from planner.coverage_plan import read_field_lon_lat
from planner.errors import PlanningError
from planner.geo import GeoOrigin
from planner.obstacles import Obstacles, read_obstacles
from planner.targets import TargetSet, read_targets

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=300.0)
SETTINGS = settings(
    max_examples=int(__import__("os").environ.get("HOSTILE_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)

json_leaf = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-(10**30), max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8),
)  # fmt: skip
json_value = st.recursive(
    json_leaf,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=5),
    max_leaves=25,
)  # fmt: skip

PLAN_KEYS = ["fileType", "version", "mission", "geoFence", "rallyPoints", "items", "command",
             "frame", "params", "plannedHomePosition", "circles", "polygons", "points",
             "center", "radius", "autoContinue", "type", "cruiseSpeed"]  # fmt: skip


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for key, value in node.items():
            out += _paths(value, (*prefix, key))
    elif isinstance(node, list):
        for k, value in enumerate(node):
            out += _paths(value, (*prefix, k))
    return out


def _replace(doc: Any, path: tuple[Any, ...], value: Any) -> Any:
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


@pytest.fixture(scope="module")
def sample_plan(data_dir: Path) -> dict[str, Any]:
    return json.loads((data_dir / "qgc_simple_square.plan").read_text())


@SETTINGS
@given(data=st.binary(max_size=400))
def test_any_bytes_give_a_mission_or_a_file_error(data: bytes, tmp_path: Path) -> None:
    path = tmp_path / "m.plan"
    path.write_bytes(data)
    try:
        assert isinstance(read_mission(path), Mission)
    except MissionFileError as exc:
        assert str(path) in str(exc) and "\n" not in str(exc)


@SETTINGS
@given(value=json_value)
def test_any_json_gives_a_mission_or_a_file_error(value: Any) -> None:
    with contextlib.suppress(MissionFileError):
        read_plan_text(json.dumps(value), "x.plan")


@SETTINGS
@given(choice=st.integers(min_value=0), value=json_value)
def test_a_real_plan_with_any_one_value_replaced(sample_plan, choice: int, value: Any) -> None:
    doc = copy.deepcopy(sample_plan)
    paths = _paths(doc)
    doc = _replace(doc, paths[choice % len(paths)], value)
    try:
        mission = read_plan_text(json.dumps(doc), "x.plan")
    except MissionFileError:
        return
    for item in mission.items:  # whatever was accepted is flyable data
        assert item.command >= 0 and (item.has_position or item.command not in (16, 19))


_WPL_CELL = st.one_of(
    st.sampled_from(
        ["0", "1", "3", "16", "22", "44.6", "7.9", "nan", "inf", "-1e400", "x", "", "1e30"]
    ),
    st.text(max_size=4),
)


@SETTINGS
@given(rows=st.lists(st.lists(_WPL_CELL, min_size=10, max_size=13), max_size=6),
       header=st.sampled_from(["QGC WPL 110", "QGC WPL 120", "", "QGC WPL"]))  # fmt: skip
def test_any_wpl_rows_give_a_mission_or_a_file_error(rows: list[list[str]], header: str) -> None:
    text = "\n".join([header, *("\t".join(r) for r in rows)])
    with contextlib.suppress(MissionFileError):
        read_wpl_text(text, "x.waypoints")


_CSV_CELL = st.one_of(
    st.sampled_from(["44.6", "7.9", "1e400", "nan", "inf", "-", "A", "0.25", "144.6", ""]),
    st.text(max_size=5),
)


@SETTINGS
@given(
    header=st.lists(
        st.sampled_from(["id", "lat", "lon", "dose_l", "x", "y", "name", "?"]), max_size=5
    ),
    rows=st.lists(st.lists(_CSV_CELL, max_size=6), max_size=6),
    crs=st.sampled_from(["", "# crs: EPSG:32632\n", "# crs: EPSG:0\n", "# crs: nonsense\n"]),
)
def test_any_csv_gives_targets_or_a_planning_error(header, rows, crs, tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    lines = [",".join(header), *(",".join(r) for r in rows)]
    path.write_text(crs + "\n".join(lines), encoding="utf-8", errors="replace")
    try:
        assert isinstance(read_targets(path), TargetSet)
    except PlanningError as exc:
        assert "\n" not in str(exc)  # fmt: skip


def _geojson(value: Any, geometry: Any, props: Any) -> str:
    feature = {"type": "Feature", "properties": props, "geometry": geometry}
    return json.dumps(value if value is not None else {"type": "FeatureCollection",
                                                       "features": [feature]})  # fmt: skip


geometry = st.one_of(
    json_value,
    st.fixed_dictionaries({
        "type": st.sampled_from(["Point", "MultiPoint", "LineString", "Polygon", "MultiPolygon",
                                 "GeometryCollection", "Blob"]),
        "coordinates": json_value,
    }),
)  # fmt: skip
properties = st.one_of(
    json_value,
    st.dictionaries(st.sampled_from(["kind", "height_m", "width_m", "radius_m", "dose_l", "name",
                                     "id"]), json_leaf, max_size=4),
)  # fmt: skip


@SETTINGS
@given(whole=st.one_of(st.none(), json_value), geometry=geometry, props=properties)
def test_any_geojson_gives_targets_obstacles_and_fields_or_a_planning_error(
    whole: Any, geometry: Any, props: Any, tmp_path: Path
) -> None:
    path = tmp_path / "f.geojson"
    path.write_text(_geojson(whole, geometry, props))
    with contextlib.suppress(PlanningError):
        assert isinstance(read_targets(path), TargetSet)
    with contextlib.suppress(PlanningError):
        assert isinstance(read_obstacles(path, ORIGIN), Obstacles)
    try:
        ring = read_field_lon_lat(path)
        assert ring.ndim == 2 and ring.shape[1] == 2
    except PlanningError:
        pass
