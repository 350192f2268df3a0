"""Vector files farms bring (Shapefile, zipped Shapefile, GeoPackage, KML/KMZ) read through
pyogrio (GDAL) into the same GeoJSON-like features the GeoJSON readers use, in WGS84.

`load_features_any(path, geometry=...)` is what the target, obstacle and field readers call:
GeoJSON goes to `planner.geojson.load_features`, the formats here to `read_vector_features`.

Layers: `farm.gpkg:plants` (or QGIS's `farm.gpkg|layername=plants`) picks a layer. With none
named, a file of one layer is read whole; in a file of several, the layers whose geometry fits
the use are taken (points for targets, polygons for a field, any for obstacles): a GeoPackage
must then have exactly one such layer (the error lists them), while in KML/KMZ, whose layers
are folders of one map, all fitting folders are read together.

CRS: the file's own (a shapefile's .prj, a GeoPackage's SRS) reprojected to WGS84 with pyproj;
KML is WGS84 by definition; any other file without a CRS is refused, unless the caller gives
one (`crs`).

Attributes are lower-cased, and common farm names are copied to the names the readers know:
`dose`, `rate_l`, `litres`, `volume_l` -> `dose_l`; `height` -> `height_m`; `type`/`class` ->
`kind`; `plant_id`/`vine_id` -> `id`. For targets (`doses=True`) an empty (null or NaN) dose
means "no dose" (the planner's default applies) only when no feature of the file has one; a
file where some features have a dose and others not is refused, naming them (a prescription
with holes).

Bounded: at most MAX_FEATURES features and MAX_VERTICES vertices are read.
"""

from __future__ import annotations

import logging
import math
import re
import struct
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal

import numpy as np

from planner.errors import InputFileError
from planner.geojson import check_lon_lat, load_features

log = logging.getLogger(__name__)

__all__ = [
    "MAX_FEATURES",
    "MAX_VERTICES",
    "VECTOR_SUFFIXES",
    "input_files",
    "is_vector_path",
    "load_features_any",
    "read_vector_features",
    "split_layer",
]

Geometry = Literal["point", "line", "polygon", "any"]

VECTOR_SUFFIXES = (".shp", ".zip", ".gpkg", ".kml", ".kmz")
#: a 25 ha vineyard at 1 m x 2.5 m is 100 000 vines; refuse what no farm file holds
MAX_FEATURES = 250_000
MAX_VERTICES = 5_000_000
_KML = (".kml", ".kmz")
_LAYER_RE = re.compile(
    r"^(?P<file>.+\.(?:gpkg|kml|kmz|zip|shp))(?:\|layername=|:)(?P<layer>[^/\\]+)$", re.IGNORECASE
)
_SYNONYMS = {
    "dose_l": ("dose", "rate_l", "litres", "liters", "volume_l", "dose_litre"),
    "height_m": ("height", "hgt", "height_mt"),
    "width_m": ("width",),
    "radius_m": ("radius",),
    "kind": ("type", "class"),
    "id": ("plant_id", "vine_id", "plantid", "vineid", "fid_1"),
}
_GEOMETRY_WORDS = {"point": "Point", "line": "LineString", "polygon": "Polygon"}
_DOSE_NAMES = 5
_SHAPEFILE_SIDES = (".shx", ".dbf", ".prj", ".cpg", ".qix", ".sbn", ".sbx", ".qmd", ".shp.xml")


def split_layer(path: str | Path) -> tuple[Path, str | None]:
    """(file, layer or None) of `farm.gpkg:plants` / `farm.gpkg|layername=plants` / a path."""
    text = str(path)
    if Path(text).exists():
        return Path(text), None
    match = _LAYER_RE.match(text)
    if match:
        return Path(match["file"]), match["layer"]
    return Path(text), None


def input_files(path: str | Path) -> list[Path]:
    """The files a read of `path` uses: the file without its layer suffix, and a shapefile's
    side files (so no output can be written over one of them)."""
    file = split_layer(path)[0]
    if file.suffix.lower() != ".shp":
        return [file]
    stem = file.with_suffix("")
    return (
        [file]
        + [Path(f"{stem}{side}") for side in _SHAPEFILE_SIDES]
        + [Path(f"{stem}{side.upper()}") for side in _SHAPEFILE_SIDES]
    )


def is_vector_path(path: str | Path) -> bool:
    """True for the formats this module reads (by extension, a layer suffix allowed)."""
    return split_layer(path)[0].suffix.lower() in VECTOR_SUFFIXES


def load_features_any(
    path: str | Path, *, geometry: Geometry = "any", crs: str | None = None, doses: bool = False
) -> tuple[list[dict[str, Any]], str | None]:
    """(features, crs name) as `planner.geojson.load_features` gives them, for GeoJSON and for
    the vector formats here (whose coordinates come back in WGS84: crs name None)."""
    if is_vector_path(path):
        return read_vector_features(path, geometry=geometry, crs=crs, doses=doses), None
    return load_features(path)


