"""Hostile farm inputs (Shapefile, GeoPackage, KML, prescription GeoTIFFs): the command line
answers with exit 2 and one line on stderr naming the file and the problem, no traceback,
nothing written, every file in the folder byte for byte as before (as tests/hostile/
test_hostile_files.py does for the other readers)."""

from __future__ import annotations

import shutil
import struct
import subprocess
import sys
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rasterio
from farm_writers import (
    kml_placemarks,
    wkb_line,
    wkb_point,
    wkb_polygon,
    write_dose_tiff,
    write_vector,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from rasterio.transform import from_origin
from refusals import assert_refused

from planner.targets import read_targets
from planner.vector_io import _WkbError, _WkbReader
from planner.vineyard import CRS_EPSG, _site_utm

Builder = Callable[[Path, dict[str, Any]], tuple[list[str], str]]
CASES: dict[str, Builder] = {}
UTM = f"EPSG:{CRS_EPSG}"


def case(name: str) -> Callable[[Builder], Builder]:
    def register(build: Builder) -> Builder:
        CASES[name] = build
        return build

    return register


@pytest.fixture(scope="module")
def demo(vineyard) -> dict[str, Any]:
    ts = read_targets(vineyard.targets)
    return {"dem": Path(vineyard.dem), "home": vineyard.home_arg, "ids": list(ts.ids),
            "lon": ts.lon_deg.tolist(), "lat": ts.lat_deg.tolist()}  # fmt: skip


def _plan(folder: Path, demo: dict[str, Any], *args: str) -> list[str]:
    dem = Path(shutil.copyfile(demo["dem"], folder / "dem.tif"))
    return ["plan", "--dem", str(dem), "--home", demo["home"], "-o", str(folder / "out.plan"),
            "--no-progress", *args]  # fmt: skip


def _points(demo: dict[str, Any]) -> list[bytes]:
    return [wkb_point(lo, la) for lo, la in zip(demo["lon"], demo["lat"], strict=True)]


def _shp(folder: Path, demo: dict[str, Any], **fields: list[Any]) -> Path:
    return write_vector(folder / "plants.shp", _points(demo), {"id": demo["ids"], **fields})


def _targets(folder: Path, demo: dict[str, Any], path: Path | str) -> list[str]:
    return _plan(folder, demo, "--targets", str(path))


# --- vector targets -----------------------------------------------------------------------------


@case("shapefile without its .shx")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.with_suffix(".shx").unlink()
    return _targets(folder, demo, shp), "plants.shp: the shapefile's .shx (index) is missing"


@case("shapefile without its .dbf")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.with_suffix(".dbf").unlink()
    return _targets(folder, demo, shp), "plants.shp: the shapefile's .dbf (attributes) is missing"


@case("shapefile without a CRS (.prj)")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.with_suffix(".prj").unlink()
    return _targets(folder, demo, shp), "plants.shp: has no CRS, so it cannot be placed"


@case("shapefile .prj that is not a CRS")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.with_suffix(".prj").write_text("PROJCS[nonsense")
    return _targets(folder, demo, shp), "plants.shp"


@case("shapefile truncated")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.write_bytes(shp.read_bytes()[:150])
    return _targets(folder, demo, shp), "plants.shp"


@case("shapefile of random bytes")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.write_bytes(np.random.default_rng(1).bytes(4000))
    return _targets(folder, demo, shp), "plants.shp: not a readable vector file"


@case("shapefile of lines as targets")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    line = [(demo["lon"][0], demo["lat"][0]), (demo["lon"][1], demo["lat"][1])]
    shp = write_vector(folder / "rows.shp", [wkb_line(line)], {"name": ["row 1"]},
                       geometry_type="LineString")  # fmt: skip
    return _targets(folder, demo, shp), "row 1 is a LineString, targets must be points"


@case("shapefile dose a word")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo, dose_l=["lots"] * len(demo["ids"]))
    return _targets(folder, demo, shp), "dose 'lots' is not a number"


