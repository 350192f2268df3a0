"""The terminal map raster (pure): glyph counts, framing, aspect, north up, shading."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.tui.map_raster import (
    CELL_ASPECT,
    DRONE_BASE,
    FG_OBSTACLE,
    HOME_GLYPH,
    OBSTACLE_GLYPH,
    REFILL_GLYPH,
    ROUTE_GLYPH,
    TARGET_GLYPH,
    MapLayers,
    rasterize,
    shade_rgb,
)
from planner.geo import GeoOrigin
from planner.obstacles import Obstacle, Obstacles
from planner.terrain import Terrain


def _terrain(heights: np.ndarray | None = None, cell_m: float = 1.0) -> Terrain:
    z = np.zeros((121, 121)) if heights is None else heights
    return Terrain(
        origin=GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=200.0),
        x0_m=-60.0,
        y0_m=-60.0,
        cell_m=cell_m,
        heights_m=z,
    )


def _grid_targets(n: int, spacing_m: float) -> np.ndarray:
    rng = np.random.default_rng(3)
    k = int(np.ceil(np.sqrt(n)))
    xy = np.array([(i * spacing_m, j * spacing_m) for i in range(k) for j in range(k)])[:n]
    return xy - xy.mean(axis=0) + rng.uniform(-0.5, 0.5, size=(1, 2))


@pytest.mark.parametrize(("cols", "rows"), [(80, 30), (120, 45), (57, 19)])
def test_every_separated_target_gets_one_glyph(cols: int, rows: int) -> None:
    targets = _grid_targets(17, spacing_m=12.0)
    raster = rasterize(MapLayers(terrain=_terrain(), targets_xy=targets), cols, rows)
    assert raster.glyph.shape == (rows, cols)
    assert raster.count(TARGET_GLYPH) == 17
    assert raster.count(HOME_GLYPH) == 1
    proj = raster.projection
    assert proj.row_m == pytest.approx(CELL_ASPECT * proj.col_m)
    r, c = proj.cell_of(targets)
    assert ((r >= 0) & (r < rows) & (c >= 0) & (c < cols)).all()


def test_north_is_up_and_east_is_right() -> None:
    targets = np.array([[0.0, 20.0], [0.0, -20.0], [20.0, 0.0]])
    raster = rasterize(MapLayers(terrain=_terrain(), targets_xy=targets), 60, 30)
    r, c = raster.projection.cell_of(targets)
    assert r[0] < r[1]  # the northern target is drawn higher
    assert c[2] > c[0]  # the eastern one further right


def test_route_obstacles_and_depots_are_drawn_under_targets() -> None:
    targets = np.array([[-10.0, 10.0], [10.0, 10.0]])
    track = np.array([[0.0, 0.0], [-10.0, 10.0], [10.0, 10.0], [0.0, 0.0]])
    track2 = np.array([[0.0, 0.0], [0.0, -15.0], [0.0, 0.0]])
    wall = Obstacle(kind="wall", name="w", height_m=2.0, line_enu=np.array([[-15.0, 5.0],
                    [15.0, 5.0]]), width_m=0.3)  # fmt: skip
    layers = MapLayers(
        terrain=_terrain(), targets_xy=targets, obstacles=Obstacles(items=(wall,)),
        depots_xy=np.array([[0.0, 0.0], [12.0, -12.0]]), tracks=((1, track), (2, track2)),
    )  # fmt: skip
    raster = rasterize(layers, 80, 30)
    assert raster.count(TARGET_GLYPH) == 2
    assert raster.count(REFILL_GLYPH) == 1 and raster.count(HOME_GLYPH) == 1
    route = raster.glyph == ROUTE_GLYPH
    assert route.sum() > 20
    assert set(np.unique(raster.fg[route])) == {DRONE_BASE, DRONE_BASE + 1}
    wall_cells = raster.glyph == OBSTACLE_GLYPH
    assert wall_cells.sum() > 10 and (raster.fg[wall_cells] == FG_OBSTACLE).all()
    # the wall row is one line of cells between the home and the targets
    rows_hit = np.unique(np.nonzero(wall_cells)[0])
    r_home, _ = raster.projection.cell_of(np.zeros(2))
    r_target, _ = raster.projection.cell_of(targets[0])
    assert all(r_target < r < r_home for r in rows_hit)


def test_shading_lights_north_west_slopes_and_greys_holes() -> None:
    y = np.linspace(-1.0, 1.0, 40)[:, None] * np.ones((1, 40))
    # row 0 is north: a ridge rising to the middle row faces north on top, south below it
    ridge = 10.0 * (1.0 - np.abs(y))
    rgb = shade_rgb(ridge, 1.0, 1.0).astype(float).sum(axis=-1)
    north_face, south_face = rgb[5, 20], rgb[34, 20]
    assert north_face > south_face
    holes = ridge.copy()
    holes[0, 0] = np.nan
    grey = shade_rgb(holes, 1.0, 1.0)[0, 0]
    assert grey.tolist() == [40, 40, 40]
    assert shade_rgb(np.full((3, 3), np.nan), 1.0, 1.0).max() == 40


def test_map_fits_into_one_cell() -> None:
    raster = rasterize(MapLayers(terrain=_terrain(), targets_xy=np.zeros((1, 2))), 1, 1)
    assert raster.glyph.shape == (1, 1) and raster.count(TARGET_GLYPH) == 1


def test_zoom_and_centre() -> None:
    from gcs.tui.map_raster import View

    targets = _grid_targets(9, spacing_m=10.0)
    layers = MapLayers(terrain=_terrain(), targets_xy=targets)
    whole = rasterize(layers, 80, 30)
    zoomed = rasterize(layers, 80, 30, View(zoom=4.0, centre_xy=(15.0, -5.0)))
    assert zoomed.projection.col_m == pytest.approx(whole.projection.col_m / 4.0)
    row, col = zoomed.projection.cell_of(np.array([15.0, -5.0]))
    assert abs(int(row) - 15) <= 1 and abs(int(col) - 40) <= 1
    # at 4x most targets fall outside the window and are not drawn (no wrap-around, no crash)
    assert 0 <= zoomed.count(TARGET_GLYPH) < 9
    with pytest.raises(ValueError, match="zoom"):
        View(zoom=0.0)
