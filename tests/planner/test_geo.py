from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.errors import PlanningError
from planner.geo import GeoOrigin, enu_to_geodetic, enu_to_ned, geodetic_to_enu, ned_to_enu

lat = st.floats(-80.0, 80.0)
lon = st.floats(-179.0, 179.0)
offset = st.floats(-10_000.0, 10_000.0)


@settings(max_examples=200, deadline=None)
@given(lat, lon, st.floats(-400.0, 4000.0), offset, offset, st.floats(-500.0, 500.0))
def test_enu_round_trip_better_than_a_millimetre(la, lo, h, e, n, u) -> None:
    origin = GeoOrigin(lat_deg=la, lon_deg=lo, alt_m=h)
    enu = np.array([e, n, u])
    back = geodetic_to_enu(origin, *enu_to_geodetic(origin, enu))
    assert np.linalg.norm(back - enu) < 1e-3


def test_known_distances() -> None:
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)
    # One arc-minute of latitude is ~1852 m (the nautical mile, 1849.9 m at 44.6 N on WGS84).
    north = geodetic_to_enu(origin, 44.6 + 1 / 60, 7.9, 200.0)
    assert north[1] == pytest.approx(1852.0, abs=5.0)
    assert abs(north[0]) < 1e-6
    # The tangent plane rises above the ellipsoid: a point on it 10 km away sits ~7.8 m lower.
    far = geodetic_to_enu(origin, 44.6 + 10_000 / 111_130, 7.9, 200.0)
    assert far[2] == pytest.approx(-7.85, abs=0.1)


def test_vectorised_shapes() -> None:
    origin = GeoOrigin(lat_deg=53.268, lon_deg=-0.5244, alt_m=0.0)
    lat_g, lon_g = np.meshgrid(np.linspace(53.26, 53.27, 4), np.linspace(-0.53, -0.52, 5))
    enu = geodetic_to_enu(origin, lat_g, lon_g, 10.0)
    assert enu.shape == (5, 4, 3)
    la, lo, al = enu_to_geodetic(origin, enu)
    assert la.shape == (5, 4)
    np.testing.assert_allclose(la, lat_g, atol=1e-10)
    np.testing.assert_allclose(al, 10.0, atol=1e-6)


def test_ned_is_enu_swapped() -> None:
    enu = np.array([[1.0, 2.0, 3.0]])
    np.testing.assert_array_equal(enu_to_ned(enu), [[2.0, 1.0, -3.0]])
    np.testing.assert_array_equal(ned_to_enu(enu_to_ned(enu)), enu)


@pytest.mark.parametrize(
    "bad", [dict(lat_deg=95.0, lon_deg=0.0), dict(lat_deg=float("nan"), lon_deg=0.0)]
)
def test_bad_origin(bad: dict[str, float]) -> None:
    with pytest.raises(PlanningError):
        GeoOrigin(**bad)


def test_numpy_scalars_in_the_origin_give_the_same_frame() -> None:
    plain = GeoOrigin(lat_deg=51.5, lon_deg=-0.1, alt_m=20.0)
    numpy = GeoOrigin(lat_deg=np.float64(51.5), lon_deg=np.float64(-0.1), alt_m=np.float32(20.0))
    p = geodetic_to_enu(plain, 51.501, -0.099, 25.0)
    np.testing.assert_allclose(geodetic_to_enu(numpy, 51.501, -0.099, 25.0), p, atol=1e-9)
    assert type(numpy.lat_deg) is float
