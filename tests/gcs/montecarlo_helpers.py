"""A tiny mission over flat terrain for the Monte-Carlo tests (a run flies ~50 s in ~0.1 s)."""

from __future__ import annotations

import numpy as np

from gcs.mission.items import Mission, MissionItem
from gcs.validate.judge import ValidationLimits
from gcs.validate.montecarlo_flight import FastProblem
from planner.geo import GeoOrigin, enu_to_geodetic
from planner.terrain import Terrain

HOME = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)


def tiny_mission(hold_s: float = 1.0) -> Mission:
    def at(x: float, y: float) -> tuple[float, float]:
        lat, lon, _ = enu_to_geodetic(HOME, np.array([x, y, 0.0]))
        return float(lat), float(lon)

    items = [
        MissionItem.takeoff(3.0),
        MissionItem.waypoint(*at(15.0, 0.0), 3.0),
        MissionItem.sprayer(True),
        MissionItem.waypoint(*at(15.0, 10.0), 3.0, hold_s=hold_s),
        MissionItem.sprayer(False),
        MissionItem.waypoint(*at(0.0, 10.0), 3.0),
        MissionItem.return_to_launch(),
    ]
    return Mission(items=tuple(items), home_lat_deg=HOME.lat_deg, home_lon_deg=HOME.lon_deg,
                   home_alt_m=HOME.alt_m)  # fmt: skip


def flat_terrain() -> Terrain:
    return Terrain(origin=HOME, x0_m=-60.0, y0_m=-60.0, cell_m=1.0,
                   heights_m=np.zeros((121, 121)))  # fmt: skip


def tiny_problem(limits: ValidationLimits | None = None, hold_s: float = 1.0) -> FastProblem:
    return FastProblem(mission=tiny_mission(hold_s), terrain=flat_terrain(),
                       limits=limits or ValidationLimits())  # fmt: skip


def refill_mission() -> Mission:
    """Takeoff, a waypoint, a refill landing (NAV_LAND then NAV_TAKEOFF), a waypoint, RTL."""

    def at(x: float, y: float) -> tuple[float, float]:
        lat, lon, _ = enu_to_geodetic(HOME, np.array([x, y, 0.0]))
        return float(lat), float(lon)

    items = [
        MissionItem.takeoff(3.0),
        MissionItem.waypoint(*at(15.0, 0.0), 3.0),
        MissionItem.land(*at(15.0, 10.0)),
        MissionItem.takeoff(3.0),
        MissionItem.waypoint(*at(0.0, 10.0), 3.0),
        MissionItem.return_to_launch(),
    ]
    return Mission(items=tuple(items), home_lat_deg=HOME.lat_deg, home_lon_deg=HOME.lon_deg,
                   home_alt_m=HOME.alt_m)  # fmt: skip
