"""voxelize: terrain, obstacles, clearance and ceiling in the occupancy grid."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.voxels as voxels
from planner.errors import PathError
from planner.geo import GeoOrigin
from planner.obstacles import Obstacle, Obstacles
from planner.terrain import Terrain, load_dem
from planner.voxels import VoxelGrid, voxelize

DATA = Path(__file__).parents[1] / "data"
ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=250.0)


def terrain_from(fn, size_m: float = 40.0, cell_m: float = 1.0) -> Terrain:
    x = np.arange(0.0, size_m + 1e-9, cell_m)
    gx, gy = np.meshgrid(x, x)
    return Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=cell_m, heights_m=fn(gx, gy))


def first_free_centre(grid: VoxelGrid, i: int, j: int) -> float:
    """ENU up of the lowest free voxel centre of column (i, j)."""
    k = int(np.argmax(~grid.occupied[i, j]))
    assert not grid.occupied[i, j, k]
    return float(grid.centre_of([i, j, k])[2])


def solid_top(grid: VoxelGrid, i: int, j: int) -> float:
    """ENU up of the top face of the solid voxels of column (i, j)."""
    k = int(np.argmax(~grid.solid[i, j]))
    return float(grid.centre_of([i, j, k])[2] - grid.voxel_m / 2)


def test_index_round_trip_and_contains() -> None:
    grid = voxelize(terrain_from(lambda x, y: 0.0 * x), voxel_m=0.5)
    idx = np.array([[0, 0, 0], [3, 7, 2], [grid.shape[0] - 1, 1, 1]])
    centres = grid.centre_of(idx)
    assert np.array_equal(grid.index_of(centres), idx)
    assert np.array_equal(grid.index_of(centres + 0.24), idx)
    assert grid.contains(centres).all()
    assert not grid.contains(grid.centre_of([-1, 0, 0]))
    assert not grid.contains(grid.centre_of([0, 0, grid.shape[2]]))
    assert grid.occupied.flags.writeable is False
    z = first_free_centre(grid, 2, 2) + 0.3
    assert grid.sees([0.5, 0.5, z], [19.0, 15.0, z])
    assert not grid.sees([0.5, 0.5, z], [19.0, 15.0, -1.0])  # into the ground


def test_flat_ground_solid_and_clearance() -> None:
    grid = voxelize(
        terrain_from(lambda x, y: 0.0 * x + 10.2), voxel_m=0.5, clearance_h_m=1.0, clearance_v_m=1.5
    )
    nx, ny, _ = grid.shape
    for i, j in [(0, 0), (nx // 2, ny // 3), (nx - 1, ny - 1)]:
        # Solid: every voxel whose box reaches below the ground.
        assert solid_top(grid, i, j) >= 10.2
        assert solid_top(grid, i, j) - grid.voxel_m < 10.2
        # Free: the lowest free centre is at least the vertical clearance above the ground,
        # and not more than one voxel higher than needed.
        z = first_free_centre(grid, i, j)
        assert 10.2 + 1.5 <= z < 10.2 + 1.5 + grid.voxel_m + 1e-9


def test_sloped_ground_every_free_centre_keeps_the_clearance() -> None:
    def hill(x, y):
        return 5.0 * np.sin(x / 6.0) + 0.4 * y

    terrain = terrain_from(hill)
    ch, cv = 1.2, 1.0
    grid = voxelize(terrain, voxel_m=0.5, clearance_h_m=ch, clearance_v_m=cv)
    rng = np.random.default_rng(3)
    free = np.argwhere(~grid.occupied)
    pick = free[rng.choice(len(free), size=400, replace=False)]
    ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    for idx in pick:
        c = grid.centre_of(idx)
        for r in (0.0, 0.5 * ch, 0.9 * ch):
            ring = c[:2] + r * np.stack([np.cos(ang), np.sin(ang)], axis=-1)
            ground = terrain.height_at(ring)
            ok = np.isnan(ground) | (c[2] - ground >= cv * math.sqrt(1 - (r / ch) ** 2) - 1e-9)
            assert ok.all(), (idx, r)


def test_flat_roof_building_on_a_slope() -> None:
    terrain = terrain_from(lambda x, y: 0.5 * x)  # 0.5 m/m up to the east
    shed = Obstacle(
        kind="building",
        name="shed",
        height_m=3.0,
        flat_roof=True,
        polygon_enu=np.array([[10.0, 10.0], [16.0, 10.0], [16.0, 14.0], [10.0, 14.0]]),
    )
    grid = voxelize(
        terrain, Obstacles(items=(shed,)), voxel_m=0.5, clearance_h_m=0.0, clearance_v_m=0.0
    )
    roof = 0.5 * 16.0 + 3.0  # the highest ground under the footprint + height
    # Columns overlapping the footprint's edge reach up to one voxel further uphill.
    tops = []
    for x in (10.6, 13.1, 15.6):
        i, j, _ = grid.index_of([x, 12.0, 0.0])
        tops.append(solid_top(grid, i, j))
    assert len(set(tops)) == 1  # flat
    assert roof <= tops[0] < roof + 0.5 * grid.voxel_m + grid.voxel_m
    # Outside the footprint (and its half-diagonal pad) only the ground is solid.
    i, j, _ = grid.index_of([20.1, 12.0, 0.0])
    assert solid_top(grid, i, j) < 0.5 * 20.5 + grid.voxel_m


def test_thin_pole_is_not_lost_between_voxel_centres() -> None:
    terrain = terrain_from(lambda x, y: 0.0 * x)
    pole = Obstacle(
        kind="pole", name="p", height_m=4.0, point_enu=np.array([12.5, 12.5]), radius_m=0.05
    )  # exactly between four voxel centres at 0.5 m
    grid = voxelize(
        terrain, Obstacles(items=(pole,)), voxel_m=0.5, clearance_h_m=1.0, clearance_v_m=1.0
    )
    i, j, _ = grid.index_of([12.45, 12.45, 0.0])
    assert solid_top(grid, i, j) >= 4.0
    # The horizontal clearance: a centre 0.8 m from the pole at 3 m up is occupied ...
    assert not grid.is_free([12.5 + 0.8, 12.5, 3.0])
    # ... and one 2 m away is free.
    assert grid.is_free([12.5 + 2.0, 12.5, 3.0])


def test_vine_row_and_clearance_ellipsoid() -> None:
    terrain = terrain_from(lambda x, y: 0.0 * x)
    row = Obstacle(
        kind="row",
        name="r1",
        height_m=1.8,
        line_enu=np.array([[5.0, 20.0], [35.0, 20.0]]),
        width_m=0.8,
    )
    grid = voxelize(
        terrain, Obstacles(items=(row,)), voxel_m=0.25, clearance_h_m=1.0, clearance_v_m=1.0
    )
    assert not grid.is_free([20.0, 20.0, 2.6])  # 0.8 m over the canopy: too close
    assert grid.is_free([20.0, 20.0, 3.2])  # 1.4 m over it
    assert not grid.is_free([20.0, 20.9, 2.0])  # 0.5 m beside the row edge, below its top
    assert grid.is_free([20.0, 22.0, 1.5])  # 1.6 m beside the edge
    assert grid.is_free([40.0 - 1.0, 20.0, 1.5])  # past the row's end


def test_ceiling_is_occupied_but_not_solid() -> None:
    terrain = terrain_from(lambda x, y: 0.0 * x + 3.0)
    grid = voxelize(terrain, voxel_m=0.5, ceiling_agl_m=6.0, top_m=20.0)
    i, j = 4, 4
    col = grid.occupied[i, j]
    z = grid.centre_of(
        np.stack(
            [np.full(grid.shape[2], i), np.full(grid.shape[2], j), np.arange(grid.shape[2])], axis=1
        )
    )[:, 2]
    above = z + grid.voxel_m / 2 > 3.0 + 6.0
    assert col[above].all()
    assert not grid.solid[i, j][above].any()
    assert (~col[(z > 3.0 + 1.0 + 0.25) & ~above]).all()


def test_dem_hole_is_solid() -> None:
    h = np.zeros((21, 21))
    h[8:12, 8:12] = np.nan
    terrain = Terrain(origin=ORIGIN, x0_m=0.0, y0_m=0.0, cell_m=1.0, heights_m=h)
    grid = voxelize(terrain, voxel_m=0.5)
    i, j, _ = grid.index_of([9.8, 9.8, 0.0])
    assert grid.solid[i, j].all()
    assert grid.occupied[i, j].all()


def test_area_and_top() -> None:
    terrain = terrain_from(lambda x, y: 0.1 * x)
    grid = voxelize(terrain, voxel_m=1.0, area_enu=(5.0, 5.0, 15.0, 25.0), top_m=30.0)
    assert grid.shape[:2] == (10, 20)
    assert grid.centre_of([0, 0, 0])[0] == pytest.approx(5.5)
    top_centre = grid.centre_of([0, 0, grid.shape[2] - 1])[2]
    assert top_centre >= 30.0
    with pytest.raises(PathError):
        voxelize(terrain, voxel_m=-1.0)
    with pytest.raises(PathError):
        voxelize(terrain, area_enu=(5.0, 5.0, 5.0, 25.0))


def test_too_large_grid_coarsens_with_a_warning(monkeypatch, caplog) -> None:
    monkeypatch.setattr(voxels, "MAX_CELLS", 100_000)
    terrain = terrain_from(lambda x, y: 0.0 * x, size_m=60.0)
    with caplog.at_level(logging.WARNING, logger="planner.voxels"):
        grid = voxelize(terrain, voxel_m=0.25, top_m=10.0)
    assert grid.occupied.size <= 100_000
    assert grid.voxel_m > 0.25
    assert "coarsening" in caplog.text


def test_real_dem_free_centres_clear_of_the_ground() -> None:
    terrain = load_dem(DATA / "rio-rgbify_elev.tif")  # San Francisco hills, ~4.8 m cells
    area = (-150.0, -150.0, 150.0, 150.0)
    grid = voxelize(terrain, voxel_m=1.0, clearance_h_m=2.0, clearance_v_m=2.0, area_enu=area)
    free = np.argwhere(~grid.occupied)
    rng = np.random.default_rng(0)
    pick = free[rng.choice(len(free), size=2000, replace=False)]
    c = grid.centre_of(pick)
    assert (c[:, 2] - terrain.height_at(c[:, :2]) >= 2.0 - 1e-9).all()
    # And the lowest free voxel is never far above the required height (not over-conservative).
    i, j = grid.shape[0] // 2, grid.shape[1] // 2
    z = first_free_centre(grid, i, j)
    ground = float(terrain.height_at(grid.centre_of([i, j, 0])[:2]))
    assert z - ground < 2.0 + 2.0


@pytest.mark.slow
def test_500_m_field_at_half_a_metre_fits() -> None:
    terrain = terrain_from(lambda x, y: 3.0 * np.sin(x / 40.0) + 0.02 * y, size_m=500.0, cell_m=2.0)
    grid = voxelize(terrain, voxel_m=0.5, top_m=60.0)
    assert grid.voxel_m == 0.5
    assert grid.shape[0] == 1000 and grid.shape[1] == 1000


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    ch=st.floats(0.0, 2.0),
    cv=st.floats(0.0, 2.0),
    voxel=st.sampled_from([0.25, 0.5, 1.0]),
)
def test_free_centres_keep_the_clearance_from_everything(seed, ch, cv, voxel) -> None:
    """Independent check: at every sampled free voxel centre, nothing solid (ground or an
    obstacle top) lies inside the clearance ellipsoid."""
    rng = np.random.default_rng(seed)
    amp, kx, ky = rng.uniform(0, 4), rng.uniform(0.05, 0.4), rng.uniform(0.05, 0.4)
    terrain = terrain_from(lambda x, y: amp * np.sin(kx * x) * np.cos(ky * y) + 0.1 * x, 30.0)
    cx, cy = rng.uniform(5, 25, size=2)
    items = (
        Obstacle(
            kind="pole",
            name="p",
            height_m=float(rng.uniform(1, 5)),
            point_enu=np.array([cx, cy]),
            radius_m=float(rng.uniform(0.05, 1.0)),
        ),
        Obstacle(
            kind="building",
            name="b",
            height_m=float(rng.uniform(2, 6)),
            flat_roof=True,
            polygon_enu=np.array([[3.0, 3.0], [9.0, 3.0], [9.0, 8.0], [3.0, 8.0]]),
        ),
        Obstacle(
            kind="row",
            name="r",
            height_m=1.8,
            line_enu=np.array([[2.0, 20.0], [28.0, 24.0]]),
            width_m=0.8,
        ),
    )
    grid = voxelize(
        terrain,
        Obstacles(items=items),
        voxel_m=voxel,
        clearance_h_m=ch,
        clearance_v_m=cv,
        top_m=20.0,
    )
    free = np.argwhere(~grid.occupied)
    pick = free[rng.choice(len(free), size=min(300, len(free)), replace=False)]
    c = grid.centre_of(pick)  # (m, 3)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    radii = [0.0] if ch == 0 else [0.0, 0.3 * ch, 0.6 * ch, 0.95 * ch]
    roof_xy = np.stack(np.meshgrid(np.linspace(3, 9, 25), np.linspace(3, 8, 21)), -1)
    roof = float(terrain.height_at(roof_xy).max()) + items[1].height_m
    for r in radii:
        need = cv * math.sqrt(1 - (r / ch) ** 2) if ch > 0 else cv
        ring = c[:, None, :2] + r * np.stack([np.cos(ang), np.sin(ang)], -1)[None]
        ground = terrain.height_at(ring)
        top = ground.copy()
        for o in items:
            inside = o.distance_to(ring) <= 0.0
            o_top = roof if o.flat_roof else ground + o.height_m
            top = np.where(inside, np.maximum(top, o_top), top)
        margin = c[:, 2:3] - top - need
        assert np.all(np.isnan(margin) | (margin >= -1e-9)), (r, float(np.nanmin(margin)))
