"""Test helpers: write real Shapefiles, GeoPackages, KML and dose GeoTIFFs (no geopandas:
pyogrio's raw writer takes WKB, built here with struct)."""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np


def wkb_point(x: float, y: float) -> bytes:
    return struct.pack("<BIdd", 1, 1, x, y)


def wkb_line(xy: Sequence[Sequence[float]]) -> bytes:
    return struct.pack("<BII", 1, 2, len(xy)) + b"".join(struct.pack("<dd", *p) for p in xy)


def wkb_polygon(ring: Sequence[Sequence[float]]) -> bytes:
    pts = list(ring)
    if tuple(pts[0]) != tuple(pts[-1]):
        pts.append(pts[0])
    body = struct.pack("<I", len(pts)) + b"".join(struct.pack("<dd", *p) for p in pts)
    return struct.pack("<BII", 1, 3, 1) + body


def write_vector(
    path: Path,
    geometries: Sequence[bytes],
    fields: dict[str, Sequence[Any]],
    *,
    crs: str | None = "EPSG:4326",
    geometry_type: str = "Point",
    layer: str | None = None,
    append: bool = False,
) -> Path:
    """One layer of features (WKB geometries, attribute columns) into a real file; the driver
    follows the extension (.shp, .gpkg, .kml)."""
    import pyogrio.raw

    driver = {".shp": "ESRI Shapefile", ".gpkg": "GPKG", ".kml": "KML"}[path.suffix.lower()]
    names = list(fields)
    data = []
    for name in names:
        values = list(fields[name])
        if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            data.append(np.asarray(values, dtype=np.float64))
        else:
            data.append(np.asarray([None if v is None else str(v) for v in values], dtype=object))
    pyogrio.raw.write(
        str(path),
        np.asarray(list(geometries), dtype=object),
        data,
        names,
        driver=driver,
        geometry_type=geometry_type,
        crs=crs,
        layer=layer,
        append=append,
    )
    return path


def kml_placemarks(placemarks: Sequence[tuple[str, str, dict[str, Any]]]) -> str:
    """KML text: (name, geometry KML, extended data) per placemark, in one Document."""
    body = []
    for name, geometry, extra in placemarks:
        data = "".join(
            f'<Data name="{k}"><value>{v}</value></Data>' for k, v in extra.items()
        )
        ext = f"<ExtendedData>{data}</ExtendedData>" if extra else ""
        body.append(f"<Placemark><name>{name}</name>{ext}{geometry}</Placemark>")
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document><name>farm</name>'
        + "".join(body)
        + "</Document></kml>\n"
    )


def write_dose_tiff(
    path: Path,
    doses: np.ndarray,
    *,
    west: float,
    north: float,
    cell_m: float,
    crs: str | None = "EPSG:32632",
    nodata: float | None = -1.0,
    units: str | None = None,
) -> Path:
    """A single-band float32 GeoTIFF of doses, rows from north to south."""
    import rasterio
    from rasterio.transform import from_origin

    profile: dict[str, Any] = {
        "driver": "GTiff", "height": doses.shape[0], "width": doses.shape[1], "count": 1,
        "dtype": "float32", "transform": from_origin(west, north, cell_m, cell_m),
    }  # fmt: skip
    if crs is not None:
        profile["crs"] = crs
    if nodata is not None:
        profile["nodata"] = nodata
    with rasterio.open(path, "w", **profile) as dst:
        dst.write(doses.astype(np.float32), 1)
        if units is not None:
            dst.update_tags(1, units=units)
    return path