@contextmanager
def _gdal_warnings(where: object) -> Iterator[None]:
    """GDAL's warnings (pyogrio's RuntimeWarnings) are logged if the read succeeds and dropped
    if it fails (the error then says what is wrong, in one line)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield
    for w in caught:
        log.warning("%s: %s", where, str(w.message).splitlines()[0][:200] if str(w.message) else "")


def _call(where: object, what: str, fn: Callable[[], Any]) -> Any:
    """fn() under _gdal_warnings; GDAL's errors as InputFileError(where, what (first line))."""
    try:
        with _gdal_warnings(where):
            return fn()
    except Exception as exc:  # pyogrio's DataSourceError, DataLayerError, FieldError, ...
        raise InputFileError(where, f"{what} ({_first_line(exc)})") from None


def _first_line(exc: BaseException) -> str:
    """GDAL's message, first line, without its driver-prefix advice; SQLite's as a word."""
    lines = str(exc).strip().splitlines()
    text = (lines[0] if lines else type(exc).__name__).split("; It might help")[0]
    if "file is not a database" in text:
        return "not an SQLite database"
    return text.replace("/vsizip/", "")[:200]


def _check_file(file: Path) -> None:
    if not file.exists():
        raise InputFileError(file, "no such file")
    if file.is_dir():
        raise InputFileError(file, "is a folder, not a vector file")
    if file.suffix.lower() == ".shp":
        for side, what in ((".shx", "index"), (".dbf", "attributes")):
            if not any(file.with_suffix(s).exists() for s in (side, side.upper())):
                raise InputFileError(
                    file,
                    f"the shapefile's {side} ({what}) is missing: copy the .shp, .shx, .dbf "
                    "and .prj together, or send them as one .zip",
                )


def _fits(layer_geometry: str | None, geometry: Geometry) -> bool:
    if layer_geometry is None:
        return False
    if geometry == "any":
        return True
    word = _GEOMETRY_WORDS[geometry]
    kind = layer_geometry.replace(" Z", "").replace(" M", "").replace("Multi", "")
    return kind == word or kind in ("Unknown", "Geometry", "GeometryCollection")


def _layers(file: Path, layer: str | None, geometry: Geometry) -> list[str | None]:
    import pyogrio

    found = _call(file, "not a readable vector file", lambda: pyogrio.list_layers(file))
    listed = [(str(n), None if g is None else str(g)) for n, g in found]
    if layer is not None:
        if layer not in [n for n, _ in listed]:
            names = ", ".join(n for n, _ in listed[:10]) or "none"
            raise InputFileError(file, f"no layer {layer!r} (layers: {names})")
        return [layer]
    if not listed:
        raise InputFileError(file, "has no layers: nothing to read")
    if len(listed) == 1:
        return [None]
    fitting = [n for n, g in listed if _fits(g, geometry)]
    if file.suffix.lower() in _KML and fitting:
        return list(fitting)
    if len(fitting) == 1:
        log.info("%s: reading layer %r (the only %s layer)", file, fitting[0], geometry)
        return list(fitting)
    shown = ", ".join(f"{n} ({g or 'no geometry'})" for n, g in listed[:10])
    which = ""
    if geometry != "any":
        which = f", {len(fitting) or 'none'} of them {_GEOMETRY_WORDS[geometry].lower()} layers"
    raise InputFileError(
        file, f"has {len(listed)} layers{which}: {shown}; name one as {file.name}:LAYER"
    )


def read_vector_features(
    path: str | Path, *, geometry: Geometry = "any", crs: str | None = None, doses: bool = False
) -> list[dict[str, Any]]:
    """GeoJSON-like features (geometry with WGS84 lon/lat lists, lower-cased properties) of a
    Shapefile, zipped Shapefile, GeoPackage or KML/KMZ; InputFileError naming the file for
    anything unreadable, too large or without a CRS (and, with `doses`, for doses given on
    some features only)."""
    file, layer = split_layer(path)
    _check_file(file)
    features: list[dict[str, Any]] = []
    for name in _layers(file, layer, geometry):
        features += _read_layer(file, name, crs, len(features))
    if not features:
        raise InputFileError(file, "no features (the layer is empty)")
    if doses:
        _check_doses(file, features)
    return features


