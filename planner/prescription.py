"""Prescription maps: a single-band GeoTIFF of doses from the agronomist -> targets.

Unit convention: a cell's value is the litres to spray on that cell's target (on the cell when
there is no plant map, on each plant of the cell when there is), unless the band's `units` tag
(rasterio's band unit, or a `units` band tag) says otherwise:

    (none), L, l, litre(s), liter(s), L/plant, L/cell   litres per target, as is
    mL, ml, mL/plant, mL/cell                            millilitres per target
    L/ha, l/ha                                           litres per hectare of the cell
    L/m2, l/m2, L/m^2, L/m²                              litres per square metre of the cell

With a per-area unit the cell receives value x cell area; a cell's plants share it equally.
The threshold is in the map's own unit: only cells whose value is strictly above it are
treated. Cells that are nodata (the band's nodata value, its mask, or NaN) are never treated.

Without plants every treated cell becomes a target at its centre with id `C<row>_<col>` (the
file's row and column). With plants (any targets file) each plant takes the dose of the cell
it stands in; plants in untreated cells are dropped, plants off the map dropped with a
warning that names them.

Bounded like the DEM reader: at most terrain.MAX_READ_CELLS cells are read (in strips of
rows, so memory is a strip plus the treated cells), and at most MAX_TARGETS targets made.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from planner.errors import InputFileError, TargetError
from planner.targets import TargetSet
from planner.terrain import MAX_READ_CELLS
from planner.vector_io import MAX_FEATURES

log = logging.getLogger(__name__)

__all__ = ["MAX_TARGETS", "dose_unit_factor", "targets_from_prescription"]

#: as many targets as a vector file may hold
MAX_TARGETS = MAX_FEATURES
_STRIP_CELLS = 4_000_000
_PER_TARGET = {"": 1.0, "l": 1.0, "litre": 1.0, "litres": 1.0, "liter": 1.0, "liters": 1.0,
               "ml": 1e-3, "millilitre": 1e-3, "milliliter": 1e-3}  # fmt: skip
_PER_AREA_M2 = {"l/ha": 1e-4, "l/m2": 1.0, "l/m^2": 1.0, "l/m²": 1.0, "l/sqm": 1.0}
_SHOWN = 5


def dose_unit_factor(unit: str, cell_area_m2: float) -> tuple[float, bool] | None:
    """(litres per unit of the map's value for one cell, per-area?) or None if not a dose."""
    key = unit.strip().lower().replace(" ", "")
    for suffix in ("/plant", "/cell", "/target", "/tree", "/vine"):
        if key.endswith(suffix):
            base = key.removesuffix(suffix)
            return (_PER_TARGET[base], False) if base in _PER_TARGET else None
    if key in _PER_TARGET:
        return _PER_TARGET[key], False
    if key in _PER_AREA_M2:
        return _PER_AREA_M2[key] * cell_area_m2, True
    return None


def _band_unit(src: Any) -> str:
    unit = (src.units[0] or "") if src.units else ""
    return unit or str(src.tags(1).get("units", src.tags(1).get("UNITS", "")))


def _cell_area_m2(src: Any) -> float:
    t = src.transform
    det = abs(t.a * t.e - t.b * t.d)
    if src.crs.is_geographic:
        lat = math.radians(src.xy(src.height / 2, src.width / 2)[1])
        return float(det * 111_320.0 * 110_574.0 * math.cos(lat))
    factor = src.crs.linear_units_factor[1] if src.crs.linear_units_factor else 1.0
    return float(det * factor * factor)


def _names(ids: list[str], total: int) -> str:
    shown = ", ".join(ids[:_SHOWN])
    return shown + (f" and {total - _SHOWN} more" if total > _SHOWN else "")


def targets_from_prescription(
    path: str | Path, *, threshold: float = 0.0, plants: TargetSet | None = None
) -> TargetSet:
    """Targets (with their dose in litres) of a prescription GeoTIFF: the cells above
    `threshold` (in the map's unit), or the plants standing in them (see the module doc)."""
    import rasterio
    from rasterio.errors import RasterioError

    file = Path(path)
    if not (math.isfinite(threshold) and threshold >= 0):
        raise TargetError(f"prescription threshold must be >= 0, got {threshold}")
    if not file.exists():
        raise InputFileError(file, "no such file")
    if file.is_dir():
        raise InputFileError(file, "is a folder, not a prescription GeoTIFF")
    try:
        with rasterio.open(file) as src:
            return _targets(file, src, threshold, plants)
    except RasterioError as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0][:200]
        raise InputFileError(file, f"not a readable raster ({first})") from None


