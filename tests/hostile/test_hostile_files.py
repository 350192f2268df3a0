"""Hostile input files: every reader answers with a valid object or one line naming the file.

Each case builds a malformed input beside copies of the demo vineyard's files, runs the real
command line in-process (gcs.cli.main) and asserts exit 2, exactly one line on stderr that names
the file and the problem, no traceback, nothing written, and every file in the folder byte for
byte as before.
"""

from __future__ import annotations

import copy
import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from rasterio.transform import from_origin
from refusals import assert_refused

from gcs.cli import main

Builder = Callable[[Path, dict[str, Any]], tuple[list[str], str]]
CASES: dict[str, Builder] = {}
DEAD_PORT = ["--connect", "udpout:127.0.0.1:9", "--timeout", "0.2"]


def case(name: str) -> Callable[[Builder], Builder]:
    def register(build: Builder) -> Builder:
        CASES[name] = build
        return build

    return register


@pytest.fixture(scope="module")
def demo(vineyard, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """The vineyard's inputs and a planned mission, as parsed JSON for the builders."""
    out = tmp_path_factory.mktemp("hostile-demo")
    mission = out / "mission.plan"
    assert main(["plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
                 "--home", vineyard.home_arg, "-o", str(mission)]) == 0  # fmt: skip
    return {
        "dem": Path(vineyard.dem),
        "targets_csv": Path(vineyard.targets).read_text(),
        "rows": json.loads(Path(vineyard.obstacles).read_text()),
        "plan": json.loads(mission.read_text()),
        "home": vineyard.home_arg,
    }


def _write(folder: Path, name: str, content: str | bytes) -> Path:
    path = folder / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def _dem_copy(folder: Path, demo: dict[str, Any]) -> Path:
    return Path(shutil.copyfile(demo["dem"], folder / "dem.tif"))


def _plan_cmd(folder: Path, demo: dict[str, Any], *extra: str, targets: Path | None = None,
              obstacles: Path | None = None) -> list[str]:  # fmt: skip
    targets = targets or _write(folder, "targets.csv", demo["targets_csv"])
    argv = ["plan", "--dem", str(_dem_copy(folder, demo)), "--targets", str(targets),
            "--home", demo["home"], "-o", str(folder / "out.plan")]  # fmt: skip
    if obstacles is not None:
        argv += ["--obstacles", str(obstacles)]
    return argv + list(extra)


# --- mission files (.plan and WPL), read by `gcs upload` before it connects ----------------------


def _upload(path: Path) -> list[str]:
    return ["upload", str(path), *DEAD_PORT]


def _plan_variant(edit: Callable[[dict[str, Any]], None]) -> Builder:
    def build(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
        doc = copy.deepcopy(demo["plan"])
        edit(doc)
        return _upload(_write(folder, "m.plan", json.dumps(doc))), "m.plan"

    return build


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    """An edit of the parsed plan at a dotted path ("mission.items.2.params.4")."""

    def edit(doc: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = doc
        for key in parents:
            node = node[int(key)] if isinstance(node, list) else node[key]
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return edit


_PLAN_EDITS: dict[str, tuple[str, Any]] = {
    "null latitude on a waypoint": ("mission.items.2.params.4", None),
    "null longitude on a waypoint": ("mission.items.2.params.5", None),
    "latitude 144.6": ("mission.items.2.params.4", 144.6),
    "longitude -200": ("mission.items.2.params.5", -200.0),
    "a word for a param": ("mission.items.2.params.0", "five"),
    "a list for a param": ("mission.items.2.params.0", [1]),
    "true for a param": ("mission.items.2.params.0", True),
    "command too large": ("mission.items.2.command", 10**30),
    "command negative": ("mission.items.2.command", -16),
    "command a float": ("mission.items.2.command", 16.5),
    "frame a word": ("mission.items.2.frame", "global"),
    "frame 300": ("mission.items.2.frame", 300),
    "six params": ("mission.items.2.params", [0, 0, 0, 0, 44.6, 7.9]),
    "params an object": ("mission.items.2.params", {"a": 1}),
    "autoContinue a number": ("mission.items.2.autoContinue", 3),
    "item a string": ("mission.items.2", "waypoint"),
    "items an object": ("mission.items", {"a": 1}),
    "home a string": ("mission.plannedHomePosition", "home"),
    "home two values": ("mission.plannedHomePosition", [44.6, 7.9]),
    "home latitude 100": ("mission.plannedHomePosition", [100.0, 7.9, 300.0]),
    "fileType wrong": ("fileType", "Survey"),
    "version 7": ("version", 7),
    "mission a list": ("mission", []),
    "cruise speed a word": ("mission.cruiseSpeed", "fast"),
    "cruise speed negative": ("mission.cruiseSpeed", -5),
    "fence circle without centre": (
        "geoFence.circles",
        [{"circle": {"center": [], "radius": 5}, "inclusion": True, "version": 1}],
    ),
    "fence circle centre a number": (
        "geoFence.circles",
        [{"circle": {"center": 5, "radius": 5}, "inclusion": True, "version": 1}],
    ),
    "fence polygon of two vertices": (
        "geoFence.polygons",
        [{"inclusion": True, "polygon": [[44.6, 7.9], [44.61, 7.9]], "version": 1}],
    ),
    "fence vertex a word": (
        "geoFence.polygons",
        [{"inclusion": True, "polygon": [[44.6, 7.9], "x", [44.61, 7.91]], "version": 1}],
    ),
    "geoFence a list": ("geoFence", []),
    "rally point of two values": ("rallyPoints", {"points": [[44.6, 7.9]], "version": 2}),
    "rally points an object": ("rallyPoints", {"points": {"a": 1}, "version": 2}),
}
for _name, (_path, _value) in _PLAN_EDITS.items():
    CASES[f"plan: {_name}"] = _plan_variant(_set(_path, _value))


@case("plan: a number with 400 digits")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    text = json.dumps(demo["plan"]).replace('"command": 16', '"command": 1' + "0" * 400, 1)
    return _upload(_write(folder, "m.plan", text)), "m.plan"


@case("plan: an integer beyond Python's digit limit")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doc = copy.deepcopy(demo["plan"])
    doc["mission"]["cruiseSpeed"] = 0
    text = json.dumps(doc).replace('"cruiseSpeed": 0', '"cruiseSpeed": ' + "9" * 5000)
    return _upload(_write(folder, "m.plan", text)), "m.plan"


@case("plan: nested 100 000 deep")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(_write(folder, "m.plan", "[" * 100_000 + "]" * 100_000)), "nested too deeply"


@case("plan: a JSON object nested 5000 deep")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(_write(folder, "m.plan", '{"a":' * 5000 + "1" + "}" * 5000)), "nested"


@case("plan: truncated")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(_write(folder, "m.plan", json.dumps(demo["plan"])[:500])), "not JSON"


@case("plan: binary bytes")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(_write(folder, "m.plan", b"\x00\xff\xfe\x89PNG")), "m.plan"


@case("plan: empty file")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(_write(folder, "m.plan", "")), "m.plan"


@case("plan: NaN literal for a latitude")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doc = copy.deepcopy(demo["plan"])
    doc["mission"]["items"][2]["params"][4] = 1234.5
    text = json.dumps(doc).replace("1234.5", "NaN")
    return _upload(_write(folder, "m.plan", text)), "no position"


@case("plan: Infinity literal for an altitude")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doc = copy.deepcopy(demo["plan"])
    doc["mission"]["items"][2]["params"][6] = 1234.5
    text = json.dumps(doc).replace("1234.5", "Infinity")
    return _upload(_write(folder, "m.plan", text)), "infinite"


@case("plan: a folder")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    (folder / "m.plan").mkdir()
    return _upload(folder / "m.plan"), "folder"


@case("plan: missing")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _upload(folder / "nothere.plan"), "no such file"


_WPL_HOME = "0\t1\t0\t16\t0\t0\t0\t0\t44.6\t7.9\t300\t1\n"
_WPL_TAKEOFF = "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\t1\n"
_WPL_CASES = {
    "inf latitude": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t16\t0\t0\t0\t0\tinf\t7.9\t10\t1\n",
                     "infinite"),
    "nan longitude": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t16\t0\t0\t0\t0\t44.6\tnan\t10\t1\n",
                      "no position"),
    "rows out of order": ("QGC WPL 110\n" + _WPL_HOME + "2\t0\t3\t16\t0\t0\t0\t0\t44.6\t7.9\t10"
                          "\t1\n" + _WPL_TAKEOFF, "row index"),
    "row index repeated": ("QGC WPL 110\n" + _WPL_HOME + _WPL_TAKEOFF + _WPL_TAKEOFF,
                           "row index"),
    "no header": (_WPL_HOME + _WPL_TAKEOFF, "header"),
    "version 120": ("QGC WPL 120\n" + _WPL_HOME, "version"),
    "eleven columns": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t10\n",
                       "columns"),
    "a word in a column": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t22\t0\t0\tx\t0\t0\t0\t10\t1\n",
                           "not a number"),
    "latitude 95": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t16\t0\t0\t0\t0\t95\t7.9\t10\t1\n",
                    "latitude"),
    "header only": ("QGC WPL 110\n", "home row"),
    "huge command": ("QGC WPL 110\n" + _WPL_HOME + "1\t0\t3\t99999999\t0\t0\t0\t0\t0\t0\t10\t1\n",
                     "command"),
}  # fmt: skip
for _name, (_text, _says) in _WPL_CASES.items():

    def _wpl(folder: Path, demo: dict[str, Any], text: str = _text, says: str = _says):
        return _upload(_write(folder, "m.waypoints", text)), says

    CASES[f"wpl: {_name}"] = _wpl


