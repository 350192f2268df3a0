"""Targets, obstacles and fields from the vector files farms bring (Shapefile, zipped Shapefile,
GeoPackage, KML/KMZ), written as real files with pyogrio/GDAL, read back through the same
readers as CSV and GeoJSON."""

from __future__ import annotations

import json
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
from farm_writers import kml_placemarks, wkb_line, wkb_point, wkb_polygon, write_vector
from pyproj import Transformer

from gcs.cli import main
from planner.coverage_plan import read_field_lon_lat
from planner.errors import InputFileError, TargetError
from planner.geo import GeoOrigin
from planner.obstacles import read_obstacles
from planner.targets import TargetSet, read_targets
from planner.vector_io import _WkbError, _WkbReader, read_vector_features, split_layer

UTM = "EPSG:32632"  # the demo vineyard is in the Langhe (zone 32 N)


def _utm(ts: TargetSet) -> tuple[np.ndarray, np.ndarray]:
    x, y = Transformer.from_crs("EPSG:4326", UTM, always_xy=True).transform(ts.lon_deg, ts.lat_deg)
    return np.asarray(x), np.asarray(y)


def _targets_shp(ts: TargetSet, path: Path, **names: str) -> Path:
    """The targets as a UTM shapefile (.shp .shx .dbf .prj), attribute names as asked."""
    x, y = _utm(ts)
    id_name, dose_name = names.get("id", "id"), names.get("dose", "dose_l")
    return write_vector(
        path, [wkb_point(a, b) for a, b in zip(x, y, strict=True)],
        {id_name: list(ts.ids), dose_name: list(ts.dose_l)}, crs=UTM,
    )  # fmt: skip


def _targets_gpkg(ts: TargetSet, path: Path, layer: str = "plants") -> Path:
    geoms = [wkb_point(lo, la) for lo, la in zip(ts.lon_deg, ts.lat_deg, strict=True)]
    return write_vector(path, geoms, {"name": list(ts.ids), "dose_l": list(ts.dose_l)},
                        layer=layer)  # fmt: skip


def _same_targets(a: TargetSet, b: TargetSet) -> None:
    assert a.ids == b.ids
    assert np.allclose(a.lat_deg, b.lat_deg, atol=1e-9, rtol=0)
    assert np.allclose(a.lon_deg, b.lon_deg, atol=1e-9, rtol=0)
    assert np.allclose(a.dose_l, b.dose_l)


def test_vineyard_targets_round_trip_shapefile_gpkg_zip(vineyard, tmp_path: Path) -> None:
    csv = read_targets(vineyard.targets)
    shp = _targets_shp(csv, tmp_path / "plants.shp")
    assert {p.suffix for p in tmp_path.iterdir()} >= {".shp", ".shx", ".dbf", ".prj"}
    _same_targets(csv, read_targets(shp))
    _same_targets(csv, read_targets(_targets_gpkg(csv, tmp_path / "farm.gpkg")))
    archive = tmp_path / "plants.zip"
    with zipfile.ZipFile(archive, "w") as zf:
        for p in tmp_path.glob("plants.*"):
            if p.suffix != ".zip":
                zf.write(p, p.name)
    _same_targets(csv, read_targets(archive))


def test_farm_attribute_names_are_understood(vineyard, tmp_path: Path) -> None:
    csv = read_targets(vineyard.targets)
    csv = TargetSet(ids=csv.ids, lat_deg=csv.lat_deg, lon_deg=csv.lon_deg,
                    dose_l=np.linspace(0.1, 0.4, len(csv.ids)), source="x")  # fmt: skip
    shp = _targets_shp(csv, tmp_path / "p.shp", id="PLANT_ID", dose="RATE_L")
    _same_targets(csv, read_targets(shp))


