"""The route figure: the planned route in 3-D over the terrain and from above over a hillshade,
with targets, obstacles and home marked (matplotlib, Agg, written atomically as PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.colors import LightSource
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from gcs.mission.plot_labels import place_labels
from planner.atomic import atomic_path
from planner.obstacles import Obstacles
from planner.route import Route
from planner.terrain import Terrain

_DRONE_STYLES = ("-", "--", ":", "-.")
MAX_LABELS = 300  # above this many targets the figure names none of them
_LABEL_PT = 5.0
#: how each obstacle kind is drawn: colour, and the legend's words
_KINDS = {
    "row": ("forestgreen", "vine rows"),
    "tree": ("darkgreen", "trees"),
    "building": ("dimgray", "buildings"),
    "wall": ("black", "walls"),
    "pole": ("black", "poles"),
}


def _window(route: Route, terrain: Terrain, margin_m: float = 10.0) -> tuple[slice, slice]:
    pts = np.vstack([route.all_points_enu()[:, :2], route.home_enu[None, :2]])
    lo = pts.min(axis=0) - margin_m
    hi = pts.max(axis=0) + margin_m
    xs, ys = terrain.x_m, terrain.y_m
    ci = np.nonzero((xs >= lo[0]) & (xs <= hi[0]))[0]
    rj = np.nonzero((ys >= lo[1]) & (ys <= hi[1]))[0]
    return slice(rj[0], rj[-1] + 1), slice(ci[0], ci[-1] + 1)


def trip_colours(count: int) -> list[tuple[float, ...]]:
    """A distinct colour for each of count trips (tab10, tab20, then a sampled turbo)."""
    if count <= 10:
        cmap, n = plt.get_cmap("tab10"), 10
    elif count <= 20:
        cmap, n = plt.get_cmap("tab20"), 20
    else:
        cmap, n = plt.get_cmap("turbo"), count
    return [tuple(cmap(k / max(n - 1, 1) if n == count else k)) for k in range(count)]


def _draw_obstacles(ax: Axes, obstacles: Obstacles) -> list[Artist]:
    """Draw the obstacles from above; returns one legend handle per kind present."""
    seen: dict[str, Artist] = {}
    for item in obstacles.items:
        colour, words = _KINDS.get(item.kind, ("dimgray", item.kind))
        if item.line_enu is not None:
            ax.plot(item.line_enu[:, 0], item.line_enu[:, 1], color=colour, lw=1.2, alpha=0.8)
            handle: Artist = Line2D([], [], color=colour, lw=1.2, label=words)
        elif item.polygon_enu is not None:
            ring = np.vstack([item.polygon_enu, item.polygon_enu[:1]])
            ax.fill(ring[:, 0], ring[:, 1], color=colour, alpha=0.6)
            handle = Patch(color=colour, alpha=0.6, label=words)
        else:
            assert item.point_enu is not None
            centre = (float(item.point_enu[0]), float(item.point_enu[1]))
            ax.add_patch(Circle(centre, item.radius_m, color=colour, alpha=0.6))
            handle = Line2D([], [], marker="o", ls="", color=colour, alpha=0.6, label=words)
        seen.setdefault(words, handle)
    return list(seen.values())


def _draw_sorties(ax2: Axes, ax3: Axes, route: Route) -> None:
    """Each trip in its own colour, each drone in its own line style."""
    colours = trip_colours(len(route.sorties))
    many = len(route.sorties) > 12
    for k, sortie in enumerate(route.sorties):
        style = _DRONE_STYLES[(sortie.drone - 1) % len(_DRONE_STYLES)]
        track = sortie.track_enu()
        if len(route.sorties) == 1:
            label = "route"
        elif many:  # one legend line per drone, not per trip
            first = sortie.trip == 1
            trips = len(route.sorties_of(sortie.drone))
            label = f"drone {sortie.drone}: {trips} trips, a colour each" if first else "_"
        else:
            label = f"drone {sortie.drone} trip {sortie.trip}"
        ax3.plot(track[:, 0], track[:, 1], track[:, 2], style, color=colours[k], lw=1.4)
        ax2.plot(track[:, 0], track[:, 1], style, color=colours[k], lw=1.4, label=label)


def _label_targets(fig: Figure, ax: Axes, route: Route) -> int:
    """Name the targets where the names do not overlap each other or a target; returns how
    many were left out (all of them above MAX_LABELS)."""
    names = route.target_ids
    if len(names) > MAX_LABELS:
        return len(names)
    ax.apply_aspect()
    spray = route.spray_points_enu
    px = ax.transData.transform(spray[:, :2])
    scale = fig.dpi / 72.0
    sizes = np.array([[0.62 * _LABEL_PT * len(n) * scale, 1.25 * _LABEL_PT * scale] for n in names])
    corners = place_labels(px, sizes)
    hidden = 0
    for name, corner, p in zip(names, corners, px, strict=True):
        if corner is None:
            hidden += 1
            continue
        offset = ((corner[0] - p[0]) / scale, (corner[1] - p[1]) / scale)
        x, y = ax.transData.inverted().transform(p)
        ax.annotate(name, (float(x), float(y)), xytext=offset, textcoords="offset points",
                    fontsize=_LABEL_PT, ha="left", va="bottom")  # fmt: skip
    return hidden


def plot_route(
    route: Route,
    terrain: Terrain,
    obstacles: Obstacles,
    path: str | Path,
    *,
    title: str = "",
    field_enu: np.ndarray | None = None,
) -> Path:
    """Write the route figure to `path` (PNG) and return it. A coverage route (route.kind
    "lanes") is told in lanes, with the field's outline `field_enu` (k, 2) when given."""
    lanes = route.kind == "lanes"
    rows, cols = _window(route, terrain)
    heights = terrain.heights_m[rows, cols]
    xs, ys = terrain.x_m[cols], terrain.y_m[rows]
    gx, gy = np.meshgrid(xs, ys)
    fig = plt.figure(figsize=(14, 6.5), dpi=110)
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    step = max(1, int(max(heights.shape) / 120))
    ax3.plot_surface(
        gx[::step, ::step],
        gy[::step, ::step],
        heights[::step, ::step],
        cmap="terrain",
        alpha=0.55,
        linewidth=0,
        antialiased=False,
    )
    ax2 = fig.add_subplot(1, 2, 2)
    shade = LightSource(azdeg=315, altdeg=45).hillshade(
        np.nan_to_num(heights, nan=np.nanmin(heights)),
        vert_exag=1.0,
        dx=terrain.cell_m,
        dy=terrain.cell_m,
    )
    extent = (xs[0], xs[-1], ys[0], ys[-1])
    ax2.imshow(shade, cmap="gray", origin="lower", extent=extent, alpha=0.9)
    contours = ax2.contour(gx, gy, heights, levels=12, colors="saddlebrown", linewidths=0.4)
    ax2.clabel(contours, fontsize=6, fmt="%.0f m")
    handles = _draw_obstacles(ax2, obstacles)
    _draw_sorties(ax2, ax3, route)
    spray = route.spray_points_enu
    size = 25 if len(spray) <= 200 else 6
    ax3.scatter(
        spray[:, 0], spray[:, 1], spray[:, 2], c="white", edgecolors="k", s=size,
        depthshade=False,
    )  # fmt: skip
    ax2.scatter(
        spray[:, 0], spray[:, 1], c="white", edgecolors="k", s=size, zorder=5,
        label="lane starts" if lanes else "targets",
    )  # fmt: skip
    if field_enu is not None and len(field_enu) >= 3:
        ring = np.vstack([field_enu[:, :2], field_enu[:1, :2]])
        ax2.plot(ring[:, 0], ring[:, 1], color="tab:orange", lw=1.6, label="field")
    home = route.home_enu
    ax2.scatter(
        [home[0]], [home[1]], marker="^", c="gold", edgecolors="k", s=80, zorder=6, label="home"
    )
    ax3.scatter([home[0]], [home[1]], [home[2]], marker="^", c="gold", edgecolors="k", s=60)
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("up [m]")
    ax2.set_xlabel("east [m]")
    ax2.set_ylabel("north [m]")
    ax2.set_aspect("equal")
    lines, names = ax2.get_legend_handles_labels()
    ax2.legend(lines + handles, names + [h.get_label() for h in handles], loc="best",
               fontsize=7, framealpha=0.85)  # fmt: skip
    what = "lanes" if lanes else "targets"
    caption = title or f"{len(route.target_ids)} {what}, {route.path_length_m:.0f} m flown"
    fig.suptitle(caption)
    fig.tight_layout()
    hidden = _label_targets(fig, ax2, route)
    if hidden:
        fig.suptitle(f"{caption} ({hidden} target names left out where they would overlap)")
    out = Path(path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out