# --- targets (CSV, GeoJSON) ----------------------------------------------------------------------


def _targets(name: str, text: str, says: str) -> Builder:
    def build(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
        return _plan_cmd(folder, demo, targets=_write(folder, name, text)), says

    return build


def _point(lon: Any, lat: Any, props: Any = None, kind: str = "Point") -> dict[str, Any]:
    return {"type": "Feature", "properties": props if props is not None else {},
            "geometry": {"type": kind, "coordinates": [lon, lat]}}  # fmt: skip


def _fc(*features: Any) -> str:
    return json.dumps({"type": "FeatureCollection", "features": list(features)})


_TARGET_CASES: dict[str, tuple[str, str, str]] = {
    "csv: dose a word": ("t.csv", "id,lat,lon,dose_l\nA,44.6,7.9,lots\n", "not a number"),
    "csv: dose inf": ("t.csv", "id,lat,lon,dose_l\nA,44.6,7.9,inf\n", "finite"),
    "csv: dose nan": ("t.csv", "id,lat,lon,dose_l\nA,44.6,7.9,nan\n", "finite"),
    "csv: dose negative": ("t.csv", "id,lat,lon,dose_l\nA,44.60003,7.9003,-1\n", "negative"),
    "csv: latitude 144.6": ("t.csv", "id,lat,lon\nA,144.6,7.9\n", "outside -90..90"),
    "csv: longitude 1e308": ("t.csv", "id,lat,lon\nA,44.6,1e308\n", "outside"),
    "csv: latitude a word": ("t.csv", "id,lat,lon\nA,north,7.9\n", "no valid coordinates"),
    "csv: unknown EPSG": ("t.csv", "# crs: EPSG:999999\nid,x,y\nA,1,2\n", "unknown CRS"),
    "csv: no coordinate columns": ("t.csv", "id,a,b\nA,1,2\n", "latitude/longitude"),
    "csv: x/y without a CRS": ("t.csv", "id,x,y\nA,1,2\n", "CRS"),
    "csv: ragged row": ("t.csv", "id,lat,lon\nA,44.6,7.9,3,4\n", "cells"),
    "csv: header only": ("t.csv", "id,lat,lon\n", "no target rows"),
    "csv: empty": ("t.csv", "", "empty"),
    "csv: duplicated id": ("t.csv", "id,lat,lon\nA,44.60003,7.9003\nA,44.60004,7.9004\n",
                           "duplicated"),
    "geojson: properties a list": ("t.geojson", _fc(_point(7.9001, 44.6, [1, 2])),
                                   "'properties' is not an object"),
    "geojson: dose a word": ("t.geojson", _fc(_point(7.9001, 44.6, {"dose_l": "much"})),
                             "not a number"),
    "geojson: dose true": ("t.geojson", _fc(_point(7.9001, 44.6, {"dose_l": True})),
                           "not a number"),
    "geojson: MultiPoint of a number": (
        "t.geojson",
        json.dumps({"type": "FeatureCollection", "features": [{"type": "Feature",
                    "properties": {}, "geometry": {"type": "MultiPoint", "coordinates": 5}}]}),
        "not a list",
    ),
    "geojson: a polygon target": (
        "t.geojson", _fc(_point([[7.9, 44.6], [7.91, 44.6], [7.9, 44.61]], None, kind="Polygon")),
        "must be points",
    ),
    "geojson: latitude 144.6": ("t.geojson", _fc(_point(7.9, 144.6)), "outside"),
    "geojson: unknown geometry type": (
        "t.geojson",
        json.dumps({"type": "Feature", "properties": {}, "geometry": {"type": "Blob",
                    "coordinates": [1, 2]}}),
        "unsupported geometry",
    ),
    "geojson: geometry a string": (
        "t.geojson",
        json.dumps({"type": "Feature", "properties": {}, "geometry": "here"}),
        "'geometry' is not an object",
    ),
    "geojson: unknown legacy crs": (
        "t.geojson",
        json.dumps({"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name":
                    "EPSG:999999"}}, "features": [_point(1, 2)]}),
        "unknown CRS",
    ),
    "geojson: features an object": ("t.geojson", json.dumps({"type": "FeatureCollection",
                                    "features": {}}), "features"),
    "geojson: nested 100 000 deep": ("t.geojson", "[" * 100_000 + "]" * 100_000,
                                     "nested too deeply"),
    "geojson: not JSON": ("t.geojson", "{type: Feature}", "not JSON"),
    "geojson: a number": ("t.geojson", "42", "not a GeoJSON object"),
}  # fmt: skip
for _name, (_file, _text, _says) in _TARGET_CASES.items():
    CASES[f"targets {_name}"] = _targets(_file, _text, _says)


