"""The paper's scenarios as real files: the Section V-B hillside vineyard and the Section V-A
grid field with a wall across it.

Both are written as a GeoTIFF in a projected CRS (UTM 32N, on a real hillside of the Langhe near
44.6 N 7.9 E), obstacles as GeoJSON and targets as CSV, so the demo goes through the same
readers as real data. The terrain is a smooth seeded hillside; the vineyard is 50 m x 50 m,
rows 3 m apart, a plant every metre, canopy 1.8 m, relief up to about 26 m.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pyproj import Transformer

from planner.atomic import atomic_path
from planner.errors import OutputFileError, PlanningError
from planner.geo import FloatArray

CRS_EPSG = 32632
SITE_LAT_DEG = 44.6000
SITE_LON_DEG = 7.9000
DEM_CELL_M = 0.5
DEMO_DOSE_L = 0.25
_MARGIN_M = 15.0


@dataclass(frozen=True, slots=True, kw_only=True)
class ScenarioFiles:
    """Paths of a written scenario and its home point (WGS84)."""

    dem: Path
    targets: Path
    obstacles: Path
    home_lat_deg: float
    home_lon_deg: float
    field: Path | None = None
    n_targets: int = 0

    @property
    def home_arg(self) -> str:
        """`--home` value for the CLI."""
        return f"{self.home_lat_deg:.8f},{self.home_lon_deg:.8f}"


def _make_folder(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputFileError(out, f"cannot create the folder: {exc.strerror}") from exc


def _site_utm() -> tuple[float, float]:
    to_utm = Transformer.from_crs("EPSG:4326", f"EPSG:{CRS_EPSG}", always_xy=True)
    e, n = to_utm.transform(SITE_LON_DEG, SITE_LAT_DEG)
    return float(np.floor(e)), float(np.floor(n))


def hillside_heights(
    x_m: FloatArray, y_m: FloatArray, *, seed: int, relief_m: float, length_m: float = 50.0
) -> FloatArray:
    """Smooth hillside height (m above its foot) at local x, y (metres from the vineyard's SW
    corner): a slope rising to the north over length_m with a seeded ridge and hollows."""
    rng = np.random.default_rng(seed)
    phase = rng.uniform(0, 2 * np.pi, size=3)
    u = y_m / length_m
    v = x_m / length_m
    base = 0.75 * relief_m * (0.5 - 0.5 * np.cos(np.pi * np.clip(u, -0.3, 1.3)))
    ridge = 0.12 * relief_m * np.sin(2 * np.pi * 0.8 * v + phase[0]) * (0.6 + 0.4 * u)
    hollow = 0.10 * relief_m * np.cos(2 * np.pi * 0.5 * (u + v) + phase[1])
    tilt = 0.08 * relief_m * v * np.sin(phase[2])
    heights: FloatArray = base + ridge + hollow + tilt + 0.2 * relief_m
    return heights


def _write_dem(path: Path, west: float, north: float, heights: FloatArray) -> None:
    import rasterio
    from rasterio.transform import from_origin

    with (
        atomic_path(path) as tmp,
        rasterio.open(
            tmp,
            "w",
            driver="GTiff",
            width=heights.shape[1],
            height=heights.shape[0],
            count=1,
            dtype="float32",
            crs=f"EPSG:{CRS_EPSG}",
            transform=from_origin(west, north, DEM_CELL_M, DEM_CELL_M),
            nodata=-9999.0,
            compress="deflate",
        ) as dst,
    ):
        dst.write(heights.astype(np.float32), 1)
        dst.update_tags(1, units="metre")


def _to_lonlat(e: FloatArray, n: FloatArray) -> tuple[FloatArray, FloatArray]:
    to_wgs = Transformer.from_crs(f"EPSG:{CRS_EPSG}", "EPSG:4326", always_xy=True)
    lon, lat = to_wgs.transform(e, n)
    return np.asarray(lon), np.asarray(lat)


def _write_geojson(path: Path, features: list[dict[str, object]]) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"type": "FeatureCollection", "features": features}, indent=1))


def _line_feature(e: FloatArray, n: FloatArray, props: dict[str, object]) -> dict[str, object]:
    lon, lat = _to_lonlat(e, n)
    coords = [[round(float(a), 9), round(float(b), 9)] for a, b in zip(lon, lat, strict=True)]
    return {
        "type": "Feature",
        "properties": props,
        "geometry": {"type": "LineString", "coordinates": coords},
    }


def _polygon_feature(e: FloatArray, n: FloatArray, props: dict[str, object]) -> dict[str, object]:
    feature = _line_feature(np.append(e, e[0]), np.append(n, n[0]), props)
    geometry = feature["geometry"]
    assert isinstance(geometry, dict)
    geometry["type"] = "Polygon"
    geometry["coordinates"] = [geometry["coordinates"]]
    return feature


def write_vineyard(
    out_dir: str | Path,
    *,
    n_targets: int = 30,
    seed: int = 0,
    relief_m: float = 26.0,
    size_m: float = 50.0,
    row_spacing_m: float = 3.0,
    plant_spacing_m: float = 1.0,
    canopy_m: float = 1.8,
    dose_l: float = DEMO_DOSE_L,
    hill_length_m: float = 50.0,
    tall_trees: int = 0,
) -> ScenarioFiles:
    """Write the Section V-B vineyard: dem.tif, rows.geojson (rows, two trees and a shed) and
    targets.csv (n_targets plants picked at random with seed). Returns the paths and home.
    hill_length_m: the horizontal length of the slope (the paper's 50 m; a farm-sized field
    uses its own size so the relief spans it). tall_trees: that many 14 m poplars between the
    rows, each at least 3 m from every picked plant (the planner must fly around them)."""
    rows = math.floor(size_m / row_spacing_m + 1e-9) + 1
    per_row = math.floor(size_m / plant_spacing_m + 1e-9) + 1
    if not 1 <= n_targets <= rows * per_row:
        raise PlanningError(f"number of targets must be 1..{rows * per_row}, got {n_targets}")
    out = Path(out_dir)
    _make_folder(out)
    west0, south0 = _site_utm()
    size_px = int(round((size_m + 2 * _MARGIN_M) / DEM_CELL_M)) + 1
    local = -_MARGIN_M + DEM_CELL_M * np.arange(size_px)
    gx, gy = np.meshgrid(local, local[::-1])  # GeoTIFF rows run north to south
    heights = 180.0 + hillside_heights(gx, gy, seed=seed, relief_m=relief_m, length_m=hill_length_m)
    west = west0 - _MARGIN_M - DEM_CELL_M / 2
    north = south0 - _MARGIN_M + DEM_CELL_M * (size_px - 1) + DEM_CELL_M / 2
    _write_dem(out / "dem.tif", west, north, heights)

    rows_y = np.arange(0.0, size_m + 1e-9, row_spacing_m)
    plants_x = np.arange(0.0, size_m + 1e-9, plant_spacing_m)
    features = [
        _line_feature(
            west0 + np.array([plants_x[0], plants_x[-1]]),
            south0 + np.array([y, y]),
            {"kind": "row", "name": f"row {r + 1:02d}", "height_m": canopy_m, "width_m": 0.8},
        )
        for r, y in enumerate(rows_y)
    ]
    rng = np.random.default_rng(seed)
    for k, (tx, ty) in enumerate([(-6.0, 20.0), (size_m + 5.0, 35.0)]):
        lon, lat = _to_lonlat(np.array([west0 + tx]), np.array([south0 + ty]))
        features.append(
            {
                "type": "Feature",
                "properties": {
                    "kind": "tree",
                    "name": f"walnut {k + 1}",
                    "height_m": 9.0,
                    "radius_m": 2.5,
                },
                "geometry": {"type": "Point", "coordinates": [float(lon[0]), float(lat[0])]},
            }
        )
    shed_e = west0 + np.array([20.0, 27.0, 27.0, 20.0])
    shed_n = south0 + np.array([-12.0, -12.0, -7.0, -7.0])
    features.append(
        _polygon_feature(shed_e, shed_n, {"kind": "building", "name": "tool shed", "height_m": 4.0})
    )
    plants = [(r, p, x, y) for r, y in enumerate(rows_y) for p, x in enumerate(plants_x)]
    picked = sorted(rng.choice(len(plants), size=n_targets, replace=False))
    if tall_trees:
        chosen = np.array([plants[i][2:] for i in picked], dtype=float)
        features += _poplars(west0, south0, size_m, row_spacing_m, chosen, tall_trees, seed)
    _write_geojson(out / "rows.geojson", features)
    east = np.array([west0 + plants[i][2] for i in picked])
    nrth = np.array([south0 + plants[i][3] for i in picked])
    lon, lat = _to_lonlat(east, nrth)
    with atomic_path(out / "targets.csv") as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["id", "lat", "lon", "dose_l"])
        for k, i in enumerate(picked):
            r, p = plants[i][0], plants[i][1]
            writer.writerow(
                [f"R{r + 1:02d}P{p + 1:02d}", f"{lat[k]:.9f}", f"{lon[k]:.9f}", f"{dose_l:.3f}"]
            )
    home_lon, home_lat = _to_lonlat(np.array([west0 + 10.0]), np.array([south0 - 6.0]))
    return ScenarioFiles(
        dem=out / "dem.tif",
        targets=out / "targets.csv",
        obstacles=out / "rows.geojson",
        home_lat_deg=float(home_lat[0]),
        home_lon_deg=float(home_lon[0]),
        n_targets=n_targets,
    )


def _poplars(
    west0: float,
    south0: float,
    size_m: float,
    row_spacing_m: float,
    plants_xy: FloatArray,
    count: int,
    seed: int,
) -> list[dict[str, object]]:
    """count tall trees midway between rows, each at least 3 m from every plant in plants_xy."""
    rng = np.random.default_rng(seed + 1000)
    trees: list[dict[str, object]] = []
    for _ in range(100 * count):
        if len(trees) == count:
            break
        x, y = rng.uniform(0.0, size_m, 2)
        y = (math.floor(y / row_spacing_m) + 0.5) * row_spacing_m
        if y > size_m or np.hypot(*(plants_xy - [x, y]).T).min() < 3.0:
            continue
        lon, lat = _to_lonlat(np.array([west0 + x]), np.array([south0 + y]))
        props = {"kind": "tree", "name": f"poplar {len(trees) + 1}", "height_m": 14.0}
        trees.append(
            {
                "type": "Feature",
                "properties": props | {"radius_m": 0.8},
                "geometry": {"type": "Point", "coordinates": [float(lon[0]), float(lat[0])]},
            }
        )
    if len(trees) < count:
        raise PlanningError(f"room for only {len(trees)} of {count} tall trees between the rows")
    return trees


def write_grid_field(
    out_dir: str | Path, *, width_m: float = 60.0, depth_m: float = 40.0, wall_height_m: float = 6.0
) -> ScenarioFiles:
    """Write the Section V-A grid field: a gentle slope (dem.tif), the field boundary
    (field.geojson) and a wall across the middle (wall.geojson); targets.csv holds the corners."""
    out = Path(out_dir)
    _make_folder(out)
    west0, south0 = _site_utm()
    west0 += 200.0
    nx = int(round((width_m + 2 * _MARGIN_M) / DEM_CELL_M)) + 1
    ny = int(round((depth_m + 2 * _MARGIN_M) / DEM_CELL_M)) + 1
    lx = -_MARGIN_M + DEM_CELL_M * np.arange(nx)
    ly = -_MARGIN_M + DEM_CELL_M * np.arange(ny)
    gx, gy = np.meshgrid(lx, ly[::-1])
    heights = 200.0 + 0.05 * gy + 0.5 * np.sin(gx / 9.0)
    west = west0 - _MARGIN_M - DEM_CELL_M / 2
    north = south0 - _MARGIN_M + DEM_CELL_M * (ny - 1) + DEM_CELL_M / 2
    _write_dem(out / "dem.tif", west, north, heights)
    corners_e = west0 + np.array([0.0, width_m, width_m, 0.0])
    corners_n = south0 + np.array([0.0, 0.0, depth_m, depth_m])
    _write_geojson(
        out / "field.geojson", [_polygon_feature(corners_e, corners_n, {"name": "grid field"})]
    )
    wall = _line_feature(
        west0 + np.array([width_m / 2, width_m / 2]),
        south0 + np.array([5.0, depth_m - 5.0]),
        {"kind": "wall", "name": "wall", "height_m": wall_height_m, "width_m": 0.5},
    )
    _write_geojson(out / "wall.geojson", [wall])
    lon, lat = _to_lonlat(corners_e, corners_n)
    with atomic_path(out / "targets.csv") as tmp, tmp.open("w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["id", "lat", "lon"])
        for k in range(4):
            writer.writerow([f"C{k + 1}", f"{lat[k]:.9f}", f"{lon[k]:.9f}"])
    home_lon, home_lat = _to_lonlat(np.array([west0 - 5.0]), np.array([south0 - 5.0]))
    return ScenarioFiles(
        dem=out / "dem.tif",
        targets=out / "targets.csv",
        obstacles=out / "wall.geojson",
        field=out / "field.geojson",
        home_lat_deg=float(home_lat[0]),
        home_lon_deg=float(home_lon[0]),
        n_targets=4,
    )