def test_gcs_plan_from_shapefile_and_gpkg_equals_plan_from_csv(vineyard, tmp_path: Path) -> None:
    csv = read_targets(vineyard.targets)
    inputs = {
        "csv": Path(vineyard.targets),
        "shp": _targets_shp(csv, tmp_path / "plants.shp"),
        "gpkg": _targets_gpkg(csv, tmp_path / "farm.gpkg"),
    }
    rows = json.loads(Path(vineyard.obstacles).read_text())["features"]
    lines = [f for f in rows if f["geometry"]["type"] == "LineString"]
    write_vector(tmp_path / "farm.gpkg", [wkb_line(f["geometry"]["coordinates"]) for f in lines],
                 {"name": [f["properties"]["name"] for f in lines],
                  "height_m": [f["properties"]["height_m"] for f in lines],
                  "kind": ["row"] * len(lines)},
                 geometry_type="LineString", layer="rows", append=True)  # fmt: skip
    plans = {}
    for name, targets in inputs.items():
        out = tmp_path / f"{name}.plan"
        report = tmp_path / f"{name}.json"
        obstacles = f"{tmp_path / 'farm.gpkg'}:rows" if name == "gpkg" else str(vineyard.obstacles)
        assert main(["plan", "--dem", str(vineyard.dem), "--targets", str(targets),
                     "--obstacles", obstacles, "--home", vineyard.home_arg,
                     "-o", str(out), "--report", str(report), "--no-progress"]) == 0  # fmt: skip
        plans[name] = (json.loads(out.read_text())["mission"]["items"],
                       json.loads(report.read_text()))  # fmt: skip
    items, report = plans["csv"]
    for name in ("shp", "gpkg"):
        other_items, other = plans[name]
        assert [s["targets"] for s in other["sorties"]] == [s["targets"] for s in report["sorties"]]
        assert other["path_length_m"] == pytest.approx(report["path_length_m"], abs=0.01)
        assert len(other_items) == len(items)
        for a, b in zip(items, other_items, strict=True):
            assert a["command"] == b["command"]
            pa = [np.nan if v is None else v for v in a["params"]]
            pb = [np.nan if v is None else v for v in b["params"]]
            assert np.allclose(pa, pb, atol=1e-7, equal_nan=True), name


def test_layers_are_chosen_by_use_and_by_name(tmp_path: Path) -> None:
    gpkg = tmp_path / "farm.gpkg"
    write_vector(gpkg, [wkb_point(7.9, 44.6), wkb_point(7.9001, 44.6)],
                 {"name": ["a", "b"]}, layer="plants")  # fmt: skip
    ring = [(7.899, 44.599), (7.902, 44.599), (7.902, 44.601), (7.899, 44.601)]
    write_vector(gpkg, [wkb_polygon(ring)], {"name": ["block 1"]}, geometry_type="Polygon",
                 layer="field", append=True)  # fmt: skip
    assert read_targets(gpkg).ids == ("a", "b")  # the only point layer
    assert np.allclose(read_field_lon_lat(gpkg)[:4], ring)  # the only polygon layer
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=0.0)
    with pytest.raises(InputFileError, match=r"2 layers: plants \(Point\), field \(Polygon\); "
                       r"name one as farm.gpkg:LAYER"):  # fmt: skip
        read_obstacles(gpkg, origin)
    obstacles = read_obstacles(f"{gpkg}:field", origin, default_height_m=3.0)
    assert len(obstacles) == 1 and obstacles.items[0].polygon_enu is not None
    assert read_targets(f"{gpkg}|layername=plants").ids == ("a", "b")
    with pytest.raises(InputFileError, match=r"no layer 'trees' \(layers: plants, field"):
        read_targets(f"{gpkg}:trees")
    assert split_layer(f"{gpkg}:plants") == (gpkg, "plants")
    write_vector(gpkg, [wkb_point(7.91, 44.61)], {"name": ["t"]}, layer="trees", append=True)
    with pytest.raises(InputFileError, match="3 layers, 2 of them point layers"):
        read_targets(gpkg)


