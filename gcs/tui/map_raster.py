"""The field seen from above as a grid of terminal cells: pure numpy, no Textual.

`rasterize(layers, cols, rows)` frames the targets, home and route, shades the terrain (height
ramp times a hillshade) as cell background colours and overlays, in order of increasing
priority: obstacles, the route of each drone, depots (home, refill points) and the targets.
A terminal cell is about twice as tall as it is wide, so a row covers two column widths of
ground and the picture keeps its aspect ratio.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner.geo import FloatArray
from planner.obstacles import Obstacles
from planner.terrain import Terrain

TARGET_GLYPH = "●"
HOME_GLYPH = "H"
REFILL_GLYPH = "R"
OBSTACLE_GLYPH = "▒"
ROUTE_GLYPH = "•"
SPRAYED_GLYPH = "◉"
VEHICLE_GLYPH = "▲"
FLOWN_GLYPH = "·"
CELL_ASPECT = 2.0  # a terminal cell's height over its width

#: foreground palette indices of the overlays; drones use DRONE_BASE + (drone - 1) % DRONES
FG_NONE, FG_TARGET, FG_HOME, FG_OBSTACLE, DRONE_BASE = -1, 0, 1, 2, 3
DRONES = 6
_MARGIN_M = 6.0
_SUN_AZ_DEG, _SUN_ALT_DEG = 315.0, 45.0


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MapLayers:
    """What the map shows, in the ENU frame at home. targets_xy (n, 2); depots_xy (d, 2) with
    home first; tracks: one (k, 2) polyline per sortie, with the drone (1-based) it belongs to.
    A flight being watched adds flown_xy (k, 2) the track so far, sprayed_xy (m, 2) the plants
    sprayed and vehicle_xy (1, 2) where the vehicle is now (none: empty); other_vehicles the
    other drones on the same link, (drone, (x, y)) each, drawn in their drone's colour."""

    terrain: Terrain
    targets_xy: FloatArray
    obstacles: Obstacles = field(default_factory=Obstacles)
    depots_xy: FloatArray = field(default_factory=lambda: np.zeros((1, 2)))
    tracks: tuple[tuple[int, FloatArray], ...] = ()
    flown_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    sprayed_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    vehicle_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    other_vehicles: tuple[tuple[int, tuple[float, float]], ...] = ()

    def __post_init__(self) -> None:
        for name in ("targets_xy", "depots_xy", "flown_xy", "sprayed_xy", "vehicle_xy"):
            arr = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1, 2)
            object.__setattr__(self, name, arr)
        tracks = tuple((int(d), np.asarray(t, dtype=np.float64)[:, :2]) for d, t in self.tracks)
        object.__setattr__(self, "tracks", tracks)


@dataclass(frozen=True, slots=True, kw_only=True)
class Projection:
    """ENU metres <-> cells: column i spans x0 + [i, i+1) * col_m, row j (0 at the top, north)
    spans y_top - [j, j+1) * row_m."""

    x0_m: float
    y_top_m: float
    col_m: float
    row_m: float
    cols: int
    rows: int

    def cell_of(self, xy: npt.ArrayLike) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.int64]]:
        """(row, col) integer arrays of the cells holding xy (..., 2); may fall outside."""
        p = np.asarray(xy, dtype=np.float64)
        col = np.floor((p[..., 0] - self.x0_m) / self.col_m).astype(np.int64)
        row = np.floor((self.y_top_m - p[..., 1]) / self.row_m).astype(np.int64)
        return row, col

    def centres(self) -> tuple[FloatArray, FloatArray]:
        """x (cols,) and y (rows,) of the cell centres (y decreasing: north at the top)."""
        x = self.x0_m + (np.arange(self.cols, dtype=np.float64) + 0.5) * self.col_m
        y = self.y_top_m - (np.arange(self.rows, dtype=np.float64) + 0.5) * self.row_m
        return x, y


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class MapRaster:
    """glyph (rows, cols) one character per cell (" " for bare ground); fg (rows, cols) int8
    palette index (FG_*); bg_rgb (rows, cols, 3) uint8 ground colour."""

    glyph: npt.NDArray[np.str_]
    fg: npt.NDArray[np.int8]
    bg_rgb: npt.NDArray[np.uint8]
    projection: Projection

    def count(self, glyph: str) -> int:
        return int((self.glyph == glyph).sum())