def _targets(file: Path, src: Any, threshold: float, plants: TargetSet | None) -> TargetSet:
    if src.count != 1:
        raise InputFileError(file, f"has {src.count} bands: a prescription map has one (doses)")
    if src.crs is None:
        raise InputFileError(file, "raster has no CRS, so it cannot be placed on the map")
    if not np.issubdtype(np.dtype(src.dtypes[0]), np.number) or src.dtypes[0] == "complex64":
        raise InputFileError(file, f"band type {src.dtypes[0]} is not a dose")
    area = _cell_area_m2(src)
    unit = _band_unit(src)
    conv = dose_unit_factor(unit, area)
    if conv is None:
        raise InputFileError(
            file, f"band unit {unit[:30]!r} is not a dose (L, mL, L/plant, L/ha or L/m2)"
        )
    factor, per_area = conv
    if plants is None:
        return _cell_targets(file, src, threshold, factor)
    return _plant_targets(file, src, threshold, factor, plants, share=per_area)


def _check_size(file: Path, width: int, height: int) -> None:
    cells = width * height
    if cells > MAX_READ_CELLS:
        raise InputFileError(
            file,
            f"the prescription map is {width} x {height} cells ({cells / 1e6:.0f} M, more than "
            f"{MAX_READ_CELLS / 1e6:.0f} M): crop it to the field or use coarser cells",
        )