@case("shapefile negative dose")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo, dose_l=[-0.2] * len(demo["ids"]))
    return _targets(folder, demo, shp), "negative dose"


@case("shapefile longitude 500 in WGS84")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = write_vector(folder / "p.shp", [wkb_point(500.0, 44.6)], {"id": ["far"]})
    return _targets(folder, demo, shp), "is not a longitude, latitude"


@case("a folder named plants.shp")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    (folder / "plants.shp").mkdir()
    return _targets(folder, demo, folder / "plants.shp"), "plants.shp: is a folder"


@case("missing GeoPackage")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    return _targets(folder, demo, folder / "none.gpkg"), "none.gpkg: no such file"


@case("GeoPackage empty layer")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    gpkg = write_vector(folder / "farm.gpkg", [], {"name": []}, layer="plants")
    return _targets(folder, demo, gpkg), "farm.gpkg: no features (the layer is empty)"


@case("GeoPackage NaN dose on one plant")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doses = [0.2] * len(demo["ids"])
    doses[3] = float("nan")
    gpkg = write_vector(folder / "farm.gpkg", _points(demo), {"name": demo["ids"],
                        "dose_l": doses})  # fmt: skip
    return _targets(folder, demo, gpkg), f"have no dose (empty or NaN): {demo['ids'][3]}"


@case("GeoPackage infinite dose")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doses = [0.2] * len(demo["ids"])
    doses[2] = float("inf")
    gpkg = write_vector(folder / "farm.gpkg", _points(demo), {"name": demo["ids"],
                        "dose_l": doses})  # fmt: skip
    return _targets(folder, demo, gpkg), "is not a finite number"


@case("GeoPackage with two point layers")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    gpkg = write_vector(folder / "farm.gpkg", _points(demo), {"name": demo["ids"]}, layer="a")
    write_vector(gpkg, _points(demo)[:2], {"name": demo["ids"][:2]}, layer="b", append=True)
    return _targets(folder, demo, gpkg), "farm.gpkg: has 2 layers, 2 of them point layers"


@case("GeoPackage layer that is not there")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    gpkg = write_vector(folder / "farm.gpkg", _points(demo), {"name": demo["ids"]}, layer="a")
    return _targets(folder, demo, f"{gpkg}:vines"), "farm.gpkg: no layer 'vines'"


@case("GeoPackage of random bytes")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "farm.gpkg"
    path.write_bytes(b"SQLite format 3\0" + np.random.default_rng(2).bytes(5000))
    return _targets(folder, demo, path), "farm.gpkg: not a readable vector file"


@case("zip with no shapefile inside")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "plants.zip"
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("readme.txt", "nothing here")
    return _targets(folder, demo, path), "plants.zip"


@case("KML that is not XML")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "vines.kml"
    path.write_text("<kml><Document><Placemark><Point><coordinates>7.9,44")
    return _targets(folder, demo, path), "vines.kml"


@case("KML with no placemarks")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "vines.kml"
    path.write_text(kml_placemarks([]))
    return _targets(folder, demo, path), "vines.kml"


@case("KML point with a word for a coordinate")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "vines.kml"
    path.write_text(kml_placemarks([("v1", "<Point><coordinates>east,44.6</coordinates>"
                                     "</Point>", {})]))  # fmt: skip
    return _targets(folder, demo, path), "vines.kml"


@case("--plants without --prescription")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    return [*_targets(folder, demo, shp), "--plants", str(shp)], "--plants goes with"


@case("report over the GeoPackage the targets come from")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    gpkg = write_vector(folder / "farm.gpkg", _points(demo), {"name": demo["ids"]}, layer="a")
    argv = [*_targets(folder, demo, f"{gpkg}:a"), "--report", str(gpkg)]
    return argv, "farm.gpkg: is the targets file (--targets) this command reads"


