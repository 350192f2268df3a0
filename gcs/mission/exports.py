"""Exports of a mission for GIS tools and Google Earth: GeoJSON and KML.

The route is the chain of positioned NAV items (take-off, waypoints, loiters, land) from home
and back to home when the mission ends with RTL; targets are Points. Coordinates are
(lon, lat[, alt]) as RFC 7946 and KML want them. Altitudes are AMSL when every route point's
can be known: frame 0 as is, frame 3 + home AMSL, frame 10 + ground AMSL from
`ground_amsl_at(lat, lon)` when given; otherwise the route is written in 2-D (KML
clampToGround) and each vertex's own altitude and frame are kept in the properties.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol
from xml.sax.saxutils import escape

import numpy as np

from gcs.errors import MissionError
from gcs.mission.files import write_atomic
from gcs.mission.items import MavCmd, MavFrame, Mission, MissionItem

__all__ = [
    "ExportTarget",
    "TargetsLike",
    "mission_geojson",
    "mission_kml",
    "route_points",
    "spray_points",
    "write_geojson",
    "write_kml",
]

GroundAmslAt = Callable[[float, float], float]

_ROUTE_COMMANDS = {
    MavCmd.NAV_WAYPOINT,
    MavCmd.NAV_LOITER_UNLIM,
    MavCmd.NAV_LOITER_TURNS,
    MavCmd.NAV_LOITER_TIME,
    MavCmd.NAV_LAND,
    MavCmd.NAV_TAKEOFF,
    MavCmd.NAV_SPLINE_WAYPOINT,
}
_SPRAY_ON = {
    MavCmd.DO_SPRAYER: lambda i: i.param1 >= 0.5,
    MavCmd.DO_SET_RELAY: lambda i: i.param2 >= 0.5,
    MavCmd.DO_SET_SERVO: lambda i: i.param2 >= 1500.0,
}


class TargetsLike(Protocol):
    """What planner.targets.Targets/TargetSet offer: ids, lat_deg (n,), lon_deg (n,)."""

    @property
    def ids(self) -> tuple[str, ...]: ...
    @property
    def lat_deg(self) -> Any: ...
    @property
    def lon_deg(self) -> Any: ...


@dataclass(frozen=True, slots=True, kw_only=True)
class ExportTarget:
    """One target point for the exports (dose in litres, NaN when unknown)."""

    target_id: str
    lat_deg: float
    lon_deg: float
    dose_l: float = math.nan

    def __post_init__(self) -> None:
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise MissionError(f"target {self.target_id}: {self.lat_deg}, {self.lon_deg} invalid")


def _as_targets(targets: TargetsLike | Sequence[ExportTarget] | None) -> list[ExportTarget]:
    if targets is None:
        return []
    if isinstance(targets, Sequence):
        return list(targets)
    dose = getattr(targets, "dose_l", None)
    lat = np.asarray(targets.lat_deg, dtype=np.float64)
    lon = np.asarray(targets.lon_deg, dtype=np.float64)
    doses = np.full(len(lat), np.nan) if dose is None else np.asarray(dose, dtype=np.float64)
    return [
        ExportTarget(target_id=str(i), lat_deg=float(a), lon_deg=float(b), dose_l=float(d))
        for i, a, b, d in zip(targets.ids, lat, lon, doses, strict=True)
    ]


@dataclass(frozen=True, slots=True, kw_only=True)
class RoutePoint:
    """A route vertex: position, altitude in its frame and AMSL (NaN when unknown)."""

    seq: int  # index in Mission.items, -1 for home
    command: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    frame: int
    amsl_m: float


def _amsl(item: MissionItem, home_amsl_m: float, ground: GroundAmslAt | None) -> float:
    if item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
        return item.alt_m
    if item.frame in (MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT):
        return item.alt_m + home_amsl_m
    if item.frame in (MavFrame.GLOBAL_TERRAIN_ALT, MavFrame.GLOBAL_TERRAIN_ALT_INT) and ground:
        return item.alt_m + float(ground(item.lat_deg, item.lon_deg))
    return math.nan


def route_points(
    mission: Mission, *, ground_amsl_at: GroundAmslAt | None = None
) -> list[RoutePoint]:
    """Home, every positioned NAV item in order, and home again if the mission ends in RTL."""
    home = RoutePoint(
        seq=-1,
        command=MavCmd.NAV_WAYPOINT,
        lat_deg=mission.home_lat_deg,
        lon_deg=mission.home_lon_deg,
        alt_m=mission.home_alt_m,
        frame=MavFrame.GLOBAL,
        amsl_m=mission.home_alt_m,
    )
    points = [home]
    for k, item in enumerate(mission.items):
        if item.command in _ROUTE_COMMANDS and item.has_position:
            if item.lat_deg == 0.0 and item.lon_deg == 0.0:
                continue  # "here" placeholders (e.g. take-off at the current position)
            points.append(
                RoutePoint(
                    seq=k,
                    command=item.command,
                    lat_deg=item.lat_deg,
                    lon_deg=item.lon_deg,
                    alt_m=item.alt_m,
                    frame=item.frame,
                    amsl_m=_amsl(item, mission.home_alt_m, ground_amsl_at),
                )
            )
    if mission.items and mission.items[-1].command == MavCmd.NAV_RETURN_TO_LAUNCH:
        points.append(home)
    return points


def spray_points(
    mission: Mission, *, ground_amsl_at: GroundAmslAt | None = None
) -> list[RoutePoint]:
    """The positioned NAV item before each spray-ON item: where the pump is switched on."""
    points = route_points(mission, ground_amsl_at=ground_amsl_at)
    by_seq = {p.seq: p for p in points}
    out: list[RoutePoint] = []
    last: RoutePoint | None = None
    for k, item in enumerate(mission.items):
        if k in by_seq:
            last = by_seq[k]
        check = _SPRAY_ON.get(item.command)  # type: ignore[call-overload]
        if check is not None and check(item) and last is not None:
            out.append(last)
    return out


def _coords(points: Sequence[RoutePoint]) -> tuple[list[list[float]], bool]:
    with_alt = all(math.isfinite(p.amsl_m) for p in points)
    if with_alt:
        return [[p.lon_deg, p.lat_deg, p.amsl_m] for p in points], True
    return [[p.lon_deg, p.lat_deg] for p in points], False


def _nan_none(value: float) -> float | None:
    return None if math.isnan(value) else value


def mission_geojson(
    mission: Mission,
    *,
    targets: TargetsLike | Sequence[ExportTarget] | None = None,
    ground_amsl_at: GroundAmslAt | None = None,
    name: str = "spray mission",
) -> dict[str, Any]:
    """A FeatureCollection: the route LineString, the spray points and the targets as Points."""
    points = route_points(mission, ground_amsl_at=ground_amsl_at)
    coords, with_alt = _coords(points)
    features: list[dict[str, Any]] = [
        {
            "type": "Feature",
            "geometry": {"type": "LineString", "coordinates": coords},
            "properties": {
                "kind": "route",
                "name": name,
                "altitude": "amsl" if with_alt else "none",
                "frames": [p.frame for p in points],
                "altitudes_m": [_nan_none(p.alt_m) for p in points],
                "commands": [p.command for p in points],
            },
        }
    ]
    for k, p in enumerate(spray_points(mission, ground_amsl_at=ground_amsl_at)):
        geometry = [p.lon_deg, p.lat_deg] + ([p.amsl_m] if math.isfinite(p.amsl_m) else [])
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": geometry},
                "properties": {"kind": "spray", "order": k + 1, "item": p.seq},
            }
        )
    for t in _as_targets(targets):
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "Point", "coordinates": [t.lon_deg, t.lat_deg]},
                "properties": {"kind": "target", "id": t.target_id, "dose_l": _nan_none(t.dose_l)},
            }
        )
    return {"type": "FeatureCollection", "features": features}


def write_geojson(
    mission: Mission,
    path: str | os.PathLike[str],
    *,
    targets: TargetsLike | Sequence[ExportTarget] | None = None,
    ground_amsl_at: GroundAmslAt | None = None,
) -> Path:
    """Write `mission_geojson` to `path`, atomically."""
    doc = mission_geojson(mission, targets=targets, ground_amsl_at=ground_amsl_at)
    return write_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _kml_coords(coords: list[list[float]]) -> str:
    return " ".join(",".join(repr(float(v)) for v in c) for c in coords)


def _placemark(name: str, style: str, coords: list[float], mode: str) -> str:
    return (
        f"<Placemark><name>{escape(name)}</name><styleUrl>#{style}</styleUrl>"
        f"<Point><altitudeMode>{mode}</altitudeMode>"
        f"<coordinates>{_kml_coords([coords])}</coordinates></Point></Placemark>"
    )


def mission_kml(
    mission: Mission,
    *,
    targets: TargetsLike | Sequence[ExportTarget] | None = None,
    ground_amsl_at: GroundAmslAt | None = None,
    name: str = "spray mission",
) -> str:
    """A KML document: the route (absolute altitudes when known), spray points and targets."""
    points = route_points(mission, ground_amsl_at=ground_amsl_at)
    coords, with_alt = _coords(points)
    mode = "absolute" if with_alt else "clampToGround"
    parts = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<kml xmlns="http://www.opengis.net/kml/2.2"><Document>',
        f"<name>{escape(name)}</name>",
        '<Style id="route"><LineStyle><color>ff00a5ff</color><width>3</width></LineStyle></Style>',
        '<Style id="spray"><IconStyle><color>ff00ff00</color></IconStyle></Style>',
        '<Style id="target"><IconStyle><color>ff0000ff</color></IconStyle></Style>',
        f"<Placemark><name>route</name><styleUrl>#route</styleUrl><LineString>"
        f"<extrude>{1 if with_alt else 0}</extrude><altitudeMode>{mode}</altitudeMode>"
        f"<coordinates>{_kml_coords(coords)}</coordinates></LineString></Placemark>",
    ]
    for k, p in enumerate(spray_points(mission, ground_amsl_at=ground_amsl_at)):
        point = [p.lon_deg, p.lat_deg] + ([p.amsl_m] if math.isfinite(p.amsl_m) else [])
        point_mode = "absolute" if len(point) == 3 else "clampToGround"
        parts.append(_placemark(f"spray {k + 1}", "spray", point, point_mode))
    for t in _as_targets(targets):
        parts.append(_placemark(t.target_id, "target", [t.lon_deg, t.lat_deg], "clampToGround"))
    parts.append("</Document></kml>")
    return "\n".join(parts) + "\n"


def write_kml(
    mission: Mission,
    path: str | os.PathLike[str],
    *,
    targets: TargetsLike | Sequence[ExportTarget] | None = None,
    ground_amsl_at: GroundAmslAt | None = None,
) -> Path:
    """Write `mission_kml` to `path`, atomically."""
    return write_atomic(path, mission_kml(mission, targets=targets, ground_amsl_at=ground_amsl_at))