def _read_layer(
    file: Path, layer: str | None, crs: str | None, already: int
) -> list[dict[str, Any]]:
    import pyogrio.raw

    where = file if layer is None else f"{file}:{layer}"
    meta, _fids, wkbs, field_data = _call(
        where,
        "not a readable vector file",
        lambda: pyogrio.raw.read(
            file, layer=layer, force_2d=True, max_features=MAX_FEATURES - already + 1
        ),
    )
    if already + len(wkbs) > MAX_FEATURES:
        raise InputFileError(where, f"more than {MAX_FEATURES} features: split the file")
    file_crs = meta.get("crs")
    if file_crs is None and file.suffix.lower() in _KML:
        file_crs = "EPSG:4326"
    if file_crs is None:
        file_crs = crs
    if file_crs is None:
        hint = "add its .prj" if file.suffix.lower() in (".shp", ".zip") else "save it with one"
        raise InputFileError(where, f"has no CRS, so it cannot be placed on the map: {hint}")
    names = [str(n).lower() for n in meta.get("fields", [])]
    parts: list[np.ndarray] = []
    geometries: list[dict[str, Any] | None] = []
    points = _simple_points(wkbs)
    if points is not None:  # the usual plant layer: one vectorised read, no parser
        parts.append(points)
    else:
        budget = [MAX_VERTICES]
        for index, wkb in enumerate(wkbs):
            if wkb is None:
                geometries.append(None)
                continue
            try:
                geometries.append(_WkbReader(bytes(wkb), parts, budget).geometry())
            except _WkbError as exc:
                raise InputFileError(where, f"feature {index + 1}: {exc}") from None
    _to_wgs84(where, parts, str(file_crs))
    if points is not None:
        geometries = [{"type": "Point", "coordinates": p} for p in points.tolist()]
    columns = [list(column.tolist()) if isinstance(column, np.ndarray) else list(column)
               for column in field_data]  # fmt: skip
    out: list[dict[str, Any]] = []
    for index, geom in enumerate(geometries):
        props = {names[k]: _plain(columns[k][index]) for k in range(len(names))}
        for canonical, synonyms in _SYNONYMS.items():
            if props.get(canonical) is None:
                for synonym in synonyms:
                    if props.get(synonym) is not None:
                        props[canonical] = props[synonym]
                        break
        out.append({"type": "Feature", "geometry": _as_lists(geom), "properties": props})
    return out


_POINT_HEADER = np.array([1, 1, 0, 0, 0], dtype=np.uint8)  # little-endian ISO 2-D Point


def _simple_points(wkbs: Any) -> np.ndarray | None:
    """(n, 2) coordinates when every geometry is a non-empty little-endian 2-D point (what
    GDAL gives for a point layer with force_2d), else None (the general parser reads it)."""
    if len(wkbs) == 0 or len(wkbs) > MAX_VERTICES:
        return None
    if any(w is None or len(w) != 21 for w in wkbs):
        return None
    raw = np.frombuffer(b"".join(bytes(w) for w in wkbs), dtype=np.uint8).reshape(-1, 21)
    if not (raw[:, :5] == _POINT_HEADER).all():
        return None
    xy = np.ascontiguousarray(raw[:, 5:]).view("<f8").astype(np.float64)
    return None if np.isnan(xy).any() else xy


def _plain(value: Any) -> Any:
    """A numpy scalar as a Python value; NaN and empty text as None (a null attribute)."""
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, str) and not value.strip():
        return None
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value


def _to_wgs84(where: object, parts: list[np.ndarray], crs: str) -> None:
    """Reproject every coordinate array in place (one pyproj call for the file)."""
    if not parts:
        return
    flat = np.concatenate(parts)
    if not np.isfinite(flat).all():
        raise InputFileError(where, "a geometry has coordinates that are not numbers")
    from pyproj import CRS, Transformer

    try:
        source = CRS.from_user_input(crs)
        if not source.equals(CRS.from_epsg(4326), ignore_axis_order=True):
            transformer = Transformer.from_crs(source, "EPSG:4326", always_xy=True)
            lon, lat = transformer.transform(flat[:, 0], flat[:, 1])
            flat = np.column_stack([lon, lat])
    except InputFileError:
        raise
    except Exception as exc:  # pyproj's CRSError / ProjError
        raise InputFileError(where, f"unusable CRS ({_first_line(exc)})") from None
    try:
        check_lon_lat(flat)
    except ValueError as exc:
        raise InputFileError(where, f"{exc} after reprojection from {crs[:60]}") from None
    start = 0
    for part in parts:
        part[:] = flat[start : start + len(part)]
        start += len(part)


def _as_lists(geom: dict[str, Any] | None) -> dict[str, Any] | None:
    """Coordinates (numpy arrays as parsed) as nested lists, as GeoJSON has them."""
    if geom is None:
        return None
    if geom["type"] == "GeometryCollection":
        return {"type": geom["type"], "geometries": [_as_lists(g) for g in geom["geometries"]]}

    def conv(c: Any) -> Any:
        return c.tolist() if isinstance(c, np.ndarray) else [conv(x) for x in c]

    coords = geom["coordinates"]
    if isinstance(coords, list) and geom["type"] == "Point":
        return geom  # from the vectorised point read, already plain
    if geom["type"] == "Point":
        return {"type": "Point", "coordinates": coords[0].tolist() if len(coords) else []}
    if geom["type"] == "MultiPoint":
        points = [p[0].tolist() if len(p) else [] for p in coords]
        return {"type": "MultiPoint", "coordinates": points}
    return {"type": geom["type"], "coordinates": conv(coords)}