@case("report over a shapefile's .dbf")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    argv = [*_targets(folder, demo, shp), "--report", str(shp.with_suffix(".dbf"))]
    return argv, "plants.dbf: is the targets file (--targets) this command reads"


# --- obstacles and fields ----------------------------------------------------------------------


@case("obstacles: building with no height")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    lo, la = demo["lon"][0], demo["lat"][0]
    ring = [(lo, la), (lo + 1e-4, la), (lo + 1e-4, la + 1e-4)]
    props = {"name": ["shed"], "kind": ["building"]}
    gpkg = write_vector(folder / "farm.gpkg", [wkb_polygon(ring)], props, geometry_type="Polygon")
    shp = _shp(folder, demo)
    return [*_targets(folder, demo, shp), "--obstacles", str(gpkg)], "shed: no height_m property"


@case("obstacles: tree 1000 m high")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = write_vector(folder / "trees.shp", [wkb_point(demo["lon"][0], demo["lat"][0])],
                       {"name": ["oak"], "kind": ["tree"], "height_m": [1000.0]})  # fmt: skip
    plants = _shp(folder, demo)
    return [*_targets(folder, demo, plants), "--obstacles", str(shp)], "height_m 1000 is outside"


@case("field: a shapefile of points")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    return _plan(folder, demo, "--field", str(shp)), "plants.shp: no Polygon feature"


# --- prescription maps ----------------------------------------------------------------------------


def _rx(folder: Path, doses: np.ndarray, **kw: Any) -> Path:
    west0, south0 = _site_utm()
    crs = kw.pop("crs", UTM)
    return write_dose_tiff(folder / "rx.tif", doses, west=west0 - 2.5, north=south0 + 52.5,
                           cell_m=5.0, crs=crs, **kw)  # fmt: skip


def _prescribe(folder: Path, demo: dict[str, Any], path: Path, *extra: str) -> list[str]:
    return _plan(folder, demo, "--prescription", str(path), *extra)


@case("prescription: a huge raster")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "rx.tif"
    west0, south0 = _site_utm()
    with rasterio.open(path, "w", driver="GTiff", width=200_000, height=100_000, count=1,
                       dtype="float32", crs=UTM, transform=from_origin(west0, south0, 0.1, 0.1),
                       tiled=True, compress="deflate", SPARSE_OK="TRUE"):  # fmt: skip
        pass  # no block written: a few hundred bytes on disk, 80 GB of cells
    return _prescribe(folder, demo, path), "200000 x 100000 cells (20000 M, more than 60 M)"


@case("prescription: more cells above the threshold than targets allowed")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    west0, south0 = _site_utm()
    path = write_dose_tiff(folder / "rx.tif", np.full((600, 600), 0.3, dtype=np.float32),
                           west=west0, north=south0 + 30, cell_m=0.05, crs=UTM)  # fmt: skip
    return _prescribe(folder, demo, path), "more than 250000 cells are above the threshold"


@case("prescription: three bands")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "rx.tif"
    with rasterio.open(path, "w", driver="GTiff", width=4, height=4, count=3, dtype="uint8",
                       crs=UTM, transform=from_origin(*_site_utm(), 5.0, 5.0)) as dst:  # fmt: skip
        dst.write(np.ones((3, 4, 4), dtype=np.uint8))
    return _prescribe(folder, demo, path), "rx.tif: has 3 bands: a prescription map has one"


@case("prescription: no CRS")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _rx(folder, np.full((11, 11), 0.3), crs=None)
    return _prescribe(folder, demo, path), "rx.tif: raster has no CRS"


@case("prescription: a unit that is not a dose")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _rx(folder, np.full((11, 11), 30.0), units="kg/ha")
    return _prescribe(folder, demo, path), "rx.tif: band unit 'kg/ha' is not a dose"