def test_obstacles_from_shapefiles_equal_the_geojson(vineyard, tmp_path: Path) -> None:
    doc = json.loads(Path(vineyard.obstacles).read_text())["features"]
    origin = GeoOrigin(lat_deg=vineyard.home_lat_deg, lon_deg=vineyard.home_lon_deg, alt_m=0.0)
    reference = read_obstacles(vineyard.obstacles, origin)
    lines = [f for f in doc if f["geometry"]["type"] == "LineString"]
    to_utm = Transformer.from_crs("EPSG:4326", UTM, always_xy=True)
    coords = [np.asarray(f["geometry"]["coordinates"]) for f in lines]
    geoms = [wkb_line(np.column_stack(to_utm.transform(c[:, 0], c[:, 1]))) for c in coords]
    shp = write_vector(tmp_path / "rows.shp", geoms,
                       {"NAME": [f["properties"]["name"] for f in lines],
                        "HEIGHT": [f["properties"]["height_m"] for f in lines],
                        "WIDTH_M": [f["properties"]["width_m"] for f in lines],
                        "KIND": ["vine_row"] * len(lines)},
                       crs=UTM, geometry_type="LineString")  # fmt: skip
    read = read_obstacles(shp, origin)
    rows = [o for o in reference.items if o.kind == "row"]
    assert len(read) == len(rows) == len(lines)
    for a, b in zip(rows, read.items, strict=True):
        assert (a.name, a.kind, a.height_m, a.width_m) == (b.name, b.kind, b.height_m, b.width_m)
        assert a.line_enu is not None and b.line_enu is not None
        assert np.allclose(a.line_enu, b.line_enu, atol=1e-3)


def test_kml_and_kmz_placemarks_in_folders(tmp_path: Path) -> None:
    one = kml_placemarks([
        ("v1", "<Point><coordinates>7.9001,44.6001,0</coordinates></Point>", {"dose_l": 0.3}),
        ("v2", "<Point><coordinates>7.9002,44.6001,0</coordinates></Point>", {"dose_l": 0.4}),
    ])  # fmt: skip
    kml = tmp_path / "vines.kml"
    kml.write_text(one)
    ts = read_targets(kml)
    assert ts.ids == ("v1", "v2")
    assert np.allclose(ts.dose_l, [0.3, 0.4])
    assert np.allclose(ts.lon_deg, [7.9001, 7.9002]) and np.allclose(ts.lat_deg, 44.6001)
    folders = one.replace("<Placemark><name>v2", "</Folder><Folder><name>row 2</name>"
                          "<Placemark><name>v2").replace(
        "<name>farm</name>", "<name>farm</name><Folder><name>row 1</name>").replace(
        "</Document>", "</Folder></Document>")  # fmt: skip
    kml.write_text(folders)
    assert read_targets(kml).ids == ("v1", "v2")  # the folders of one map are read together
    kmz = tmp_path / "vines.kmz"
    with zipfile.ZipFile(kmz, "w") as zf:
        zf.writestr("doc.kml", one)
    assert read_targets(kmz).ids == ("v1", "v2")
    field = tmp_path / "field.kml"
    field.write_text(kml_placemarks([("block", "<Polygon><outerBoundaryIs><LinearRing>"
                     "<coordinates>7.9,44.6 7.91,44.6 7.91,44.61 7.9,44.6</coordinates>"
                     "</LinearRing></outerBoundaryIs></Polygon>", {})]))  # fmt: skip
    assert np.allclose(read_field_lon_lat(field), [[7.9, 44.6], [7.91, 44.6], [7.91, 44.61],
                                                   [7.9, 44.6]])  # fmt: skip


def test_doses_all_or_none(tmp_path: Path) -> None:
    pts = [wkb_point(7.9, 44.6), wkb_point(7.9001, 44.6), wkb_point(7.9002, 44.6)]
    none = write_vector(tmp_path / "a.gpkg", pts, {"name": ["a", "b", "c"],
                                                   "dose_l": [float("nan")] * 3})  # fmt: skip
    assert np.isnan(read_targets(none).dose_l).all()  # the default --dose applies
    doses = [0.2, float("nan"), 0.3]
    holes = write_vector(tmp_path / "b.gpkg", pts, {"name": ["a", "b", "c"], "dose_l": doses})
    with pytest.raises(InputFileError, match=r"1 of 3 features have no dose \(empty or NaN\): b"):
        read_targets(holes)


