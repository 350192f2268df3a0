"""Obstacles above the ground (vine rows, buildings, trees, poles, walls) in the local ENU frame.

Read from GeoJSON (or Shapefile, GeoPackage, KML/KMZ: planner.vector_io): Polygons (buildings,
walls, row blocks), LineStrings (vine rows, walls, with a width) and Points (trees, poles, with
a radius). Properties: `kind`, `height_m` (above the ground), optional `width_m` (lines),
`radius_m` (points), `name`. Vine rows, trees, poles and
walls default to typical heights; a building needs its height.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from planner.errors import ObstacleError
from planner.geo import FloatArray, GeoOrigin, geodetic_to_enu
from planner.geojson import feature_label, iter_parts, to_lon_lat
from planner.vector_io import load_features_any

log = logging.getLogger(__name__)

KINDS = ("row", "building", "tree", "pole", "wall", "other")
DEFAULT_HEIGHT_M = {"row": 1.8, "tree": 6.0, "pole": 2.5, "wall": 2.0}
DEFAULT_WIDTH_M = {"row": 0.8, "wall": 0.3}
DEFAULT_RADIUS_M = {"tree": 2.0, "pole": 0.15}
_KIND_ALIASES = {
    "vine_row": "row",
    "vines": "row",
    "house": "building",
    "shed": "building",
    "fence": "wall",
    "post": "pole",
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Obstacle:
    """One obstacle. Exactly one of polygon_enu (k, 2) ring, line_enu (k, 2) with width_m,
    point_enu (2,) with radius_m describes its footprint; it rises height_m above the ground
    (or above the highest ground under it when flat_roof)."""

    kind: str
    name: str
    height_m: float
    flat_roof: bool = False
    polygon_enu: FloatArray | None = None
    line_enu: FloatArray | None = None
    width_m: float = 0.0
    point_enu: FloatArray | None = None
    radius_m: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ObstacleError(f"obstacle {self.name}: unknown kind {self.kind!r}")
        if not (math.isfinite(self.height_m) and self.height_m > 0):
            raise ObstacleError(f"obstacle {self.name}: height must be > 0 m, got {self.height_m}")
        shapes = [s for s in (self.polygon_enu, self.line_enu, self.point_enu) if s is not None]
        if len(shapes) != 1:
            raise ObstacleError(f"obstacle {self.name}: needs exactly one geometry")
        for s in shapes:
            if not np.isfinite(s).all():
                raise ObstacleError(f"obstacle {self.name}: coordinates are not finite")
        if self.polygon_enu is not None and len(self.polygon_enu) < 3:
            raise ObstacleError(f"obstacle {self.name}: a polygon needs at least 3 vertices")
        if self.line_enu is not None and (len(self.line_enu) < 2 or self.width_m <= 0):
            raise ObstacleError(f"obstacle {self.name}: a line needs 2 points and a width > 0")
        if self.point_enu is not None and self.radius_m <= 0:
            raise ObstacleError(f"obstacle {self.name}: a point obstacle needs a radius > 0")

    def bbox(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the footprint."""
        if self.point_enu is not None:
            x, y = self.point_enu
            r = self.radius_m
            return (x - r, y - r, x + r, y + r)
        pts = self.polygon_enu if self.polygon_enu is not None else self.line_enu
        assert pts is not None
        pad = self.width_m / 2.0
        return (
            pts[:, 0].min() - pad,
            pts[:, 1].min() - pad,
            pts[:, 0].max() + pad,
            pts[:, 1].max() + pad,
        )

    def distance_to(self, xy: npt.ArrayLike) -> FloatArray:
        """Horizontal distance (m) from xy (..., 2) to the footprint; 0 inside it."""
        p = np.asarray(xy, dtype=np.float64)
        if self.point_enu is not None:
            px, py = float(self.point_enu[0]), float(self.point_enu[1])
            d = np.hypot(p[..., 0] - px, p[..., 1] - py)
            return np.maximum(d - self.radius_m, 0.0)
        if self.line_enu is not None:
            return np.maximum(_polyline_distance(p, self.line_enu) - self.width_m / 2.0, 0.0)
        assert self.polygon_enu is not None
        ring = np.vstack([self.polygon_enu, self.polygon_enu[:1]])
        d = _polyline_distance(p, ring)
        return np.where(_inside_polygon(p, self.polygon_enu), 0.0, d)

    def nearest(self, xy: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
        """(the footprint point nearest to each xy (..., 2), the distance (m) to it); a point
        inside the footprint is its own nearest point, at distance 0."""
        p = np.asarray(xy, dtype=np.float64)
        if self.point_enu is not None:
            centre = np.broadcast_to(np.asarray(self.point_enu, dtype=np.float64), p.shape)
            reach = self.radius_m
        elif self.line_enu is not None:
            centre = _polyline_nearest(p, self.line_enu)
            reach = self.width_m / 2.0
        else:
            assert self.polygon_enu is not None
            ring = np.vstack([self.polygon_enu, self.polygon_enu[:1]])
            edge = _polyline_nearest(p, ring)
            inside = _inside_polygon(p, self.polygon_enu)
            gap = np.hypot(p[..., 0] - edge[..., 0], p[..., 1] - edge[..., 1])
            return np.where(inside[..., None], p, edge), np.where(inside, 0.0, gap)
        off = p - centre
        dist_c = np.hypot(off[..., 0], off[..., 1])
        out = dist_c > reach
        scale = np.where(out, reach / np.where(out, dist_c, 1.0), 1.0)
        nearest = np.where(out[..., None], centre + off * scale[..., None], p)
        return nearest, np.where(out, dist_c - reach, 0.0)

    def footprint_mask(
        self, x_m: npt.ArrayLike, y_m: npt.ArrayLike, pad_m: float = 0.0
    ) -> npt.NDArray[np.bool_]:
        """(ny, nx) True at grid nodes (x_m (nx,), y_m (ny,)) within pad_m of the footprint."""
        xs = np.asarray(x_m, dtype=np.float64)
        ys = np.asarray(y_m, dtype=np.float64)
        mask = np.zeros((ys.size, xs.size), dtype=bool)
        x0, y0, x1, y1 = self.bbox()
        ci = np.nonzero((xs >= x0 - pad_m) & (xs <= x1 + pad_m))[0]
        rj = np.nonzero((ys >= y0 - pad_m) & (ys <= y1 + pad_m))[0]
        if ci.size == 0 or rj.size == 0:
            return mask
        gx, gy = np.meshgrid(xs[ci], ys[rj])
        near = self.distance_to(np.stack([gx, gy], axis=-1)) <= pad_m
        mask[np.ix_(rj, ci)] = near
        return mask


def _polyline_distance(p: FloatArray, line: FloatArray) -> FloatArray:
    a = line[:-1]
    b = line[1:]
    best = np.full(p.shape[:-1], np.inf)
    for (ax, ay), (bx, by) in zip(a, b, strict=True):
        dx, dy = bx - ax, by - ay
        seg2 = dx * dx + dy * dy
        t = ((p[..., 0] - ax) * dx + (p[..., 1] - ay) * dy) / seg2 if seg2 > 0 else 0.0
        t = np.clip(t, 0.0, 1.0)
        d = np.hypot(p[..., 0] - (ax + t * dx), p[..., 1] - (ay + t * dy))
        best = np.minimum(best, d)
    return best


def _polyline_nearest(p: FloatArray, line: FloatArray) -> FloatArray:
    """(..., 2) the point of the polyline line (k, 2) nearest to each p (..., 2)."""
    best = np.full(p.shape[:-1], np.inf)
    out = np.empty_like(p)
    for (ax, ay), (bx, by) in itertools.pairwise(line):
        dx, dy = bx - ax, by - ay
        seg2 = dx * dx + dy * dy
        t = ((p[..., 0] - ax) * dx + (p[..., 1] - ay) * dy) / seg2 if seg2 > 0 else 0.0
        t = np.clip(t, 0.0, 1.0)
        qx = ax + t * dx
        qy = ay + t * dy
        d = np.hypot(p[..., 0] - qx, p[..., 1] - qy)
        closer = d < best
        best = np.where(closer, d, best)
        out[..., 0] = np.where(closer, qx, out[..., 0])
        out[..., 1] = np.where(closer, qy, out[..., 1])
    return out


def _inside_polygon(p: FloatArray, ring: FloatArray) -> npt.NDArray[np.bool_]:
    from matplotlib.path import Path as MplPath

    flat = p.reshape(-1, 2)
    return MplPath(ring).contains_points(flat).reshape(p.shape[:-1])


@dataclass(frozen=True, slots=True, kw_only=True)
class Obstacles:
    items: tuple[Obstacle, ...] = ()

    def __len__(self) -> int:
        return len(self.items)

    def distance_to(self, xy: npt.ArrayLike) -> FloatArray:
        """Horizontal distance from xy (..., 2) to the nearest footprint (inf with none)."""
        p = np.asarray(xy, dtype=np.float64)
        best = np.full(p.shape[:-1], np.inf)
        for item in self.items:
            best = np.minimum(best, item.distance_to(p))
        return best


def _number(
    props: dict[str, Any],
    keys: tuple[str, ...],
    default: float | None,
    label: str,
    path: Path,
    *,
    limits: tuple[float, float] = (0.0, 500.0),
) -> float:
    """The first of `keys` in `props` as a number within `limits` (metres), else `default`."""
    for key in keys:
        if key in props and props[key] is not None:
            raw = props[key]
            try:
                if isinstance(raw, bool):
                    raise TypeError
                value = float(raw)
            except (TypeError, ValueError, OverflowError):
                raise ObstacleError(
                    f"{path}: {label}: {key} {str(raw)[:40]!r} is not a number"
                ) from None
            low, high = limits
            if not low <= value <= high:  # NaN fails too
                raise ObstacleError(
                    f"{path}: {label}: {key} {value:g} is outside {low:g}..{high:g} m"
                )
            return value
    if default is None:
        raise ObstacleError(f"{path}: {label}: no {keys[0]} property")
    return default


def read_obstacles(
    path: str | Path, origin: GeoOrigin, *, default_height_m: float | None = None
) -> Obstacles:
    """Read obstacles from a GeoJSON file into the ENU frame at origin. default_height_m
    applies to features with no height whose kind has no typical height."""
    file = Path(path)
    features, crs_name = load_features_any(file)
    items: list[Obstacle] = []
    for index, feature in enumerate(features):
        label = feature_label(feature, index)
        geometry = feature.get("geometry")
        has_parts = isinstance(geometry, dict) and (
            geometry.get("coordinates") or geometry.get("geometries")
        )
        if not has_parts:
            raise ObstacleError(f"{file}: {label} has no geometry")
        assert isinstance(geometry, dict)
        props = feature.get("properties") or {}
        raw_kind = str(props.get("kind", props.get("type", "other")))[:40].lower()
        kind = _KIND_ALIASES.get(raw_kind, raw_kind)
        if kind not in KINDS:
            log.warning("%s: %s has unknown kind %r: treated as 'other'", file, label, raw_kind)
            kind = "other"
        fallback = DEFAULT_HEIGHT_M.get(kind, default_height_m)
        height = _number(props, ("height_m", "height"), fallback, label, file, limits=(0.0, 300.0))
        try:
            parts = list(iter_parts(geometry))
        except ValueError as exc:
            raise ObstacleError(f"{file}: {label}: {exc}") from exc
        for part_index, (simple, coords) in enumerate(parts):
            name = label if len(parts) == 1 else f"{label}#{part_index}"
            try:
                if simple == "Point":
                    pts = np.asarray([coords], dtype=np.float64)
                elif simple == "LineString":
                    pts = np.asarray(coords, dtype=np.float64)
                else:
                    pts = np.asarray(coords[0], dtype=np.float64)
                if pts.ndim != 2 or pts.shape[1] < 2:
                    raise ValueError("bad coordinates")
            except (ValueError, TypeError, IndexError, KeyError) as exc:
                raise ObstacleError(f"{file}: {label}: malformed coordinates") from exc
            try:
                lonlat = to_lon_lat(pts, crs_name)
            except ValueError as exc:
                raise ObstacleError(f"{file}: {label}: {exc}") from None
            enu = geodetic_to_enu(origin, lonlat[:, 1], lonlat[:, 0], origin.alt_m)[:, :2]
            if simple == "Point":
                radius = _number(
                    props, ("radius_m", "radius"), DEFAULT_RADIUS_M.get(kind, 0.5), label, file,
                    limits=(0.01, 500.0),
                )  # fmt: skip
                items.append(
                    Obstacle(
                        kind=kind, name=name, height_m=height, point_enu=enu[0], radius_m=radius
                    )
                )
            elif simple == "LineString":
                width = _number(
                    props, ("width_m", "width"), DEFAULT_WIDTH_M.get(kind, 0.5), label, file,
                    limits=(0.01, 500.0),
                )  # fmt: skip
                items.append(
                    Obstacle(kind=kind, name=name, height_m=height, line_enu=enu, width_m=width)
                )
            else:
                if np.allclose(enu[0], enu[-1]):
                    enu = enu[:-1]
                items.append(
                    Obstacle(
                        kind=kind,
                        name=name,
                        height_m=height,
                        polygon_enu=enu,
                        flat_roof=kind == "building",
                    )
                )
    return Obstacles(items=tuple(items))
