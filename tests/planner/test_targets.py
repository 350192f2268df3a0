from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from planner.errors import InputFileError, TargetError
from planner.geo import GeoOrigin
from planner.targets import locate_targets, read_targets
from planner.terrain import Terrain, load_dem


def _flat_terrain(lat: float, lon: float, half_m: float = 200.0) -> Terrain:
    n = int(2 * half_m) + 1
    return Terrain(
        origin=GeoOrigin(lat_deg=lat, lon_deg=lon, alt_m=10.0),
        x0_m=-half_m,
        y0_m=-half_m,
        cell_m=1.0,
        heights_m=np.zeros((n, n)),
        source="flat",
    )


def test_riseholme_vines_csv(data_dir: Path) -> None:
    targets = read_targets(data_dir / "riseholme_vineyard_lat_long_vines.csv")
    assert len(targets.ids) == 120
    assert targets.ids[0] == "ROW01VINE01"
    assert targets.lat_deg.min() == pytest.approx(53.26801692)
    assert targets.lon_deg.min() == pytest.approx(-0.5246099)
    located = locate_targets(targets, _flat_terrain(*targets.centre()), default_dose_l=0.2)
    spread = located.points_enu.max(axis=0) - located.points_enu.min(axis=0)
    # 10 rows of 12 vines in a block ~24 m x 18 m.
    assert 15.0 < spread[0] < 35.0 and 10.0 < spread[1] < 25.0
    np.testing.assert_allclose(located.dose_l, 0.2)
    # Neighbouring vines in a row stand 1-3 m apart.
    step = np.linalg.norm(np.diff(located.points_enu[:12, :2], axis=0), axis=1)
    assert (step > 0.5).all() and (step < 3.5).all()


def test_duplicated_ids_in_real_pole_file_are_named(data_dir: Path) -> None:
    # The Riseholme pole survey really lists ROW07POLE01 twice.
    with pytest.raises(TargetError, match="ROW07POLE01"):
        read_targets(data_dir / "riseholme_rtk_gps_poles.geojson")


def test_xy_csv_with_crs_and_doses(tmp_path: Path) -> None:
    path = tmp_path / "xy.csv"
    path.write_text(
        "# crs: EPSG:32632\nname,easting,northing,dose_l\na,421000,4939000,0.5\nb,421010,4939000,\n"
    )
    targets = read_targets(path)
    terrain = _flat_terrain(*targets.centre())
    located = locate_targets(targets, terrain, default_dose_l=0.1)
    assert np.linalg.norm(located.points_enu[0] - located.points_enu[1]) == pytest.approx(
        10.0, abs=0.01
    )  # UTM scale factor near the zone edge is within 1e-3
    np.testing.assert_allclose(located.dose_l, [0.5, 0.1])


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("a,b\n1,2\n", "latitude/longitude"),
        ("x,y\n1,2\n", "need a CRS"),
        ("lat,lon\n", "no target rows"),
        ("id,lat,lon,dose\nq,44.6,7.9,lots\n", "not a number"),
    ],
)
def test_bad_csv(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "t.csv"
    path.write_text(text)
    with pytest.raises(InputFileError, match=message) as info:
        read_targets(path)
    assert str(path) in str(info.value)


def test_nan_duplicate_and_outside_targets_are_named(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_text("id,lat,lon\nv1,44.6,7.9\nv2,nan,7.9\n")
    with pytest.raises(TargetError, match="v2"):
        read_targets(path)
    path.write_text("id,lat,lon\nv1,44.6,7.9\nv2,44.6,7.9\n")
    with pytest.raises(TargetError, match=r"v1=v2|v2=v1"):
        locate_targets(read_targets(path), _flat_terrain(44.6, 7.9))
    path.write_text("id,lat,lon\nv1,44.6,7.9\nfar,44.7,7.9\n")
    with pytest.raises(TargetError, match=r"outside the DEM.*far"):
        locate_targets(read_targets(path), _flat_terrain(44.6, 7.9))


def test_geojson_points_on_a_real_dem(vineyard) -> None:
    terrain = load_dem(vineyard.dem, home_lat_lon=(vineyard.home_lat_deg, vineyard.home_lon_deg))
    targets = locate_targets(read_targets(vineyard.targets), terrain)
    assert len(targets) == 30
    ground = terrain.height_at(targets.points_enu[:, :2])
    np.testing.assert_allclose(targets.points_enu[:, 2], ground)
