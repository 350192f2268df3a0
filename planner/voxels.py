"""VoxelGrid: the 3-D occupancy grid the path planners search, built from Terrain and obstacles.

Everything solid here stands on the ground (terrain, vine rows, buildings, trees, poles, walls),
so the solid set is a height field: per (x, y) column, the voxels below a top. The safety
clearance is an ellipsoid (horizontal radius clearance_h_m, vertical clearance_v_m) around the
solid; grown around a height field it is again a height field, computed with a 2-D grey
dilation (scipy.ndimage) with a non-flat structuring element, never a 3-D float array.

Conservative by construction:
* a voxel is solid when any part of its box is below the ground: the ground of a column is the
  exact maximum of the bilinear DEM over the column's square;
* an obstacle covers every column whose square comes within reach of its footprint
  (footprint_mask padded by half the column diagonal);
* a voxel is occupied when it is solid or when its centre lies inside the clearance ellipsoid
  of any solid column (the distance taken from the voxel's centre to that column's square, the
  height to the column's exact top). Segments between free voxel centres can therefore cut a
  little (at most about half a voxel) into the clearance at corners: planner.paths checks every
  final segment against the terrain itself and lifts it where needed;
* a ceiling at ceiling_agl_m above the lowest ground of the column is occupied (not solid);
* DEM holes and cells beyond the DEM are solid to the top.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy import ndimage

from planner.errors import PathError, TerrainError
from planner.geo import FloatArray
from planner.los import segment_free
from planner.obstacles import Obstacles
from planner.terrain import Terrain

log = logging.getLogger(__name__)

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
MAX_CELLS = 200_000_000  # 200 MB per bool grid; two grids are kept
CEILING_AGL_M = 120.0  # the highest the planner flies above the ground (the usual legal limit)
LABEL_MAX_CELLS = 40_000_000  # free-region labels (4 bytes a cell) up to this size


@dataclass(frozen=True, slots=True, kw_only=True)
class VoxelGrid:
    """A read-only occupancy grid in the local ENU frame.

    origin_enu: (3,) ENU of the centre of voxel [0, 0, 0]; voxel_m: edge length.
    occupied: (nx, ny, nz) bool, solid grown by the clearance plus the ceiling (what planners
    search); solid: (nx, ny, nz) bool, terrain and obstacles without clearance (crash checks).
    """

    origin_enu: FloatArray
    voxel_m: float
    occupied: BoolArray
    solid: BoolArray
    clearance_h_m: float = 0.0
    clearance_v_m: float = 0.0
    ceiling_agl_m: float = math.inf
    _cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin_enu, dtype=np.float64)
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise PathError(f"voxel grid origin must be 3 finite numbers, got {self.origin_enu}")
        if not (math.isfinite(self.voxel_m) and self.voxel_m > 0):
            raise PathError(f"voxel size must be positive, got {self.voxel_m}")
        occ = np.asarray(self.occupied)
        sol = np.asarray(self.solid)
        if occ.ndim != 3 or occ.dtype != np.bool_ or sol.shape != occ.shape:
            raise PathError("occupied and solid must be 3-D bool arrays of the same shape")
        origin.setflags(write=False)
        for arr in (occ, sol):
            if arr.flags.writeable:
                arr.setflags(write=False)
        object.__setattr__(self, "origin_enu", origin)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "solid", sol)

    @property
    def shape(self) -> tuple[int, int, int]:
        """(nx, ny, nz)."""
        nx, ny, nz = self.occupied.shape
        return (int(nx), int(ny), int(nz))

    def to_index_coords(self, p_enu: npt.ArrayLike) -> FloatArray:
        """ENU (..., 3) -> continuous index coordinates (..., 3) (voxel centres on integers)."""
        return (np.asarray(p_enu, dtype=np.float64) - self.origin_enu) / self.voxel_m

    def index_of(self, p_enu: npt.ArrayLike) -> IntArray:
        """ENU (..., 3) -> index (..., 3) of the voxel holding each point (may be outside)."""
        return np.floor(self.to_index_coords(p_enu) + 0.5).astype(np.int64)

    def centre_of(self, idx: npt.ArrayLike) -> FloatArray:
        """Index (..., 3) -> ENU (..., 3) of the voxel centres."""
        return self.origin_enu + np.asarray(idx, dtype=np.float64) * self.voxel_m

    def contains(self, p_enu: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(...) True where the ENU points (..., 3) fall inside the grid."""
        idx = self.index_of(p_enu)
        inside: BoolArray = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)
        return inside

    def is_free(self, p_enu: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(...) True where the ENU points (..., 3) are inside the grid and not occupied."""
        idx = self.index_of(p_enu)
        inside: BoolArray = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)
        safe = np.where(inside[..., None], idx, 0)
        hit: BoolArray = self.occupied[safe[..., 0], safe[..., 1], safe[..., 2]]
        return inside & ~hit

    def sees(self, a_enu: npt.ArrayLike, b_enu: npt.ArrayLike) -> bool:
        """Conservative line of sight between two ENU points (3,): no occupied voxel touches
        the segment (planner.los.segment_free)."""
        pa = self.to_index_coords(np.asarray(a_enu, dtype=np.float64).reshape(3))
        pb = self.to_index_coords(np.asarray(b_enu, dtype=np.float64).reshape(3))
        return bool(segment_free(self.occupied, *pa, *pb))

    def components(self) -> npt.NDArray[np.int32] | None:
        """(nx, ny, nz) labels of the 26-connected free regions (0 = occupied), computed once
        and kept; None above LABEL_MAX_CELLS. Two voxels with different labels are certainly
        not joined by any path (the planners' moves are a subset of 26-adjacency)."""
        if self.occupied.size > LABEL_MAX_CELLS:
            return None
        if "labels" not in self._cache:
            labels, _ = ndimage.label(~self.occupied, structure=np.ones((3, 3, 3), bool))
            labels = labels.astype(np.int32, copy=False)
            labels.setflags(write=False)
            self._cache["labels"] = labels
        out = self._cache["labels"]
        assert isinstance(out, np.ndarray)
        return out

    def same_component(self, a_idx: npt.ArrayLike, b_idx: npt.ArrayLike) -> bool | None:
        """False when voxels a and b are certainly disconnected, True when they share a free
        region (a path may still be blocked by a corner squeeze), None when unknown."""
        labels = self.components()
        if labels is None:
            return None
        a = tuple(int(v) for v in np.asarray(a_idx).reshape(3))
        b = tuple(int(v) for v in np.asarray(b_idx).reshape(3))
        return bool(labels[a] == labels[b] and labels[a] != 0)


@njit(cache=True)
def _fill(
    solid_k: np.ndarray, occ_k: np.ndarray, ceil_k: np.ndarray, solid: np.ndarray, occ: np.ndarray
) -> None:
    nx, ny, nz = solid.shape
    for i in range(nx):
        for j in range(ny):
            s = solid_k[i, j]
            o = occ_k[i, j]
            c = ceil_k[i, j]
            for k in range(nz):
                solid[i, j, k] = k < s
                occ[i, j, k] = k < o or k >= c


def _lattice(lo: float, voxel_m: float, n: int, nodes: FloatArray) -> tuple[FloatArray, IntArray]:
    """Sorted sample coordinates: the n + 1 column boundaries plus the DEM grid lines between
    them; and the position of each boundary in that list."""
    bounds = lo + voxel_m * np.arange(n + 1)
    inner = nodes[(nodes > bounds[0]) & (nodes < bounds[-1])]
    coords = np.unique(np.concatenate([bounds, inner]))
    return coords, np.searchsorted(coords, bounds)


def _reduce_columns(h: FloatArray, pos: IntArray, axis: int) -> tuple[FloatArray, FloatArray]:
    """Max and min of h over the closed index intervals [pos[i], pos[i + 1]] along axis."""
    starts = pos[:-1]
    hi = np.maximum.reduceat(h, starts, axis=axis)
    lo = np.minimum.reduceat(h, starts, axis=axis)
    ends = np.take(h, pos[1:], axis=axis)
    return np.maximum(hi, ends), np.minimum(lo, ends)


def _column_ground_max(
    terrain: Terrain, x_lo: float, y_lo: float, nx: int, ny: int, voxel_m: float
) -> tuple[FloatArray, FloatArray]:
    """(nx, ny) exact max and min of the bilinear ground over each column's closed square.

    Sampled at every column boundary and every DEM grid line crossing the square: between those
    lines the bilinear surface is bilinear on a rectangle, whose extremes are at its corners.
    NaN where any sample is a hole or outside the DEM.
    """
    xs, xpos = _lattice(x_lo, voxel_m, nx, terrain.x_m)
    ys, ypos = _lattice(y_lo, voxel_m, ny, terrain.y_m)
    gmax = np.empty((nx, ny))
    gmin = np.empty((nx, ny))
    per_row = max(1, (ypos[-1] + 1) // max(1, ny))
    band = max(1, 2_000_000 // (xs.size * per_row))  # columns per band, bounds the memory
    for j0 in range(0, ny, band):
        j1 = min(ny, j0 + band)
        sl = slice(ypos[j0], ypos[j1] + 1)
        gx, gy = np.meshgrid(xs, ys[sl], indexing="ij")
        h = terrain.height_at(np.stack([gx, gy], axis=-1))  # (xs.size, band samples)
        hx_hi, hx_lo = _reduce_columns(h, xpos, axis=0)
        local = ypos[j0 : j1 + 1] - ypos[j0]
        gmax[:, j0:j1] = _reduce_columns(hx_hi, local, axis=1)[0]
        gmin[:, j0:j1] = _reduce_columns(hx_lo, local, axis=1)[1]
    return gmax, gmin


def _clearance_structure(voxel_m: float, ch_m: float, cv_m: float) -> FloatArray:
    """Per horizontal column offset, the clearance (m) a solid top there demands above the
    centre of this column: cv * sqrt(1 - (h / ch)^2), h the distance from this column's centre
    to the other column's square. -inf marks offsets out of reach (h >= ch)."""
    if ch_m < 1e-9:  # no horizontal clearance (also guards h / ch against overflow)
        ch_m = 0.0
    r = math.ceil(ch_m / voxel_m + 0.5) if ch_m > 0 else 0
    d = np.arange(-r, r + 1)
    gap = np.maximum(np.abs(d) - 0.5, 0.0) * voxel_m
    h = np.hypot(gap[:, None], gap[None, :])
    if ch_m > 0:
        inside = h < ch_m
        frac = np.sqrt(np.clip(1.0 - (h / ch_m) ** 2, 0.0, 1.0))
    else:
        inside = h == 0.0
        frac = np.ones(h.shape)
    return np.where(inside, cv_m * frac, -np.inf)


def voxelize(
    terrain: Terrain,
    obstacles: Obstacles | None = None,
    *,
    voxel_m: float = 0.5,
    clearance_h_m: float = 1.0,
    clearance_v_m: float = 1.0,
    ceiling_agl_m: float = CEILING_AGL_M,
    area_enu: tuple[float, float, float, float] | None = None,
    top_m: float | None = None,
) -> VoxelGrid:
    """Build the occupancy grid over area_enu (xmin, ymin, xmax, ymax; default the DEM bounds).

    top_m: the highest ENU altitude the plan needs; the grid reaches a few metres above it
    (default: the highest ground in the area plus the tallest obstacle, the clearance and 10 m,
    at most the ceiling). The grid starts one voxel below the lowest ground in the area.
    Coarsens the voxels with a warning when the grid would exceed MAX_CELLS.
    """
    for name, value in (("clearance_h_m", clearance_h_m), ("clearance_v_m", clearance_v_m)):
        if not (math.isfinite(value) and value >= 0):
            raise PathError(f"{name} must be a non-negative number of metres, got {value}")
    if not (math.isfinite(voxel_m) and voxel_m > 0):
        raise PathError(f"voxel size must be a positive number of metres, got {voxel_m}")
    if not ceiling_agl_m > 0:
        raise PathError(f"ceiling must be above the ground, got {ceiling_agl_m} m")
    items = obstacles.items if obstacles is not None else ()
    xmin, ymin, xmax, ymax = area_enu if area_enu is not None else terrain.bounds
    if not (xmax > xmin and ymax > ymin):
        raise PathError(f"planning area {area_enu} is empty")
    if not np.isfinite(terrain.heights_m).any():
        raise TerrainError("the terrain has no height data")
    tallest = max((o.height_m for o in items), default=0.0)
    while True:
        nx = max(1, math.ceil((xmax - xmin) / voxel_m))
        ny = max(1, math.ceil((ymax - ymin) / voxel_m))
        if nx * ny * 2 > MAX_CELLS:  # too many columns already: coarsen before allocating them
            coarser = voxel_m * math.sqrt(nx * ny * 2 / MAX_CELLS) * 1.01
            log.warning(
                "%d x %d columns at %.3g m are too many; coarsening voxels to %.2f m",
                nx, ny, voxel_m, coarser,
            )  # fmt: skip
            voxel_m = coarser
            continue
        gmax, gmin = _column_ground_max(terrain, xmin, ymin, nx, ny, voxel_m)
        if np.isnan(gmax).all():
            raise TerrainError(f"the planning area {(xmin, ymin, xmax, ymax)} has no terrain data")
        ground_lo = float(np.nanmin(gmin))
        ground_hi = float(np.nanmax(gmax))
        z_top = ground_hi + min(ceiling_agl_m, tallest + clearance_v_m + 10.0)
        z_top = z_top if top_m is None else top_m
        z_top = max(z_top + 3.0, ground_hi + clearance_v_m + 2 * voxel_m)
        z_bottom = math.floor(ground_lo / voxel_m) * voxel_m - voxel_m
        nz = max(2, math.ceil((z_top - z_bottom) / voxel_m))
        if nx * ny * nz <= MAX_CELLS:
            break
        coarser = voxel_m * (nx * ny * nz / MAX_CELLS) ** (1 / 3) * 1.01
        log.warning(
            "a %d x %d x %d grid at %.2f m is too large; coarsening voxels to %.2f m",
            nx,
            ny,
            nz,
            voxel_m,
            coarser,
        )
        voxel_m = coarser
    origin = np.array([xmin + voxel_m / 2, ymin + voxel_m / 2, z_bottom + voxel_m / 2])
    xc = origin[0] + voxel_m * np.arange(nx)
    yc = origin[1] + voxel_m * np.arange(ny)
    holes = np.isnan(gmax)
    if holes.any():
        log.warning(
            "%d of %d columns have no ground height (DEM hole or outside the DEM); "
            "they are treated as solid",
            int(holes.sum()),
            holes.size,
        )
    top = np.where(holes, np.inf, gmax)  # (nx, ny) top of the solid, metres
    pad = voxel_m / math.sqrt(2.0)
    for item in items:
        mask = item.footprint_mask(xc, yc, pad_m=pad).T  # (nx, ny)
        if not mask.any():
            continue
        base = gmax[mask]  # flat roofs: the highest ground under the footprint + height
        obstacle_top = (np.nanmax(base) if item.flat_roof else base) + item.height_m
        top[mask] = np.maximum(top[mask], obstacle_top)
    # Solid voxel k when its bottom is below the top: k < (top - z_bottom) / voxel.
    top = np.where(np.isfinite(top), top, 1e9)
    solid_k = np.clip(np.ceil((top - z_bottom) / voxel_m - 1e-9), 0, nz).astype(np.int64)
    # Clearance: a voxel is occupied when its centre lies below what the solid around demands.
    structure = _clearance_structure(voxel_m, clearance_h_m, clearance_v_m)
    footprint = np.isfinite(structure)
    need_m = ndimage.grey_dilation(
        top, footprint=footprint, structure=np.where(footprint, structure, 0.0), mode="nearest"
    )
    centre0 = z_bottom + voxel_m / 2
    occ_k = np.clip(np.ceil((need_m - centre0) / voxel_m), 0, nz).astype(np.int64)
    occ_k = np.maximum(occ_k, solid_k)
    ceiling_m = np.where(holes, -np.inf, gmin + ceiling_agl_m)
    # Occupied above the ceiling: voxel top above ceiling -> k > (ceiling - z_bottom)/v - 1.
    ceil_k = np.clip(np.floor((ceiling_m - z_bottom) / voxel_m + 1e-9), 0, nz).astype(np.int64)
    solid = np.empty((nx, ny, nz), dtype=np.bool_)
    occupied = np.empty((nx, ny, nz), dtype=np.bool_)
    _fill(solid_k, occ_k, ceil_k, solid, occupied)
    log.info(
        "voxel grid %d x %d x %d at %.2f m: %.1f%% occupied",
        nx,
        ny,
        nz,
        voxel_m,
        100.0 * occ_k.sum() / (nx * ny * nz),
    )
    return VoxelGrid(
        origin_enu=origin,
        voxel_m=float(voxel_m),
        occupied=occupied,
        solid=solid,
        clearance_h_m=float(clearance_h_m),
        clearance_v_m=float(clearance_v_m),
        ceiling_agl_m=float(ceiling_agl_m),
    )
