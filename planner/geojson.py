"""Minimal GeoJSON reading shared by the target and obstacle readers.

RFC 7946 coordinates are WGS84 longitude, latitude; a legacy named `crs` member (GeoJSON 2008)
is honoured by reprojecting through pyproj.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InputFileError
from planner.geo import FloatArray


def load_features(path: str | Path) -> tuple[list[dict[str, Any]], str | None]:
    """Return (features, crs name or None) of a GeoJSON file; a bare geometry becomes a feature."""
    file = Path(path)
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
    except FileNotFoundError as exc:
        raise InputFileError(file, "no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(file, f"cannot read ({exc})") from exc
    except json.JSONDecodeError as exc:
        raise InputFileError(file, f"not valid JSON (line {exc.lineno}: {exc.msg})") from exc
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
    return features, crs_name


def feature_label(feature: dict[str, Any], index: int) -> str:
    props = feature.get("properties") or {}
    for key in ("name", "id", "Name", "ID", "Ref", "Point"):
        if key in props and props[key] is not None:
            return str(props[key])
    if feature.get("id") is not None:
        return str(feature["id"])
    return f"feature {index}"


def to_lon_lat(coords: FloatArray, crs_name: str | None) -> FloatArray:
    """(k, 2+) coordinates in the file's CRS -> (k, 2) longitude, latitude."""
    xy = np.asarray(coords, dtype=np.float64)[:, :2]
    if crs_name is None or "CRS84" in crs_name or crs_name.endswith(":4326"):
        return xy
    from pyproj import Transformer

    transformer = Transformer.from_crs(crs_name, "EPSG:4326", always_xy=True)
    lon, lat = transformer.transform(xy[:, 0], xy[:, 1])
    return np.stack([lon, lat], axis=-1)


def iter_parts(geometry: dict[str, Any]) -> Iterator[tuple[str, Any]]:
    """Yield (simple type, coordinates) for Point/LineString/Polygon and their Multi forms."""
    kind = geometry.get("type")
    coords = geometry.get("coordinates")
    if kind in ("Point", "LineString", "Polygon"):
        yield kind, coords
    elif kind in ("MultiPoint", "MultiLineString", "MultiPolygon"):
        for part in coords or []:
            yield kind[5:], part
    elif kind == "GeometryCollection":
        for sub in geometry.get("geometries") or []:
            yield from iter_parts(sub)
    else:
        raise ValueError(f"unsupported geometry type {kind!r}")