def test_no_crs_is_refused_unless_given(vineyard, tmp_path: Path) -> None:
    csv = read_targets(vineyard.targets)
    shp = _targets_shp(csv, tmp_path / "plants.shp")
    shp.with_suffix(".prj").unlink()
    with pytest.raises(InputFileError, match=r"has no CRS.*add its \.prj"):
        read_targets(shp)
    _same_targets(csv, read_targets(shp, crs=UTM))


def test_polygons_are_not_targets(tmp_path: Path) -> None:
    ring = [(7.899, 44.599), (7.902, 44.599), (7.902, 44.601)]
    shp = write_vector(tmp_path / "f.shp", [wkb_polygon(ring)], {"name": ["block"]},
                       geometry_type="Polygon")  # fmt: skip
    with pytest.raises(TargetError, match="block is a Polygon, targets must be points"):
        read_targets(shp)


def test_wkb_reader_multi_parts_and_truncation() -> None:
    parts: list[np.ndarray] = []
    multi = struct.pack("<BII", 1, 4, 2) + wkb_point(1, 2) + wkb_point(3, 4)
    geom = _WkbReader(multi, parts, [100]).geometry()
    assert geom["type"] == "MultiPoint" and len(parts) == 2
    big = wkb_line([(0, 0), (1, 1)])
    with pytest.raises(_WkbError, match="truncated"):
        _WkbReader(big[:-8], [], [100]).geometry()
    lying = struct.pack("<BII", 1, 2, 2**31) + big[9:]
    with pytest.raises(_WkbError, match="count larger than the data"):
        _WkbReader(lying, [], [100]).geometry()
    with pytest.raises(_WkbError, match="more than"):
        _WkbReader(big, [], [1]).geometry()
    with pytest.raises(_WkbError, match="unsupported geometry type"):
        _WkbReader(struct.pack("<BI", 1, 15) + b"\0" * 8, [], [100]).geometry()
    z = struct.pack("<BIddd", 1, 1001, 5.0, 6.0, 7.0)
    assert _WkbReader(z, [], [10]).geometry()["coordinates"].tolist() == [[5.0, 6.0]]


def test_features_carry_lower_cased_attributes(tmp_path: Path) -> None:
    shp = write_vector(tmp_path / "t.shp", [wkb_point(7.9, 44.6)],
                       {"Name": ["walnut"], "HEIGHT": [9.0], "Type": ["tree"]})  # fmt: skip
    (feature,) = read_vector_features(shp)
    assert feature["properties"]["name"] == "walnut"
    assert feature["properties"]["height_m"] == 9.0 and feature["properties"]["kind"] == "tree"
    assert feature["geometry"] == {"type": "Point", "coordinates": [7.9, 44.6]}


def test_the_dose_rule_is_for_targets_only(tmp_path: Path) -> None:
    pts = [wkb_point(7.9, 44.6), wkb_point(7.9005, 44.6)]
    gpkg = write_vector(tmp_path / "trees.gpkg", pts, {"name": ["oak", "elm"], "kind": ["tree"] * 2,
                        "dose_l": [0.5, float("nan")]})  # fmt: skip
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=0.0)
    assert [o.name for o in read_obstacles(gpkg, origin).items] == ["oak", "elm"]
    with pytest.raises(InputFileError, match="have no dose"):
        read_targets(gpkg)


def test_mixed_point_layers_take_the_general_parser(tmp_path: Path) -> None:
    multi = struct.pack("<BII", 1, 4, 2) + wkb_point(7.9002, 44.6) + wkb_point(7.9003, 44.6)
    gpkg = write_vector(tmp_path / "mixed.gpkg", [wkb_point(7.9001, 44.6), multi],
                        {"name": ["a", "b"]}, geometry_type="Unknown")  # fmt: skip
    ts = read_targets(gpkg)
    assert ts.ids == ("a", "b#0", "b#1")
    assert np.allclose(ts.lon_deg, [7.9001, 7.9002, 7.9003]) and np.allclose(ts.lat_deg, 44.6)
