"""Lanes as few mission items as the terrain allows: terrain_following_points keeps the height
above the ground within a tolerance of the spray height between the points it keeps."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.coverage_plan import terrain_following_points
from planner.terrain import Terrain, load_dem
from planner.vineyard import write_grid_field, write_vineyard


@pytest.fixture(scope="module")
def grid_terrain(tmp_path_factory: pytest.TempPathFactory) -> Terrain:
    files = write_grid_field(tmp_path_factory.mktemp("grid"))
    return load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))


@pytest.fixture(scope="module")
def hill_terrain(tmp_path_factory: pytest.TempPathFactory) -> Terrain:
    files = write_vineyard(tmp_path_factory.mktemp("hill"), n_targets=5, seed=1)
    return load_dem(files.dem, home_lat_lon=(files.home_lat_deg, files.home_lon_deg))


def lane(terrain: Terrain, a: tuple[float, float], b: tuple[float, float], h: float) -> np.ndarray:
    xy = np.asarray(a) + np.linspace(0.0, 1.0, 41)[:, None] * (np.asarray(b) - np.asarray(a))
    return np.column_stack([xy, terrain.height_at(xy) + h])


def worst_agl_error(terrain: Terrain, points: np.ndarray, h: float) -> float:
    t = np.linspace(0.0, 1.0, 200)[:, None]
    dense = np.vstack([a + t * (b - a) for a, b in itertools.pairwise(points)])
    return float(np.abs(dense[:, 2] - terrain.height_at(dense[:, :2]) - h).max())


@pytest.mark.parametrize("tolerance_m", [0.2, 0.5, 1.0])
def test_kept_points_hold_the_height_within_the_tolerance(hill_terrain, tolerance_m) -> None:  # type: ignore[no-untyped-def]
    samples = lane(hill_terrain, (5.0, 0.0), (5.0, 60.0), 4.0)  # up the hillside
    kept = terrain_following_points(hill_terrain, samples, 4.0, tolerance_m, 0.5)
    assert np.array_equal(kept[0], samples[0]) and np.array_equal(kept[-1], samples[-1])
    assert 2 <= len(kept) < len(samples)
    assert worst_agl_error(hill_terrain, kept, 4.0) <= tolerance_m + 1e-9
    # a tighter tolerance needs at least as many points
    if tolerance_m < 1.0:
        looser = terrain_following_points(hill_terrain, samples, 4.0, 1.0, 0.5)
        assert len(looser) <= len(kept)


def test_a_gentle_slope_is_one_segment(grid_terrain) -> None:  # type: ignore[no-untyped-def]
    samples = lane(grid_terrain, (0.0, 10.0), (0.0, 40.0), 4.0)  # across the sine, along the slope
    kept = terrain_following_points(grid_terrain, samples, 4.0, 0.5, 0.5)
    assert len(kept) == 2
    assert worst_agl_error(grid_terrain, kept, 4.0) <= 0.5


def test_checked_between_samples_not_only_at_them(grid_terrain) -> None:  # type: ignore[no-untyped-def]
    # two samples 56 m apart over the sine ridge: the chord dips far below the spray height
    # between them, which only a check along the chord (not at the samples) sees
    ends = lane(grid_terrain, (2.0, 20.0), (58.0, 20.0), 4.0)[[0, -1]]
    samples = lane(grid_terrain, (2.0, 20.0), (58.0, 20.0), 4.0)
    assert worst_agl_error(grid_terrain, ends, 4.0) > 0.5
    kept = terrain_following_points(grid_terrain, samples, 4.0, 0.5, 0.5)
    assert len(kept) > 2
    assert worst_agl_error(grid_terrain, kept, 4.0) <= 0.5 + 1e-9