def _check_doses(file: Path, features: list[dict[str, Any]]) -> None:
    given = [f["properties"].get("dose_l") is not None for f in features]
    if any(given) and not all(given):
        from planner.geojson import feature_label

        missing = [feature_label(f, k) for k, f in enumerate(features) if not given[k]]
        shown = ", ".join(missing[:_DOSE_NAMES])
        more = f" and {len(missing) - _DOSE_NAMES} more" if len(missing) > _DOSE_NAMES else ""
        raise InputFileError(
            file,
            f"{len(missing)} of {len(features)} features have no dose (empty or NaN): "
            f"{shown}{more}; give every plant a dose, or none to use --dose",
        )


class _WkbError(ValueError):
    pass


_TYPES = {1: "Point", 2: "LineString", 3: "Polygon", 4: "MultiPoint", 5: "MultiLineString",
          6: "MultiPolygon", 7: "GeometryCollection"}  # fmt: skip


class _WkbReader:
    """Well-known binary (ISO and EWKB flags, 2-D as GDAL gives it with force_2d) to a
    GeoJSON-like dict whose coordinate arrays are also appended to `parts` for reprojection.
    Every count is checked against the bytes left, and the vertices against `budget`."""

    def __init__(self, data: bytes, parts: list[np.ndarray], budget: list[int]) -> None:
        self.data = data
        self.pos = 0
        self.parts = parts
        self.budget = budget

    def _take(self, n: int) -> bytes:
        if self.pos + n > len(self.data):
            raise _WkbError("truncated geometry")
        chunk = self.data[self.pos : self.pos + n]
        self.pos += n
        return chunk

    def _header(self) -> tuple[str, str, int]:
        order = self._take(1)[0]
        if order not in (0, 1):
            raise _WkbError("malformed geometry (bad byte order)")
        endian = "<" if order == 1 else ">"
        (code,) = struct.unpack(endian + "I", self._take(4))
        dims = 2 + bool(code & 0x80000000) + bool(code & 0x40000000)
        if code & 0x20000000:
            self._take(4)  # EWKB SRID
        code &= 0x0FFFFFFF
        dims += {1: 1, 2: 1, 3: 2}.get(code // 1000, 0)
        kind = _TYPES.get(code % 1000)
        if kind is None:
            raise _WkbError(f"unsupported geometry type (WKB {code})")
        return endian, kind, dims

    def _count(self, endian: str, item_bytes: int) -> int:
        (n,) = struct.unpack(endian + "I", self._take(4))
        if n * item_bytes > len(self.data) - self.pos:
            raise _WkbError("truncated geometry (a count larger than the data)")
        return int(n)

    def _points(self, endian: str, dims: int, n: int) -> np.ndarray:
        self.budget[0] -= n
        if self.budget[0] < 0:
            raise _WkbError(f"more than {MAX_VERTICES} vertices in the file")
        raw = np.frombuffer(self._take(8 * dims * n), dtype=endian + "f8").reshape(n, dims)
        pts = np.array(raw[:, :2], dtype=np.float64)
        self.parts.append(pts)
        return pts

    def _ring_list(self, endian: str, dims: int) -> list[np.ndarray]:
        return [
            self._points(endian, dims, self._count(endian, 8 * dims))
            for _ in range(self._count(endian, 4))
        ]

    def geometry(self, depth: int = 0) -> dict[str, Any]:
        if depth > 4:
            raise _WkbError("geometry collections nested too deeply")
        endian, kind, dims = self._header()
        if kind == "Point":
            pts = self._points(endian, dims, 1)
            if np.isnan(pts).all():  # WKB's empty point
                self.parts.pop()
                return {"type": "Point", "coordinates": np.zeros((0, 2))}
            return {"type": "Point", "coordinates": pts}
        if kind == "LineString":
            n = self._count(endian, 8 * dims)
            return {"type": kind, "coordinates": self._points(endian, dims, n)}
        if kind == "Polygon":
            return {"type": kind, "coordinates": self._ring_list(endian, dims)}
        n = self._count(endian, 9)
        members = [self.geometry(depth + 1) for _ in range(n)]
        if kind == "GeometryCollection":
            return {"type": kind, "geometries": members}
        simple = kind[5:]
        if any(m["type"] != simple for m in members):
            raise _WkbError(f"a {kind} holds other geometry types")
        return {"type": kind, "coordinates": [m["coordinates"] for m in members]}