def _treated(
    file: Path, values: np.ma.MaskedArray, row0: int, threshold: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, values) of the cells above the threshold; infinite doses refused."""
    data = np.ma.filled(values.astype(np.float64), np.nan)
    bad = np.isinf(data)
    if bad.any():
        r, c = (int(v[0]) for v in np.nonzero(bad))
        raise InputFileError(file, f"cell row {row0 + r} column {c} holds an infinite dose")
    rows, cols = np.nonzero(data > threshold)  # NaN (nodata) is never above
    return rows + row0, cols, data[rows, cols]


def _cell_targets(file: Path, src: Any, threshold: float, factor: float) -> TargetSet:
    from pyproj import Transformer
    from rasterio.windows import Window

    _check_size(file, src.width, src.height)
    strip = max(1, _STRIP_CELLS // max(src.width, 1))
    rows_l: list[np.ndarray] = []
    cols_l: list[np.ndarray] = []
    vals_l: list[np.ndarray] = []
    count = 0
    for row0 in range(0, src.height, strip):
        h = min(strip, src.height - row0)
        band = src.read(1, window=Window(0, row0, src.width, h), masked=True)
        rows, cols, vals = _treated(file, band, row0, threshold)
        count += len(rows)
        if count > MAX_TARGETS:
            raise InputFileError(
                file,
                f"more than {MAX_TARGETS} cells are above the threshold {threshold:g}: raise "
                "--threshold, give --plants, or use coarser cells",
            )
        rows_l.append(rows)
        cols_l.append(cols)
        vals_l.append(vals)
    rows = np.concatenate(rows_l) if rows_l else np.zeros(0, dtype=np.int64)
    cols = np.concatenate(cols_l) if cols_l else np.zeros(0, dtype=np.int64)
    vals = np.concatenate(vals_l) if vals_l else np.zeros(0)
    if len(rows) == 0:
        raise InputFileError(file, f"no cell is above the threshold {threshold:g}")
    t = src.transform
    c = cols + 0.5
    r = rows + 0.5
    x = t.a * c + t.b * r + t.c
    y = t.d * c + t.e * r + t.f
    lon, lat = Transformer.from_crs(src.crs, "EPSG:4326", always_xy=True).transform(x, y)
    ids = tuple(f"C{int(a)}_{int(b)}" for a, b in zip(rows, cols, strict=True))
    log.info("%s: %d cells above %g", file, len(ids), threshold)
    return TargetSet(
        ids=ids,
        lat_deg=np.asarray(lat, dtype=np.float64),
        lon_deg=np.asarray(lon, dtype=np.float64),
        dose_l=np.round(vals * factor, 6),  # float32 cells: to the microlitre
        source=str(file),
    )


def _plant_targets(
    file: Path, src: Any, threshold: float, factor: float, plants: TargetSet, *, share: bool
) -> TargetSet:
    from pyproj import Transformer
    from rasterio.windows import Window

    x, y = Transformer.from_crs("EPSG:4326", src.crs, always_xy=True).transform(
        plants.lon_deg, plants.lat_deg
    )
    inv = ~src.transform
    colf = inv.a * np.asarray(x) + inv.b * np.asarray(y) + inv.c
    rowf = inv.d * np.asarray(x) + inv.e * np.asarray(y) + inv.f
    ok = np.isfinite(colf) & np.isfinite(rowf)
    col = np.where(ok, np.floor(np.where(ok, colf, 0)), -1).astype(np.int64)
    row = np.where(ok, np.floor(np.where(ok, rowf, 0)), -1).astype(np.int64)
    on_map = (col >= 0) & (col < src.width) & (row >= 0) & (row < src.height)
    off = [plants.ids[i] for i in np.nonzero(~on_map)[0]]
    if off:
        log.warning(
            "%s: %d plants of %s are off the prescription map and are not treated: %s",
            file, len(off), plants.source, _names(off, len(off)),
        )  # fmt: skip
    if not on_map.any():
        raise InputFileError(file, f"no plant of {plants.source} is on the prescription map")
    r0, r1 = int(row[on_map].min()), int(row[on_map].max()) + 1
    c0, c1 = int(col[on_map].min()), int(col[on_map].max()) + 1
    _check_size(file, c1 - c0, r1 - r0)
    band = src.read(1, window=Window(c0, r0, c1 - c0, r1 - r0), masked=True)
    data = np.ma.filled(band.astype(np.float64), np.nan)
    value = np.full(len(plants.ids), np.nan)
    value[on_map] = data[row[on_map] - r0, col[on_map] - c0]
    if np.isinf(value).any():
        k = int(np.nonzero(np.isinf(value))[0][0])
        raise InputFileError(file, f"plant {plants.ids[k]} stands in a cell of infinite dose")
    treated = value > threshold
    if not treated.any():
        raise InputFileError(
            file, f"no plant of {plants.source} is in a cell above the threshold {threshold:g}"
        )
    # plants sharing a cell share its litres when the unit is per area; per target otherwise
    dose = np.round(value * factor, 6)  # float32 cells: to the microlitre
    if share:
        cell = row * src.width + col
        _, inverse, counts = np.unique(cell[treated], return_inverse=True, return_counts=True)
        dose[treated] = dose[treated] / counts[inverse]
    keep = np.nonzero(treated)[0]
    log.info("%s: %d of %d plants in cells above %g", file, len(keep), len(plants.ids), threshold)
    return TargetSet(
        ids=tuple(plants.ids[i] for i in keep),
        lat_deg=plants.lat_deg[keep].copy(),
        lon_deg=plants.lon_deg[keep].copy(),
        dose_l=dose[keep],
        source=f"{plants.source} with {file}",
    )
