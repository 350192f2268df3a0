"""Minimal GeoJSON reading shared by the target and obstacle readers.

RFC 7946 coordinates are WGS84 longitude, latitude; a legacy named `crs` member (GeoJSON 2008)
is honoured by reprojecting through pyproj.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InputFileError
from planner.geo import FloatArray
from planner.json_text import JsonTextError, parse_json


def load_features(path: str | Path) -> tuple[list[dict[str, Any]], str | None]:
    """Return (features, crs name or None) of a GeoJSON file; a bare geometry becomes a feature."""
    file = Path(path)
    try:
        doc = parse_json(file.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputFileError(file, "no such file") from exc
    except IsADirectoryError as exc:
        raise InputFileError(file, "is a folder, not a GeoJSON file") from exc
    except UnicodeDecodeError as exc:
        raise InputFileError(file, f"not a text file (byte {exc.start} is not UTF-8)") from exc
    except OSError as exc:
        raise InputFileError(file, f"cannot read the file: {exc.strerror}") from exc
    except JsonTextError as exc:
        raise InputFileError(file, str(exc)) from None
    if not isinstance(doc, dict) or "type" not in doc:
        raise InputFileError(file, "not a GeoJSON object (no 'type')")
    crs_name: str | None = None
    crs = doc.get("crs")
    if isinstance(crs, dict):
        props = crs.get("properties") or {}
        crs_name = props.get("name") if isinstance(props, dict) else None
    kind = doc["type"]
    if kind == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list):
            raise InputFileError(file, "FeatureCollection has no 'features' list")
    elif kind == "Feature":
        features = [doc]
    else:
        features = [{"type": "Feature", "geometry": doc, "properties": {}}]
    for index, feature in enumerate(features):
        if not isinstance(feature, dict):
            raise InputFileError(file, f"feature {index} is not an object")
        props = feature.get("properties")
        if props is None:
            feature["properties"] = {}
        elif not isinstance(props, dict):
            raise InputFileError(file, f"feature {index}: 'properties' is not an object")
        geometry = feature.get("geometry")
        if geometry is not None and not isinstance(geometry, dict):
            raise InputFileError(file, f"feature {index}: 'geometry' is not an object")
    if crs_name is not None and not isinstance(crs_name, str):
        raise InputFileError(file, "the 'crs' name is not a string")
    return features, crs_name


def feature_label(feature: dict[str, Any], index: int) -> str:
    props = feature.get("properties") or {}
    for key in ("name", "id", "Name", "ID", "Ref", "Point"):
        if key in props and props[key] is not None:
            return str(props[key])
    if feature.get("id") is not None:
        return str(feature["id"])
    return f"feature {index}"


def to_lon_lat(coords: FloatArray, crs_name: str | None, *, check: bool = True) -> FloatArray:
    """(k, 2+) coordinates in the file's CRS -> (k, 2) longitude, latitude.

    Raises ValueError (for the reader to name its file) for an unknown CRS, and for points
    that are not finite or fall outside longitude -180..180 / latitude -90..90 (unless
    `check` is False: the caller then names the bad points itself).
    """
    xy = np.asarray(coords, dtype=np.float64)[:, :2]
    if crs_name is not None and not ("CRS84" in crs_name or crs_name.endswith(":4326")):
        from pyproj import Transformer

        try:
            transformer = Transformer.from_crs(crs_name, "EPSG:4326", always_xy=True)
        except Exception as exc:  # pyproj's CRSError / ProjError
            raise ValueError(f"unknown CRS {crs_name!r}") from exc
        lon, lat = transformer.transform(xy[:, 0], xy[:, 1])
        xy = np.stack([lon, lat], axis=-1)
    if check:
        check_lon_lat(xy)
    return xy


def check_lon_lat(lonlat: FloatArray) -> None:
    """ValueError naming the first point that is not a finite longitude, latitude."""
    bad = ~(np.isfinite(lonlat).all(axis=1) & (np.abs(lonlat[:, 0]) <= 180.0)
            & (np.abs(lonlat[:, 1]) <= 90.0))  # fmt: skip
    if bad.any():
        lon, lat = lonlat[int(np.argmax(bad))]
        raise ValueError(
            f"point ({lon:g}, {lat:g}) is not a longitude, latitude (-180..180, -90..90)"
        )


def iter_parts(geometry: dict[str, Any]) -> Iterator[tuple[str, Any]]:
    """Yield (simple type, coordinates) for Point/LineString/Polygon and their Multi forms;
    ValueError for anything else (unknown type, Multi coordinates that are not a list)."""
    kind = geometry.get("type")
    coords = geometry.get("coordinates")
    if kind in ("Point", "LineString", "Polygon"):
        yield kind, coords
    elif kind in ("MultiPoint", "MultiLineString", "MultiPolygon"):
        if not isinstance(coords, list):
            raise ValueError(f"{kind} coordinates are not a list")
        for part in coords:
            yield kind[5:], part
    elif kind == "GeometryCollection":
        members = geometry.get("geometries") or []
        if not isinstance(members, list) or not all(isinstance(g, dict) for g in members):
            raise ValueError("GeometryCollection 'geometries' is not a list of geometries")
        for sub in members:
            yield from iter_parts(sub)
    else:
        raise ValueError(f"unsupported geometry type {str(kind)[:40]!r}")