@case("targets csv: not UTF-8")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _write(folder, "t.csv", b"id,lat,lon\nA,44.6,7.9\n\xff\xfe\n")
    return _plan_cmd(folder, demo, targets=path), "t.csv"


# --- obstacles (GeoJSON) -------------------------------------------------------------------------


def _obstacle_variant(edit: Callable[[dict[str, Any]], None], says: str) -> Builder:
    def build(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
        doc = copy.deepcopy(demo["rows"])
        edit(doc)
        path = _write(folder, "rows.geojson", json.dumps(doc))
        return _plan_cmd(folder, demo, obstacles=path), says

    return build


_OBSTACLE_EDITS: dict[str, tuple[str, Any, str]] = {
    "height a word": ("features.0.properties.height_m", "tall", "not a number"),
    "height 1e300": ("features.0.properties.height_m", 1e300, "outside 0..300"),
    "height negative": ("features.0.properties.height_m", -3, "outside 0..300"),
    "width zero": ("features.0.properties.width_m", 0, "outside"),
    "width a list": ("features.0.properties.width_m", [1], "not a number"),
    "properties a list": ("features.0.properties", [1], "'properties' is not an object"),
    "coordinates a number": ("features.0.geometry.coordinates", 5, "malformed"),
    "a vertex of one number": ("features.0.geometry.coordinates", [[7.9], [7.91, 44.6]],
                               "malformed"),
    "a vertex at latitude 95": ("features.0.geometry.coordinates", [[7.9, 95.0], [7.91, 44.6]],
                                "not a longitude, latitude"),
    "geometry type unknown": ("features.0.geometry.type", "Curve", "unsupported geometry"),
    "geometry missing": ("features.0.geometry", None, "no geometry"),
    "feature a string": ("features.0", "row", "not an object"),
}  # fmt: skip
for _name, (_path, _value, _says) in _OBSTACLE_EDITS.items():
    CASES[f"obstacles: {_name}"] = _obstacle_variant(_set(_path, _value), _says)


@case("obstacles: nested 100 000 deep")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _write(folder, "rows.geojson", "[" * 100_000 + "]" * 100_000)
    return _plan_cmd(folder, demo, obstacles=path), "nested too deeply"


# --- DEMs ----------------------------------------------------------------------------------------


def _tif(path: Path, data: np.ndarray, crs: str | None = "EPSG:32632", **kw: Any) -> Path:
    with rasterio.open(
        path,
        "w",
        driver="GTiff",
        width=data.shape[1],
        height=data.shape[0],
        count=1,
        dtype=data.dtype,
        crs=crs,
        transform=from_origin(429000.0, 4939000.0, 1.0, 1.0),
        **kw,
    ) as dst:
        dst.write(data, 1)  # fmt: skip
    return path


def _dem_plan(folder: Path, dem: Path, lat_lon: str = "44.5967,7.8997") -> list[str]:
    targets = _write(folder, "t.csv", f"id,lat,lon\nA,{lat_lon}\n")
    return ["plan", "--dem", str(dem), "--targets", str(targets), "-o", str(folder / "o.plan")]


@case("dem: no CRS")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    dem = _tif(folder / "d.tif", np.full((50, 50), 300.0, np.float32), crs=None)
    return _dem_plan(folder, dem), "no CRS"


@case("dem: not a raster")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _dem_plan(folder, _write(folder, "d.tif", "this is not a GeoTIFF")), "not a readable"


@case("dem: a folder")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    (folder / "d.tif").mkdir()
    return _dem_plan(folder, folder / "d.tif"), "folder"


@case("dem: one pixel")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _dem_plan(folder, _tif(folder / "d.tif", np.full((1, 1), 3.0, np.float32))), "small"


@case("dem: unflagged -9999 voids under the target")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    data = np.full((200, 200), 300.0, np.float32)
    data[80:160, 80:160] = -9999.0  # no nodata tag: a void written as a number
    dem = _tif(folder / "d.tif", data)
    # the target sits in the void: it must be named as outside the data, not planned at -9999 m
    return _dem_plan(folder, dem, "44.59890,7.89961"), "nodata hole"


@case("dem: unflagged 32767 voids under the target")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    data = np.full((200, 200), 300.0, np.float32)
    data[80:160, 80:160] = 32767.0
    return _dem_plan(folder, _tif(folder / "d.tif", data), "44.59890,7.89961"), "nodata hole"


# --- the test ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_file(name: str, demo, tmp_path: Path, capsys) -> None:
    argv, says = CASES[name](tmp_path, demo)
    assert_refused(name, argv, says, tmp_path, capsys)


def test_there_are_many_cases() -> None:
    assert len(CASES) >= 100


@case("plan: QGC terrain altitudes never computed (real file)")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    source = Path(__file__).parents[1] / "data" / "qgc_TerrainTest-ArduCopter.plan"
    return _upload(Path(shutil.copyfile(source, folder / "t.plan"))), "have no altitude"
