"""VoxelGrid: the 3-D occupancy grid the path planners search, built from Terrain and obstacles.

Everything solid here stands on the ground (terrain, vine rows, buildings, trees, poles, walls),
so the solid set is a height field: per (x, y) column, the voxels below a top. The safety
clearance is an ellipsoid (horizontal radius clearance_h_m, vertical clearance_v_m) around every
solid voxel; grown around a height field it is again a height field, computed exactly with a
2-D grey dilation (scipy.ndimage) with a non-flat structuring element, never a 3-D float array.

Conservative by construction:
* a voxel is solid when any part of its box is below the ground: the ground of a column is the
  maximum of the bilinear DEM over a sub-sampled lattice covering the column's square;
* an obstacle covers every column whose square comes within reach of its footprint
  (footprint_mask padded by half the column diagonal);
* a voxel is occupied when its box comes closer to a solid voxel's box than the clearance
  ellipsoid, so any point of a free voxel keeps the clearance from the solid voxels;
* a ceiling at ceiling_agl_m above the lowest ground of the column is occupied (not solid);
* DEM holes and cells beyond the DEM are solid to the top.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from numba import njit
from scipy import ndimage

from planner.errors import PathError, TerrainError
from planner.geo import FloatArray
from planner.obstacles import Obstacles
from planner.terrain import Terrain

log = logging.getLogger(__name__)

BoolArray = npt.NDArray[np.bool_]
IntArray = npt.NDArray[np.int64]
MAX_CELLS = 200_000_000  # 200 MB per bool grid; two grids are kept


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
        return np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)

    def is_free(self, p_enu: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """(...) True where the ENU points (..., 3) are inside the grid and not occupied."""
        idx = self.index_of(p_enu)
        inside = np.all((idx >= 0) & (idx < np.array(self.shape)), axis=-1)
        safe = np.where(inside[..., None], idx, 0)
        return inside & ~self.occupied[safe[..., 0], safe[..., 1], safe[..., 2]]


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


def _column_ground_max(
    terrain: Terrain, xc: FloatArray, yc: FloatArray, voxel_m: float
) -> tuple[FloatArray, FloatArray]:
    """(nx, ny) max and min ground over each column's square (NaN where any sample is a hole).

    The square of every column is sampled on a lattice no coarser than the DEM cells, corners
    and edges included, so the bilinear surface cannot peak unseen between two samples by more
    than the DEM's own curvature within a cell.
    """
    sub = max(1, math.ceil(voxel_m / terrain.cell_m))
    step = voxel_m / sub
    nx, ny = xc.size, yc.size
    xs = xc[0] - voxel_m / 2 + step * np.arange(nx * sub + 1)
    gmax = np.empty((nx, ny))
    gmin = np.empty((nx, ny))
    band = max(1, 4_000_000 // (xs.size * (sub + 1)))  # bound the lattice memory
    for j0 in range(0, ny, band):
        j1 = min(ny, j0 + band)
        ys = yc[j0] - voxel_m / 2 + step * np.arange((j1 - j0) * sub + 1)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        h = terrain.height_at(np.stack([gx, gy], axis=-1))  # (xs.size, ys.size)
        hi = np.full((nx, j1 - j0), -np.inf)
        lo = np.full((nx, j1 - j0), np.inf)
        for oi in range(sub + 1):
            for oj in range(sub + 1):
                part = h[oi : oi + nx * sub : sub, oj : oj + (j1 - j0) * sub : sub]
                hi = np.maximum(hi, part)  # NaN propagates: a hole makes the column unknown
                lo = np.minimum(lo, part)
        gmax[:, j0:j1] = hi
        gmin[:, j0:j1] = lo
    return gmax, gmin


def _clearance_structure(voxel_m: float, ch_m: float, cv_m: float) -> npt.NDArray[np.float64]:
    """Per horizontal voxel offset, how many voxels above a solid top the clearance reaches.

    The gap between two voxel boxes offset by (di, dj, dk) is max(0, |d| - 1) voxels per axis;
    a box is too close when (gap_h / ch)^2 + (gap_v / cv)^2 < 1. -inf marks offsets out of reach.
    """
    r = math.ceil(ch_m / voxel_m) + 1 if ch_m > 0 else 0
    d = np.arange(-r, r + 1)
    gap = np.maximum(np.abs(d) - 1, 0) * voxel_m
    gap_h = np.hypot(gap[:, None], gap[None, :])
    if ch_m > 0:
        inside = gap_h < ch_m
        frac = np.sqrt(np.clip(1.0 - (gap_h / ch_m) ** 2, 0.0, 1.0))
    else:
        inside = gap_h == 0.0  # the 3 x 3 neighbours: their boxes share a face or an edge
        frac = np.ones(gap_h.shape)
    if ch_m == 0 and cv_m == 0:
        return np.where(
            inside & (gap_h == 0) & (np.abs(d)[:, None] + np.abs(d)[None, :] == 0), 0.0, -np.inf
        )
    # The box level with the solid top (vertical gap 0) is too close whenever the horizontal
    # gap is inside the ellipse; above it, cv * frac metres of vertical gap are needed.
    reach = np.maximum(1.0, np.ceil(cv_m * frac / voxel_m - 1e-9))
    return np.where(inside, reach, -np.inf)


def voxelize(
    terrain: Terrain,
    obstacles: Obstacles | None = None,
    *,
    voxel_m: float = 0.5,
    clearance_h_m: float = 1.0,
    clearance_v_m: float = 1.0,
    ceiling_agl_m: float = 120.0,
    area_enu: tuple[float, float, float, float] | None = None,
    top_m: float | None = None,
) -> VoxelGrid:
    """Build the occupancy grid over area_enu (xmin, ymin, xmax, ymax; default the DEM bounds).

    top_m: the highest ENU altitude the plan needs; the grid reaches a few metres above it
    (default: the highest ground plus the tallest obstacle, the clearance and 10 m, at most the
    ceiling). Coarsens the voxels with a warning when the grid would exceed MAX_CELLS.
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
    heights = terrain.heights_m
    if not np.isfinite(heights).any():
        raise TerrainError("the terrain has no height data")
    ground_lo = float(np.nanmin(heights))
    ground_hi = float(np.nanmax(heights))
    tallest = max((o.height_m for o in items), default=0.0)
    if top_m is None:
        top_m = ground_hi + min(ceiling_agl_m, tallest + clearance_v_m + 10.0)
    top_m = max(top_m + 3.0, ground_hi + clearance_v_m + 2 * voxel_m)
    while True:
        nx = max(1, math.ceil((xmax - xmin) / voxel_m))
        ny = max(1, math.ceil((ymax - ymin) / voxel_m))
        z_bottom = math.floor(ground_lo / voxel_m) * voxel_m - voxel_m
        nz = max(2, math.ceil((top_m - z_bottom) / voxel_m))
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
    gmax, gmin = _column_ground_max(terrain, xc, yc, voxel_m)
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
    solid_k = np.clip(np.ceil((top - z_bottom) / voxel_m - 1e-9), 0, nz).astype(np.int64)
    structure = _clearance_structure(voxel_m, clearance_h_m, clearance_v_m)
    footprint = np.isfinite(structure)
    grown = ndimage.grey_dilation(
        solid_k.astype(np.float64),
        footprint=footprint,
        structure=np.where(footprint, structure, 0.0),
        mode="nearest",
    )
    occ_k = np.clip(np.maximum(grown, solid_k), 0, nz).astype(np.int64)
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
