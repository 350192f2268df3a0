from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from planner.errors import InputFileError, ObstacleError
from planner.geo import GeoOrigin
from planner.obstacles import read_obstacles

ORIGIN = GeoOrigin(lat_deg=53.2681, lon_deg=-0.5244, alt_m=0.0)


def test_riseholme_mid_row_lines(data_dir: Path) -> None:
    path = data_dir / "riseholme_mid_row_lines.geojson"
    with pytest.raises(ObstacleError, match="feature 0: no height_m"):
        read_obstacles(path, ORIGIN)  # kind "mid_row_line" has no typical height
    obstacles = read_obstacles(path, ORIGIN, default_height_m=1.8)
    assert len(obstacles) == 9
    lengths = [np.linalg.norm(np.diff(o.line_enu, axis=0), axis=1).sum() for o in obstacles.items]
    assert all(15.0 < length < 40.0 for length in lengths)


def test_vineyard_rows_trees_and_shed(vineyard) -> None:
    from planner.terrain import load_dem

    terrain = load_dem(vineyard.dem, home_lat_lon=(vineyard.home_lat_deg, vineyard.home_lon_deg))
    obstacles = read_obstacles(vineyard.obstacles, terrain.origin)
    kinds = [o.kind for o in obstacles.items]
    assert kinds.count("row") == 17 and kinds.count("tree") == 2 and kinds.count("building") == 1
    shed = obstacles.items[kinds.index("building")]
    assert shed.flat_roof and shed.height_m == 4.0
    mask = shed.footprint_mask(terrain.x_m, terrain.y_m)
    assert mask.sum() * terrain.cell_m**2 == pytest.approx(35.0, rel=0.15)  # 7 m x 5 m
    row = obstacles.items[0]
    cx = row.line_enu.mean(axis=0)
    assert row.distance_to(cx) == 0.0
    assert row.distance_to(cx + np.array([0.0, 1.4])) == pytest.approx(1.0, abs=0.05)


def _write(tmp_path: Path, features: list[dict]) -> Path:
    path = tmp_path / "obs.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    return path


def test_feature_without_geometry_is_named(tmp_path: Path) -> None:
    path = _write(tmp_path, [{"type": "Feature", "properties": {"name": "barn"}, "geometry": None}])
    with pytest.raises(ObstacleError, match="barn has no geometry"):
        read_obstacles(path, ORIGIN)


def test_building_without_height(tmp_path: Path) -> None:
    ring = [[-0.5244, 53.2681], [-0.5243, 53.2681], [-0.5243, 53.2682], [-0.5244, 53.2681]]
    path = _write(
        tmp_path,
        [
            {
                "type": "Feature",
                "properties": {"kind": "building", "name": "b"},
                "geometry": {"type": "Polygon", "coordinates": [ring]},
            }
        ],
    )
    with pytest.raises(ObstacleError, match="no height_m"):
        read_obstacles(path, ORIGIN)


def test_not_json(tmp_path: Path) -> None:
    path = tmp_path / "x.geojson"
    path.write_text("{oops")
    with pytest.raises(InputFileError, match="not JSON"):
        read_obstacles(path, ORIGIN)
