"""Targets: the plants an agronomist marked for treatment.

Read in two steps, because the local frame is anchored at home and home may default to the
targets themselves: `read_targets(path)` gives geodetic positions (TargetSet), then
`locate_targets(target_set, terrain)` places them in the terrain's ENU frame on the ground.

CSV: latitude/longitude columns (`lat`, `latitude`, ...), or x/y (`x`, `y`, `easting`,
`northing`) with a CRS (the `crs` argument or a `# crs: EPSG:32632` first line); optional id
(`id`, `vine id`, `name`, ...) and dose in litres (`dose_l`, `dose`, `litres`). GeoJSON: Point
and MultiPoint features with optional `id`/`name` and `dose_l` properties; the same from
Shapefile, GeoPackage and KML/KMZ point layers (planner.vector_io).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner.errors import InputFileError, TargetError
from planner.geo import FloatArray, geodetic_to_enu
from planner.geojson import feature_label, iter_parts, to_lon_lat
from planner.terrain import Terrain
from planner.vector_io import is_vector_path, load_features_any

_LAT = ("lat", "latitude", "lat_deg", "y_lat")
_LON = ("lon", "lng", "long", "longitude", "lon_deg")
_X = ("x", "easting", "east", "x_m")
_Y = ("y", "northing", "north", "y_m")
_ID = ("id", "vine id", "vine_id", "plant_id", "plant", "name", "label")
_DOSE = ("dose_l", "dose", "litres", "liters", "volume_l")
_DUPLICATE_TOLERANCE_M = 0.01
_MAX_LISTED = 5


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetSet:
    """Targets as read: ids (n,), lat_deg/lon_deg (n,) WGS84, dose_l (n,) (NaN: default)."""

    ids: tuple[str, ...]
    lat_deg: FloatArray
    lon_deg: FloatArray
    dose_l: FloatArray
    source: str = ""

    def __post_init__(self) -> None:
        n = len(self.ids)
        for name in ("lat_deg", "lon_deg", "dose_l"):
            if np.shape(getattr(self, name)) != (n,):
                raise TargetError(f"{self.source}: {name} must have one value per target")
        if n == 0:
            raise TargetError(f"{self.source}: no targets")
        bad = [self.ids[i] for i in np.nonzero(~np.isfinite(self.lat_deg + self.lon_deg))[0]]
        if bad:
            raise TargetError(f"{self.source}: targets with no valid coordinates: {_names(bad)}")
        outside = (np.abs(self.lat_deg) > 90.0) | (np.abs(self.lon_deg) > 180.0)
        bad = [self.ids[i] for i in np.nonzero(outside)[0]]
        if bad:
            raise TargetError(
                f"{self.source}: latitude/longitude outside -90..90 / -180..180 at {_names(bad)}"
            )
        bad = [self.ids[i] for i in np.nonzero(np.isinf(self.dose_l))[0]]
        if bad:
            raise TargetError(f"{self.source}: infinite dose at {_names(bad)}")
        bad = [self.ids[i] for i in np.nonzero(self.dose_l < 0)[0]]
        if bad:
            raise TargetError(f"{self.source}: negative dose at {_names(bad)}")
        seen: dict[str, int] = {}
        dups = [i for i in self.ids if i in seen or seen.setdefault(i, 0)]
        if dups:
            raise TargetError(f"{self.source}: duplicated target ids: {_names(dups)}")

    def centre(self) -> tuple[float, float]:
        """(lat, lon) of the centre of the targets' bounding box."""
        return (
            float((self.lat_deg.min() + self.lat_deg.max()) / 2),
            float((self.lon_deg.min() + self.lon_deg.max()) / 2),
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class Targets:
    """Targets on the ground in the ENU frame: points_enu (n, 3), dose_l (n,)."""

    ids: tuple[str, ...]
    points_enu: FloatArray
    dose_l: FloatArray
    lat_deg: FloatArray
    lon_deg: FloatArray

    def __post_init__(self) -> None:
        n = len(self.ids)
        if self.points_enu.shape != (n, 3) or self.dose_l.shape != (n,):
            raise TargetError("targets: points_enu must be (n, 3) and dose_l (n,)")
        if not np.isfinite(self.points_enu).all():
            raise TargetError("targets: positions must be finite")

    def __len__(self) -> int:
        return len(self.ids)


def _names(ids: list[str]) -> str:
    shown = ", ".join(ids[:_MAX_LISTED])
    return shown + (f" and {len(ids) - _MAX_LISTED} more" if len(ids) > _MAX_LISTED else "")


def _pick(header: list[str], names: tuple[str, ...]) -> int | None:
    lowered = [h.strip().lower() for h in header]
    for name in names:
        if name in lowered:
            return lowered.index(name)
    return None


def _dose(raw: object, file: Path, where: str) -> float:
    """A dose in litres from a CSV cell or a GeoJSON property: a finite number."""
    try:
        if isinstance(raw, bool):
            raise TypeError
        value = float(raw)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise InputFileError(file, f"{where}: dose {str(raw)[:40]!r} is not a number") from None
    if not math.isfinite(value):
        raise InputFileError(file, f"{where}: dose {str(raw)[:40]!r} is not a finite number")
    return value


def _read_csv(file: Path, crs: str | None) -> TargetSet:
    try:
        text = file.read_text(encoding="utf-8-sig")
    except FileNotFoundError as exc:
        raise InputFileError(file, "no such file") from exc
    except (OSError, UnicodeDecodeError) as exc:
        raise InputFileError(file, f"cannot read ({exc})") from exc
    lines = text.splitlines()
    while lines and lines[0].lstrip().startswith("#"):
        comment = lines.pop(0).lstrip("# ").strip()
        if comment.lower().startswith("crs:") and crs is None:
            crs = comment[4:].strip()
    rows = list(csv.reader(io.StringIO("\n".join(lines))))
    rows = [r for r in rows if any(c.strip() for c in r)]
    if not rows:
        raise InputFileError(file, "empty CSV")
    header, body = rows[0], rows[1:]
    lat_c, lon_c = _pick(header, _LAT), _pick(header, _LON)
    x_c, y_c = _pick(header, _X), _pick(header, _Y)
    id_c, dose_c = _pick(header, _ID), _pick(header, _DOSE)
    geodetic = lat_c is not None and lon_c is not None
    if not geodetic and (x_c is None or y_c is None):
        raise InputFileError(
            file, "needs latitude/longitude columns (lat, lon) or x/y columns with a CRS"
        )
    if not geodetic and crs is None:
        raise InputFileError(file, "x/y columns need a CRS (a '# crs: EPSG:....' first line)")
    if not body:
        raise InputFileError(file, "no target rows")
    c1, c2 = (lat_c, lon_c) if geodetic else (y_c, x_c)
    assert c1 is not None and c2 is not None
    a = np.full(len(body), np.nan)
    b = np.full(len(body), np.nan)
    dose = np.full(len(body), np.nan)
    ids: list[str] = []
    for k, row in enumerate(body):
        line = k + 2
        cells = len(row)
        while cells > len(header) and not row[cells - 1].strip():
            cells -= 1  # trailing empty cells, as spreadsheets write them
        if cells != len(header):
            raise InputFileError(
                file, f"data row {k + 1} has {cells} cells but the header has {len(header)}"
            )
        ids.append(row[id_c].strip() if id_c is not None and id_c < len(row) else str(k + 1))
        try:
            a[k] = float(row[c1])
            b[k] = float(row[c2])
        except (ValueError, IndexError):
            pass  # NaN: reported by TargetSet with the id
        if dose_c is not None and dose_c < len(row) and row[dose_c].strip():
            dose[k] = _dose(row[dose_c], file, f"line {line}")
    if geodetic:
        lat, lon = a, b
    else:
        from pyproj import Transformer

        try:
            transformer = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        except Exception as exc:  # pyproj raises CRSError and ProjError
            raise InputFileError(file, f"unknown CRS {crs!r}") from exc
        lon, lat = (np.asarray(v) for v in transformer.transform(b, a))
    return TargetSet(ids=tuple(ids), lat_deg=lat, lon_deg=lon, dose_l=dose, source=str(file))


def _read_geojson(file: Path, crs: str | None = None) -> TargetSet:
    features, crs_name = load_features_any(file, geometry="point", crs=crs, doses=True)
    ids: list[str] = []
    coords: list[list[float]] = []
    dose: list[float] = []
    for index, feature in enumerate(features):
        label = feature_label(feature, index)
        geometry = feature.get("geometry")
        if not isinstance(geometry, dict) or not geometry.get("coordinates"):
            raise TargetError(f"{file}: {label} has no geometry")
        props = feature.get("properties") or {}
        value = props.get("dose_l", props.get("dose"))
        try:
            parts = list(iter_parts(geometry))
        except ValueError as exc:
            raise TargetError(f"{file}: {label}: {exc}") from exc
        for part_index, (simple, point) in enumerate(parts):
            if simple != "Point":
                raise TargetError(f"{file}: {label} is a {simple}, targets must be points")
            ids.append(label if len(parts) == 1 else f"{label}#{part_index}")
            try:
                coords.append([float(point[0]), float(point[1])])
            except (TypeError, ValueError, IndexError, KeyError, OverflowError):
                coords.append([math.nan, math.nan])
            dose.append(_dose(value, file, label) if value is not None else math.nan)
    if not coords:
        raise InputFileError(file, "no point features")
    try:  # points outside the globe are named by id in TargetSet
        lonlat = to_lon_lat(np.asarray(coords), crs_name, check=False)
    except ValueError as exc:
        raise InputFileError(file, str(exc)) from None
    return TargetSet(
        ids=tuple(ids),
        lat_deg=lonlat[:, 1].copy(),
        lon_deg=lonlat[:, 0].copy(),
        dose_l=np.asarray(dose),
        source=str(file),
    )


def read_targets(path: str | Path, *, crs: str | None = None) -> TargetSet:
    """Read targets from a CSV or GeoJSON file (by extension; .json/.geojson are GeoJSON), or
    a Shapefile, GeoPackage or KML/KMZ of points (planner.vector_io; `crs` for one without)."""
    file = Path(path)
    if is_vector_path(file):
        return _read_geojson(file, crs)
    if not file.exists():
        raise InputFileError(file, "no such file")
    if file.suffix.lower() in (".json", ".geojson"):
        return _read_geojson(file)
    return _read_csv(file, crs)


def locate_targets(
    target_set: TargetSet, terrain: Terrain, *, default_dose_l: float = 0.1
) -> Targets:
    """Place targets on the ground in the terrain's ENU frame; refuse those outside the DEM
    or duplicated in position."""
    if not (math.isfinite(default_dose_l) and default_dose_l >= 0):
        raise TargetError(f"default dose must be >= 0 litres, got {default_dose_l}")
    origin = terrain.origin
    enu = geodetic_to_enu(origin, target_set.lat_deg, target_set.lon_deg, origin.alt_m)
    ground = terrain.height_at(enu[:, :2])
    outside = [target_set.ids[i] for i in np.nonzero(~np.isfinite(ground))[0]]
    if outside:
        raise TargetError(
            f"{target_set.source}: targets outside the DEM {terrain.source} "
            f"(or in a nodata hole): {_names(outside)}"
        )
    points = np.column_stack([enu[:, :2], ground])
    order = np.lexsort((points[:, 1], points[:, 0]))
    dups: list[str] = []
    xy = points[order, :2]
    close = np.nonzero(np.all(np.abs(np.diff(xy, axis=0)) < _DUPLICATE_TOLERANCE_M, axis=1))[0]
    for k in close:
        dups.append(f"{target_set.ids[order[k]]}={target_set.ids[order[k + 1]]}")
    if dups:
        raise TargetError(f"{target_set.source}: targets at the same position: {_names(dups)}")
    dose = np.where(np.isfinite(target_set.dose_l), target_set.dose_l, default_dose_l)
    return Targets(
        ids=target_set.ids,
        points_enu=points,
        dose_l=dose,
        lat_deg=target_set.lat_deg,
        lon_deg=target_set.lon_deg,
    )
