"""Terrain: a DEM resampled onto a regular grid in the local ENU frame at the home point.

Planning happens in one metric frame (ENU at home), so the DEM is not kept in its own CRS: every
grid node of the ENU grid is mapped to geodetic coordinates (exactly, through planner.geo), then
into the DEM's CRS, and the DEM is sampled there bilinearly. This handles projected CRSs,
geographic CRSs, feet and the grid convergence of UTM alike, with no approximation of the frame.
Heights are stored as ENU up (metres above the tangent plane at home, whose height is home's
ground), so the ground at home is 0 and mission altitudes relative to home are read directly.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from numba import njit

from planner.errors import InputFileError, TerrainError
from planner.geo import FloatArray, GeoOrigin, enu_to_geodetic

log = logging.getLogger(__name__)

_FOOT_M = 0.3048
_US_SURVEY_FOOT_M = 1200.0 / 3937.0
_UNIT_FACTORS = {
    "m": 1.0,
    "metre": 1.0,
    "meter": 1.0,
    "metres": 1.0,
    "meters": 1.0,
    "ft": _FOOT_M,
    "foot": _FOOT_M,
    "feet": _FOOT_M,
    "us-ft": _US_SURVEY_FOOT_M,
    "us survey foot": _US_SURVEY_FOOT_M,
    "us_survey_foot": _US_SURVEY_FOOT_M,
    "ftus": _US_SURVEY_FOOT_M,
    "foot_us": _US_SURVEY_FOOT_M,
}


@njit(cache=True)
def _bilinear(h: np.ndarray, x0: float, y0: float, cell: float, xy: np.ndarray) -> np.ndarray:
    """Bilinear heights of h (ny, nx) at xy (m, 2); NaN outside or next to a hole."""
    ny, nx = h.shape
    out = np.empty(xy.shape[0])
    eps = 1e-9
    for k in range(xy.shape[0]):
        fx = (xy[k, 0] - x0) / cell
        fy = (xy[k, 1] - y0) / cell
        if not (fx >= -eps and fx <= nx - 1 + eps and fy >= -eps and fy <= ny - 1 + eps):
            out[k] = np.nan
            continue
        fx = min(max(fx, 0.0), nx - 1.0)
        fy = min(max(fy, 0.0), ny - 1.0)
        i0 = min(int(np.floor(fx)), nx - 2)
        j0 = min(int(np.floor(fy)), ny - 2)
        tx = fx - i0
        ty = fy - j0
        out[k] = (
            h[j0, i0] * (1 - tx) * (1 - ty)
            + h[j0, i0 + 1] * tx * (1 - ty)
            + h[j0 + 1, i0] * (1 - tx) * ty
            + h[j0 + 1, i0 + 1] * tx * ty
        )
    return out


@dataclass(frozen=True, slots=True, kw_only=True)
class Terrain:
    """Ground heights on a regular ENU grid.

    heights_m: (ny, nx) ENU up of the ground in metres, NaN where the DEM has no data;
    row j lies at y = y0_m + j * cell_m, column i at x = x0_m + i * cell_m.
    """

    origin: GeoOrigin
    x0_m: float
    y0_m: float
    cell_m: float
    heights_m: FloatArray
    source: str = ""
    _slope: list[FloatArray] = field(default_factory=list, repr=False, compare=False)

    def __post_init__(self) -> None:
        heights = np.asarray(self.heights_m, dtype=np.float64)
        if heights.ndim != 2 or heights.shape[0] < 2 or heights.shape[1] < 2:
            raise TerrainError(f"terrain grid must be 2-D and at least 2 x 2, got {heights.shape}")
        if not (math.isfinite(self.cell_m) and self.cell_m > 0.0):
            raise TerrainError(f"terrain cell size must be positive, got {self.cell_m}")
        if not np.isfinite(heights).any():
            raise TerrainError(f"{self.source or 'terrain'}: no elevation data at all")
        heights = heights.copy() if heights is self.heights_m else heights
        heights.setflags(write=False)
        object.__setattr__(self, "heights_m", heights)

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return (int(self.heights_m.shape[0]), int(self.heights_m.shape[1]))

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the grid nodes, ENU metres."""
        ny, nx = self.shape
        return (
            self.x0_m,
            self.y0_m,
            self.x0_m + (nx - 1) * self.cell_m,
            self.y0_m + (ny - 1) * self.cell_m,
        )

    @property
    def x_m(self) -> FloatArray:
        """(nx,) east coordinate of each column."""
        return self.x0_m + self.cell_m * np.arange(self.shape[1], dtype=np.float64)

    @property
    def y_m(self) -> FloatArray:
        """(ny,) north coordinate of each row."""
        return self.y0_m + self.cell_m * np.arange(self.shape[0], dtype=np.float64)

    def height_at(self, xy: npt.ArrayLike) -> FloatArray:
        """Bilinear ground height (ENU up, m) at xy (..., 2); NaN outside the grid or in holes."""
        pts = np.asarray(xy, dtype=np.float64)
        if pts.shape[-1] != 2:
            raise TerrainError(f"height_at needs (..., 2) points, got shape {pts.shape}")
        flat = np.ascontiguousarray(pts.reshape(-1, 2))
        z = _bilinear(self.heights_m, self.x0_m, self.y0_m, self.cell_m, flat)
        return z.reshape(pts.shape[:-1])

    def covers(self, xy: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """True where the terrain has a finite height at xy (..., 2)."""
        return np.isfinite(self.height_at(xy))

    def slope_deg(self) -> FloatArray:
        """(ny, nx) terrain slope in degrees (central differences)."""
        if not self._slope:
            dz_dy, dz_dx = np.gradient(self.heights_m, self.cell_m)
            slope = np.degrees(np.arctan(np.hypot(dz_dx, dz_dy)))
            slope.setflags(write=False)
            self._slope.append(slope)
        return self._slope[0]

    def amsl_m(self, up_m: npt.ArrayLike) -> FloatArray:
        """ENU up (m) -> height above mean sea level (m), valid within the field."""
        return np.asarray(up_m, dtype=np.float64) + self.origin.alt_m


def _z_factor(z_unit: str, band_unit: str, crs_unit: str, path: Path) -> float:
    unit = z_unit.strip().lower()
    if unit == "auto":
        unit = (band_unit or "").strip().lower()
        if not unit:
            # No vertical unit in the file: a DEM in a feet CRS almost always has feet heights.
            unit = crs_unit.strip().lower() if "f" in crs_unit.lower() else "m"
    if unit not in _UNIT_FACTORS:
        raise InputFileError(path, f"unknown vertical unit {unit!r} (use m, ft or us-ft)")
    return _UNIT_FACTORS[unit]


def _fill_small_holes(values: FloatArray, max_fill_cells: int) -> FloatArray:
    """Fill NaN holes of at most max_fill_cells cells with the nearest valid value."""
    from scipy import ndimage

    holes = ~np.isfinite(values)
    if not holes.any() or max_fill_cells <= 0:
        return values
    labels, count = ndimage.label(holes)
    sizes = np.bincount(labels.ravel())
    small = sizes <= max_fill_cells
    small[0] = False
    fill = small[labels]
    if not fill.any():
        return values
    _, (rows, cols) = ndimage.distance_transform_edt(holes, return_indices=True)
    out = values.copy()
    out[fill] = values[rows[fill], cols[fill]]
    log.info("filled %d small nodata cells", int(fill.sum()))
    return out


def _bilinear_pixels(data: FloatArray, col: FloatArray, row: FloatArray) -> FloatArray:
    """Sample data (rows, cols) at fractional pixel-centre coordinates; NaN outside."""
    nrows, ncols = data.shape
    inside = (col >= -0.5) & (col <= ncols - 0.5) & (row >= -0.5) & (row <= nrows - 0.5)
    c = np.clip(col, 0.0, ncols - 1.0)
    r = np.clip(row, 0.0, nrows - 1.0)
    c0 = np.minimum(np.floor(c).astype(np.intp), max(ncols - 2, 0))
    r0 = np.minimum(np.floor(r).astype(np.intp), max(nrows - 2, 0))
    c1 = np.minimum(c0 + 1, ncols - 1)
    r1 = np.minimum(r0 + 1, nrows - 1)
    tc = c - c0
    tr = r - r0
    z = (
        data[r0, c0] * (1 - tc) * (1 - tr)
        + data[r0, c1] * tc * (1 - tr)
        + data[r1, c0] * (1 - tc) * tr
        + data[r1, c1] * tc * tr
    )
    return np.where(inside, z, np.nan)


#: heights outside this range (metres AMSL) are voids written as numbers (-9999, 32767 ...):
#: the Dead Sea shore is at -430 m and Everest at 8849 m
PLAUSIBLE_HEIGHT_M = (-500.0, 9000.0)
#: the most DEM cells one read may hold (float64: 8 bytes each, a few copies while cleaning)
MAX_READ_CELLS = 60_000_000
#: windows up to this many cells (32 MB each) are cached, so a DEM read twice costs no I/O
_CACHED_WINDOW_CELLS = 4_000_000
_WINDOW_PAD_PX = 16  # around what is needed, so that small holes at its edge are filled alike


@dataclass(frozen=True, slots=True, eq=False)  # one object per file version (cached): by id
class _RasterInfo:
    """A DEM file's georeferencing and size, read without its pixels."""

    path: Path
    width: int
    height: int
    transform: Any
    crs: Any
    z_factor: float
    max_fill_cells: int


@dataclass(frozen=True, slots=True)
class _Raster:
    """A window of a DEM band in metres (NaN for nodata, small holes filled): `values` holds
    rows row0.. and columns col0.. of the file; `transform` is the file's."""

    values: FloatArray
    transform: Any
    crs: Any
    col0: int = 0
    row0: int = 0


def _apply(aff: Any, cols: npt.ArrayLike, rows: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    c = np.asarray(cols, dtype=np.float64)
    r = np.asarray(rows, dtype=np.float64)
    return (aff.a * c + aff.b * r + aff.c, aff.d * c + aff.e * r + aff.f)


def _raster_info(path: Path, z_unit: str, max_fill_cells: int) -> _RasterInfo:
    if not path.exists():
        raise InputFileError(path, "no such file")
    if path.is_dir():
        raise InputFileError(path, "is a folder, not a DEM GeoTIFF")
    st = path.stat()
    return _raster_info_cached(
        str(path.resolve()), st.st_mtime_ns, st.st_size, z_unit, max_fill_cells
    )


@lru_cache(maxsize=8)
def _raster_info_cached(
    path_s: str, _mtime_ns: int, _size: int, z_unit: str, max_fill_cells: int
) -> _RasterInfo:
    import rasterio
    from rasterio.errors import RasterioError

    dem_path = Path(path_s)
    try:
        with rasterio.open(dem_path) as src:
            if src.crs is None:
                raise InputFileError(
                    dem_path, "raster has no CRS, so it cannot be placed on the map"
                )
            band_unit = (src.units[0] or "") if src.units else ""
            crs_unit = src.crs.linear_units or ""
            info = _RasterInfo(
                path=dem_path, width=src.width, height=src.height, transform=src.transform,
                crs=src.crs, z_factor=_z_factor(z_unit, band_unit, crs_unit, dem_path),
                max_fill_cells=max_fill_cells,
            )  # fmt: skip
    except RasterioError as exc:
        raise InputFileError(dem_path, f"not a readable raster ({exc})") from exc
    if info.width < 2 or info.height < 2:
        raise InputFileError(dem_path, f"raster is too small ({info.width} x {info.height})")
    return info


def _pixel_window(
    info: _RasterInfo, lon: FloatArray, lat: FloatArray
) -> tuple[int, int, int, int] | None:
    """(col0, row0, col1, row1) of the file, padded, covering the points; None if none is in."""
    from pyproj import Transformer

    to_dem = Transformer.from_crs("EPSG:4326", info.crs, always_xy=True)
    x, y = to_dem.transform(np.asarray(lon, dtype=np.float64), np.asarray(lat, dtype=np.float64))
    col, row = _apply(~info.transform, np.asarray(x), np.asarray(y))
    ok = np.isfinite(col) & np.isfinite(row)
    if not ok.any():
        return None
    pad = _WINDOW_PAD_PX
    col0 = max(int(math.floor(float(col[ok].min()))) - pad, 0)
    row0 = max(int(math.floor(float(row[ok].min()))) - pad, 0)
    col1 = min(int(math.ceil(float(col[ok].max()))) + pad, info.width)
    row1 = min(int(math.ceil(float(row[ok].max()))) + pad, info.height)
    if col1 - col0 < 2 or row1 - row0 < 2:
        return None
    return col0, row0, col1, row1


def _read_window(info: _RasterInfo, window: tuple[int, int, int, int]) -> _Raster:
    """Read `window` of the DEM, refusing before allocating what would not fit in memory."""
    col0, row0, col1, row1 = window
    cells = (col1 - col0) * (row1 - row0)
    if cells > MAX_READ_CELLS:
        raise InputFileError(
            info.path,
            f"the area needed is {col1 - col0} x {row1 - row0} DEM cells "
            f"({cells * 8 * 3 / 2**30:.1f} GiB to read): crop the DEM to the field or use a "
            "coarser one",
        )
    if cells <= _CACHED_WINDOW_CELLS:
        return _read_window_cached(info, window)
    return _load_window(info, window)  # large reads are not kept: the cache stays small


def _load_window(info: _RasterInfo, window: tuple[int, int, int, int]) -> _Raster:
    import rasterio
    from rasterio.errors import RasterioError
    from rasterio.windows import Window

    col0, row0, col1, row1 = window
    try:
        with rasterio.open(info.path) as src:
            band = src.read(
                1, window=Window(col0, row0, col1 - col0, row1 - row0), masked=True
            ).astype(np.float64)
    except RasterioError as exc:
        raise InputFileError(info.path, f"not a readable raster ({exc})") from exc
    values = np.ma.filled(band, np.nan) * info.z_factor
    low, high = PLAUSIBLE_HEIGHT_M
    with np.errstate(invalid="ignore"):
        voids = ~np.isfinite(values) | (values < low) | (values > high)
    if voids.any() and np.isfinite(values[voids]).any():
        log.warning(
            "%s: %d cells with heights outside %g..%g m taken as voids (unflagged nodata)",
            info.path, int(np.isfinite(values[voids]).sum()), low, high,
        )  # fmt: skip
    values[voids] = np.nan
    values = _fill_small_holes(values, info.max_fill_cells)
    values.setflags(write=False)
    return _Raster(values=values, transform=info.transform, crs=info.crs, col0=col0, row0=row0)


_read_window_cached = lru_cache(maxsize=8)(_load_window)


def _read_around(info: _RasterInfo, lon: FloatArray, lat: FloatArray) -> _Raster | None:
    window = _pixel_window(info, lon, lat)
    return None if window is None else _read_window(info, window)


def _sampler(raster: _Raster) -> Callable[[FloatArray, FloatArray], FloatArray]:
    from pyproj import Transformer

    to_dem = Transformer.from_crs("EPSG:4326", raster.crs, always_xy=True)
    inverse = ~raster.transform

    def sample(lon: FloatArray, lat: FloatArray) -> FloatArray:
        x, y = to_dem.transform(lon, lat)
        col, row = _apply(inverse, np.asarray(x), np.asarray(y))
        col = np.asarray(col) - 0.5 - raster.col0
        row = np.asarray(row) - 0.5 - raster.row0
        return _bilinear_pixels(raster.values, col, row)

    return sample


def sample_dem(
    path: str | Path, lat_deg: npt.ArrayLike, lon_deg: npt.ArrayLike, *, z_unit: str = "auto"
) -> FloatArray:
    """DEM height (m, AMSL) at WGS84 points, bilinear; NaN outside the DEM or in holes. Only
    the part of the DEM around the points is read (points far apart: a window each)."""
    info = _raster_info(Path(path), z_unit, 64)
    lat = np.asarray(lat_deg, dtype=np.float64)
    lon = np.asarray(lon_deg, dtype=np.float64)
    flat_lon, flat_lat = lon.ravel(), lat.ravel()
    out = np.full(flat_lat.shape, np.nan)
    window = _pixel_window(info, flat_lon, flat_lat)
    if window is not None:
        cells = (window[2] - window[0]) * (window[3] - window[1])
        groups = [np.arange(flat_lat.size)] if cells <= MAX_READ_CELLS // 4 else [
            np.array([k]) for k in range(flat_lat.size)
        ]  # fmt: skip
        for index in groups:
            raster = _read_around(info, flat_lon[index], flat_lat[index])
            if raster is not None:
                out[index] = _sampler(raster)(flat_lon[index], flat_lat[index])
    return out.reshape(lat.shape)


def load_dem(
    path: str | Path,
    *,
    home_lat_lon: tuple[float, float] | None = None,
    area_enu: tuple[float, float, float, float] | None = None,
    cell_m: float | None = None,
    z_unit: str = "auto",
    max_fill_cells: int = 64,
    max_cells: int = 4_000_000,
) -> Terrain:
    """Read a DEM GeoTIFF (any CRS) and resample it onto an ENU grid anchored at home.

    home_lat_lon: the ENU origin (default: the DEM centre); its ground height becomes origin.alt_m.
    area_enu: (xmin, ymin, xmax, ymax) to keep (default: the largest ENU rectangle inside the DEM).
    cell_m: grid spacing (default: the DEM's ground resolution). z_unit: "auto", "m", "ft", "us-ft".
    Small nodata holes (<= max_fill_cells) are filled; larger ones stay NaN. The raster read is
    cached by path and modification time, so loading the same DEM again costs no I/O.
    """
    from pyproj import Transformer

    dem_path = Path(path)
    info = _raster_info(dem_path, z_unit, max_fill_cells)
    transform, crs = info.transform, info.crs
    to_wgs = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    apply = _apply

    nrows, ncols = info.height, info.width
    if home_lat_lon is None:
        cx, cy = apply(transform, np.array(ncols / 2.0), np.array(nrows / 2.0))
        home_lon, home_lat = to_wgs.transform(cx, cy)
    else:
        home_lat, home_lon = home_lat_lon
    around_home = _read_around(info, np.array([home_lon]), np.array([home_lat]))
    home_h = (
        math.nan
        if around_home is None
        else float(_sampler(around_home)(np.array([home_lon]), np.array([home_lat]))[0])
    )
    if not math.isfinite(home_h):
        raise TerrainError(
            f"{dem_path}: no elevation at home {home_lat:.6f}, {home_lon:.6f} "
            "(outside the DEM or in a nodata hole)"
        )
    origin = GeoOrigin(lat_deg=float(home_lat), lon_deg=float(home_lon), alt_m=home_h)

    from planner.geo import geodetic_to_enu

    # The DEM outline in ENU, to find the rectangle inside it.
    t = np.linspace(0.0, 1.0, 64)
    edges_px = {
        "left": (np.zeros_like(t), t * nrows),
        "right": (np.full_like(t, ncols), t * nrows),
        "top": (t * ncols, np.zeros_like(t)),
        "bottom": (t * ncols, np.full_like(t, nrows)),
    }
    outline: dict[str, FloatArray] = {}
    for name, (cols, rows) in edges_px.items():
        x, y = apply(transform, cols, rows)
        lon, lat = to_wgs.transform(np.asarray(x), np.asarray(y))
        outline[name] = geodetic_to_enu(origin, lat, lon, home_h)[:, :2]
    xs_left = np.concatenate([outline["left"][:, 0]])
    xs_right = outline["right"][:, 0]
    ys_top = outline["top"][:, 1]
    ys_bottom = outline["bottom"][:, 1]
    if xs_left.mean() > xs_right.mean():
        xs_left, xs_right = xs_right, xs_left
    if ys_bottom.mean() > ys_top.mean():
        ys_bottom, ys_top = ys_top, ys_bottom
    dem_box = (xs_left.max(), ys_bottom.max(), xs_right.min(), ys_top.min())
    if area_enu is None:
        box = dem_box
    else:
        box = (
            max(area_enu[0], dem_box[0]),
            max(area_enu[1], dem_box[1]),
            min(area_enu[2], dem_box[2]),
            min(area_enu[3], dem_box[3]),
        )
        if box[2] - box[0] <= 0 or box[3] - box[1] <= 0:
            raise TerrainError(f"{dem_path}: the area needed {area_enu} lies outside the DEM")

    if cell_m is None:
        px = np.array([ncols / 2.0, ncols / 2.0 + 1.0, ncols / 2.0])
        py = np.array([nrows / 2.0, nrows / 2.0, nrows / 2.0 + 1.0])
        x, y = apply(transform, px, py)
        lon, lat = to_wgs.transform(np.asarray(x), np.asarray(y))
        p = geodetic_to_enu(origin, lat, lon, home_h)
        cell_m = float(min(np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[0])))
    if not (math.isfinite(cell_m) and cell_m > 0):
        raise TerrainError(f"terrain cell size must be positive, got {cell_m}")
    width, height = box[2] - box[0], box[3] - box[1]
    if (width / cell_m + 1) * (height / cell_m + 1) > max_cells:
        coarse = cell_m * math.sqrt((width / cell_m + 1) * (height / cell_m + 1) / max_cells)
        log.warning("terrain grid too large; coarsening %.2f m -> %.2f m", cell_m, coarse)
        cell_m = coarse
    # Grid nodes on multiples of the cell, so that home (0, 0) is a node and keeps its height;
    # the area asked for is covered outward to whole cells, within the DEM.
    want = area_enu if area_enu is not None else dem_box
    i0 = max(math.floor(want[0] / cell_m + 1e-9), math.ceil(dem_box[0] / cell_m - 1e-9))
    j0 = max(math.floor(want[1] / cell_m + 1e-9), math.ceil(dem_box[1] / cell_m - 1e-9))
    i1 = min(math.ceil(want[2] / cell_m - 1e-9), math.floor(dem_box[2] / cell_m + 1e-9))
    j1 = min(math.ceil(want[3] / cell_m - 1e-9), math.floor(dem_box[3] / cell_m + 1e-9))
    x0, y0 = i0 * cell_m, j0 * cell_m
    nx, ny = i1 - i0 + 1, j1 - j0 + 1
    if nx < 2 or ny < 2:
        raise TerrainError(f"{dem_path}: the area needed is smaller than one DEM cell")

    gx, gy = np.meshgrid(x0 + cell_m * np.arange(nx), y0 + cell_m * np.arange(ny))
    plane = np.stack([gx, gy, np.zeros_like(gx)], axis=-1)
    lat, lon, plane_h = enu_to_geodetic(origin, plane)
    # only the part of the DEM under the grid is read: the window around the grid's outline
    rim = (
        np.concatenate([lon[0], lon[-1], lon[:, 0], lon[:, -1]]),
        np.concatenate([lat[0], lat[-1], lat[:, 0], lat[:, -1]]),
    )
    raster = _read_around(info, *rim)
    if raster is None:
        raise TerrainError(f"{dem_path}: the area needed lies outside the DEM")
    ground_h = _sampler(raster)(lon.ravel(), lat.ravel()).reshape(gx.shape)
    if not np.isfinite(ground_h).any():
        raise InputFileError(dem_path, "raster has no valid elevation in the area needed")
    # ENU up of the ground: its height above the tangent plane, whose own height rises away
    # from home with the Earth's curvature (plane_h - alt ~ d^2 / 2R).
    heights = ground_h - plane_h
    return Terrain(
        origin=origin,
        x0_m=float(x0),
        y0_m=float(y0),
        cell_m=float(cell_m),
        heights_m=heights,
        source=str(dem_path),
    )
