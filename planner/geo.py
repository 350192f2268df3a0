"""Geodesy: a local East-North-Up frame anchored at a GeoOrigin, WGS84 geodetic <-> ENU <-> NED.

The conversions go through PROJ's exact geocentric pipeline (cart + topocentric), so a round
trip is exact to well under a millimetre anywhere within tens of kilometres of the origin.
Altitudes are treated as heights on the WGS84 ellipsoid; DEM heights are AMSL, and over a field
the geoid undulation is constant to centimetres, so relative heights are unaffected.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt
from pyproj import Transformer

from planner.errors import PlanningError

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True, kw_only=True)
class GeoOrigin:
    """The anchor of the local ENU frame: WGS84 latitude/longitude (degrees) and altitude (m)."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            value = float(getattr(self, name))  # numpy scalars would print as np.float64(...)
            object.__setattr__(self, name, value)
            if not math.isfinite(value):
                raise PlanningError(f"origin {name} is not a finite number: {value}")
        if not -90.0 < self.lat_deg < 90.0:
            raise PlanningError(f"origin latitude {self.lat_deg} is outside (-90, 90)")
        if not -180.0 <= self.lon_deg <= 360.0:
            raise PlanningError(f"origin longitude {self.lon_deg} is outside [-180, 360]")


@lru_cache(maxsize=64)
def _topocentric(origin: GeoOrigin) -> Transformer:
    pipeline = (
        "+proj=pipeline +step +proj=axisswap +order=2,1 +step +proj=unitconvert "
        "+xy_in=deg +xy_out=rad +step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lat_0={origin.lat_deg!r} "
        f"+lon_0={origin.lon_deg!r} +h_0={origin.alt_m!r}"
    )
    return Transformer.from_pipeline(pipeline)


def geodetic_to_enu(
    origin: GeoOrigin,
    lat_deg: npt.ArrayLike,
    lon_deg: npt.ArrayLike,
    alt_m: npt.ArrayLike = 0.0,
) -> FloatArray:
    """Geodetic (degrees, metres) -> ENU metres at `origin`; returns shape (..., 3)."""
    lat, lon, alt = np.broadcast_arrays(
        np.asarray(lat_deg, dtype=np.float64),
        np.asarray(lon_deg, dtype=np.float64),
        np.asarray(alt_m, dtype=np.float64),
    )
    e, n, u = _topocentric(origin).transform(lat.ravel(), lon.ravel(), alt.ravel())
    return np.stack([e, n, u], axis=-1).reshape((*lat.shape, 3))


def enu_to_geodetic(
    origin: GeoOrigin, enu: npt.ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ENU metres (..., 3) at `origin` -> (lat_deg, lon_deg, alt_m), each of shape (...)."""
    points = np.asarray(enu, dtype=np.float64)
    if points.shape[-1] != 3:
        raise PlanningError(f"ENU points must have 3 coordinates, got shape {points.shape}")
    flat = points.reshape(-1, 3)
    lat, lon, alt = _topocentric(origin).transform(
        flat[:, 0], flat[:, 1], flat[:, 2], direction="INVERSE"
    )
    shape = points.shape[:-1]
    return (
        np.asarray(lat).reshape(shape),
        np.asarray(lon).reshape(shape),
        np.asarray(alt).reshape(shape),
    )


def enu_to_ned(enu: npt.ArrayLike) -> FloatArray:
    """ENU (..., 3) -> NED (..., 3): swap east/north, negate up."""
    v = np.asarray(enu, dtype=np.float64)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_to_enu(ned: npt.ArrayLike) -> FloatArray:
    """NED (..., 3) -> ENU (..., 3); the same swap, its own inverse."""
    return enu_to_ned(ned)