@dataclass(frozen=True, slots=True, kw_only=True)
class View:
    """Zoom (1 fits everything, 2 shows half the width) and the ENU point at the centre of the
    map (None: the centre of what is shown)."""

    zoom: float = 1.0
    centre_xy: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.zoom) and self.zoom > 0):
            raise ValueError(f"map zoom must be > 0, got {self.zoom}")


def frame(layers: MapLayers, cols: int, rows: int, view: View | None = None) -> Projection:
    """The projection that fits targets, depots and tracks (plus a margin) into cols x rows,
    then zooms and re-centres it as `view` says."""
    view = view or View()
    parts = [layers.targets_xy, layers.depots_xy, *[t for _, t in layers.tracks]]
    pts = np.vstack([p for p in parts if len(p)]) if any(len(p) for p in parts) else None
    if pts is None:
        xmin, ymin, xmax, ymax = layers.terrain.bounds
    else:
        xmin, ymin = pts.min(axis=0) - _MARGIN_M
        xmax, ymax = pts.max(axis=0) + _MARGIN_M
    col_m = max((xmax - xmin) / cols, (ymax - ymin) / (rows * CELL_ASPECT), 1e-3) / view.zoom
    row_m = col_m * CELL_ASPECT
    cx, cy = view.centre_xy or ((xmin + xmax) / 2.0, (ymin + ymax) / 2.0)
    return Projection(
        x0_m=float(cx - cols * col_m / 2.0), y_top_m=float(cy + rows * row_m / 2.0),
        col_m=float(col_m), row_m=float(row_m), cols=cols, rows=rows,
    )  # fmt: skip


def shade_rgb(heights_m: FloatArray, col_m: float, row_m: float) -> npt.NDArray[np.uint8]:
    """(rows, cols, 3) colours of ground heights (rows, cols), north at row 0: a green-to-brown
    height ramp times a hillshade lit from the north-west; grey where there is no data."""
    valid = np.isfinite(heights_m)
    out = np.full((*heights_m.shape, 3), 40, dtype=np.uint8)
    if not valid.any():
        return out
    z = np.where(valid, heights_m, np.nanmean(heights_m[valid]))
    lo, hi = float(z[valid].min()), float(z[valid].max())
    t = (z - lo) / (hi - lo) if hi > lo else np.zeros_like(z)
    low = np.array([46.0, 110.0, 52.0])
    high = np.array([150.0, 120.0, 70.0])
    ramp = low + t[..., None] * (high - low)
    # rows run north -> south, so north-up gradient is minus the row gradient
    dz_row, dz_col = np.gradient(z, row_m, col_m) if min(z.shape) > 1 else (z * 0, z * 0)
    dz_dx, dz_dy = dz_col, -dz_row
    az, alt = np.radians(_SUN_AZ_DEG), np.radians(_SUN_ALT_DEG)
    slope = np.arctan(np.hypot(dz_dx, dz_dy))
    aspect = np.arctan2(-dz_dx, -dz_dy)  # direction the slope faces, from north, clockwise
    light = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    rgb = ramp * (0.55 + 0.6 * np.clip(light, 0.0, 1.0))[..., None]
    out[valid] = np.clip(rgb, 0, 255).astype(np.uint8)[valid]
    return out