@case("prescription: an infinite dose")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    doses = np.full((11, 11), 0.3)
    doses[4, 7] = np.inf
    return _prescribe(folder, demo, _rx(folder, doses)), "row 4 column 7 holds an infinite dose"


@case("prescription: nothing above the threshold")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _rx(folder, np.full((11, 11), 0.3))
    return _prescribe(folder, demo, path, "--threshold", "0.5"), "no cell is above the threshold"


@case("prescription: all nodata")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = _rx(folder, np.full((11, 11), -1.0))
    return _prescribe(folder, demo, path), "rx.tif: no cell is above the threshold 0"


@case("prescription: a text file")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    path = folder / "rx.tif"
    path.write_text("dose map\n")
    return _prescribe(folder, demo, path), "rx.tif: not a readable raster"


@case("prescription: every plant off the map")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    west0, south0 = _site_utm()
    path = write_dose_tiff(folder / "rx.tif", np.full((4, 4), 0.3), west=west0 + 1000,
                           north=south0 + 1000, cell_m=5.0, crs=UTM)  # fmt: skip
    shp = _shp(folder, demo)
    return _prescribe(folder, demo, path, "--plants", str(shp)), "no plant of"


@case("prescription: cells outside the DEM")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    west0, south0 = _site_utm()
    path = write_dose_tiff(folder / "rx.tif", np.full((4, 4), 0.3), west=west0 + 1000,
                           north=south0 + 1000, cell_m=5.0, crs=UTM)  # fmt: skip
    return _prescribe(folder, demo, path), "rx.tif: targets outside the DEM"


@case("prescription: plants file with a bad CRS")
def _(folder: Path, demo: dict[str, Any]) -> tuple[list[str], str]:
    shp = _shp(folder, demo)
    shp.with_suffix(".prj").unlink()
    path = _rx(folder, np.full((11, 11), 0.3))
    return _prescribe(folder, demo, path, "--plants", str(shp)), "plants.shp: has no CRS"


# --- the test ------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_farm_input(name: str, demo, tmp_path: Path, capsys) -> None:
    argv, says = CASES[name](tmp_path, demo)
    assert_refused(name, argv, says, tmp_path, capsys)


def test_gdal_says_nothing_else_on_the_real_stderr(demo, tmp_path: Path) -> None:
    """GDAL and pyogrio write to the process's stderr (file descriptor 2) and through Python
    warnings, which capsys cannot see: run the worst cases as a real process."""
    for name in ("GeoPackage of random bytes", "GeoPackage empty layer", "shapefile truncated",
                 "KML that is not XML"):  # fmt: skip
        folder = tmp_path / str(abs(hash(name)))
        folder.mkdir()
        argv, says = CASES[name](folder, demo)
        run = subprocess.run([sys.executable, "-m", "gcs.cli", *argv], capture_output=True,
                             text=True, timeout=120)  # fmt: skip
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 2, (name, run.stderr)
        assert len(lines) == 1 and says in lines[0], (name, run.stderr)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200), st.sampled_from([b"", b"\x01\x01\x00\x00\x00",
                                                 b"\x01\x06\x00\x00\x00", b"\x00\x00\x00\x00\x07"]))
def test_wkb_reader_gives_a_geometry_or_its_error(tail: bytes, head: bytes) -> None:
    """Hostile geometry blobs (a GeoPackage stores them as it was given them)."""
    parts: list[np.ndarray] = []
    try:
        geom = _WkbReader(head + tail, parts, [10_000]).geometry()
    except _WkbError:
        return
    assert geom["type"] in ("Point", "LineString", "Polygon", "MultiPoint", "MultiLineString",
                            "MultiPolygon", "GeometryCollection")  # fmt: skip
    assert sum(len(p) for p in parts) <= 10_000


def test_wkb_point_helper_is_little_endian_iso() -> None:
    assert wkb_point(1.0, 2.0) == struct.pack("<BIdd", 1, 1, 1.0, 2.0)