def _put(raster: MapRaster, xy: FloatArray, glyph: str, fg: int) -> None:
    if len(xy) == 0:
        return
    row, col = raster.projection.cell_of(xy)
    inside = (row >= 0) & (row < raster.projection.rows) & (col >= 0)
    inside &= col < raster.projection.cols
    raster.glyph[row[inside], col[inside]] = glyph
    raster.fg[row[inside], col[inside]] = fg


def _densify(track: FloatArray, step_m: float) -> FloatArray:
    """Points along the polyline no more than step_m apart."""
    if len(track) < 2:
        return track
    out = [track[:1]]
    for a, b in itertools.pairwise(track):
        n = max(int(np.ceil(np.hypot(*(b - a)) / step_m)), 1)
        s = np.linspace(0.0, 1.0, n + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.vstack(out)


def obstacle_cells(obstacles: Obstacles, proj: Projection) -> npt.NDArray[np.bool_]:
    """(rows, cols) True where an obstacle touches the cell (up to a third of a column width
    more): footprints are sampled on a square sub-grid of half a column, padded so that no
    footprint (a thin wall, a pole) falls between the samples."""
    sub_c, sub_r = 2, int(round(2 * CELL_ASPECT))
    step_m = proj.col_m / sub_c
    xs = proj.x0_m + (np.arange(proj.cols * sub_c) + 0.5) * step_m
    ys = proj.y_top_m - (np.arange(proj.rows * sub_r) + 0.5) * (proj.row_m / sub_r)
    fine = np.zeros((ys.size, xs.size), dtype=bool)
    for item in obstacles.items:
        fine |= item.footprint_mask(xs, ys, pad_m=step_m / np.sqrt(2.0))
    # a 4-D array reduced over two axes is always a 2-D array (np.ndarray.any's stub says
    # "bool or array")
    cells: npt.NDArray[np.bool_] = np.any(
        fine.reshape(proj.rows, sub_r, proj.cols, sub_c), axis=(1, 3)
    )
    return cells


def rasterize(layers: MapLayers, cols: int, rows: int, view: View | None = None) -> MapRaster:
    """The map of `layers` on cols x rows terminal cells (both >= 1) as seen in `view`."""
    cols, rows = max(int(cols), 1), max(int(rows), 1)
    proj = frame(layers, cols, rows, view)
    xs, ys = proj.centres()
    gx, gy = np.meshgrid(xs, ys)
    heights = layers.terrain.height_at(np.stack([gx, gy], axis=-1))
    raster = MapRaster(
        glyph=np.full((rows, cols), " ", dtype="<U1"),
        fg=np.full((rows, cols), FG_NONE, dtype=np.int8),
        bg_rgb=shade_rgb(heights, proj.col_m, proj.row_m), projection=proj,
    )  # fmt: skip
    mask = obstacle_cells(layers.obstacles, proj)
    raster.glyph[mask] = OBSTACLE_GLYPH
    raster.fg[mask] = FG_OBSTACLE
    step_m = proj.col_m / 3.0
    for drone, track in layers.tracks:
        _put(raster, _densify(track, step_m), ROUTE_GLYPH, DRONE_BASE + (drone - 1) % DRONES)
    _put(raster, layers.depots_xy[1:], REFILL_GLYPH, FG_HOME)
    _put(raster, layers.depots_xy[:1], HOME_GLYPH, FG_HOME)
    _put(raster, layers.targets_xy, TARGET_GLYPH, FG_TARGET)
    if len(layers.flown_xy) >= 2:
        _put(raster, _densify(layers.flown_xy, step_m), FLOWN_GLYPH, FG_HOME)
    _put(raster, layers.sprayed_xy, SPRAYED_GLYPH, FG_TARGET)
    for drone, xy in layers.other_vehicles:
        _put(raster, np.array([xy], dtype=np.float64), VEHICLE_GLYPH,
             DRONE_BASE + (drone - 1) % DRONES)  # fmt: skip
    _put(raster, layers.vehicle_xy, VEHICLE_GLYPH, FG_HOME)
    return raster
