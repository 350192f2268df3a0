"""The route figure: the planned route in 3-D over the terrain and from above over a hillshade,
with targets, obstacles and home marked (matplotlib, Agg, written atomically as PNG)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LightSource
from matplotlib.patches import Circle

from planner.atomic import atomic_path
from planner.obstacles import Obstacles
from planner.route import Route
from planner.terrain import Terrain

_COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown")


def _window(route: Route, terrain: Terrain, margin_m: float = 10.0) -> tuple[slice, slice]:
    pts = np.vstack([route.all_points_enu()[:, :2], route.home_enu[None, :2]])
    lo = pts.min(axis=0) - margin_m
    hi = pts.max(axis=0) + margin_m
    xs, ys = terrain.x_m, terrain.y_m
    ci = np.nonzero((xs >= lo[0]) & (xs <= hi[0]))[0]
    rj = np.nonzero((ys >= lo[1]) & (ys <= hi[1]))[0]
    return slice(rj[0], rj[-1] + 1), slice(ci[0], ci[-1] + 1)


def plot_route(
    route: Route, terrain: Terrain, obstacles: Obstacles, path: str | Path, *, title: str = ""
) -> Path:
    """Write the route figure to `path` (PNG) and return it."""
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
    for item in obstacles.items:
        colour = "darkgreen" if item.kind in ("row", "tree") else "dimgray"
        if item.line_enu is not None:
            ax2.plot(item.line_enu[:, 0], item.line_enu[:, 1], color=colour, lw=1.2, alpha=0.8)
        elif item.polygon_enu is not None:
            ring = np.vstack([item.polygon_enu, item.polygon_enu[:1]])
            ax2.fill(ring[:, 0], ring[:, 1], color=colour, alpha=0.6)
        elif item.point_enu is not None:
            centre = (float(item.point_enu[0]), float(item.point_enu[1]))
            ax2.add_patch(Circle(centre, item.radius_m, color=colour, alpha=0.6))
    for k, sortie in enumerate(route.sorties):
        colour = _COLOURS[(sortie.drone - 1) % len(_COLOURS)]
        track = sortie.track_enu()
        style = "-" if k % 2 == 0 else "--"
        label = f"drone {sortie.drone} trip {sortie.trip}" if len(route.sorties) > 1 else "route"
        ax3.plot(track[:, 0], track[:, 1], track[:, 2], style, color=colour, lw=1.4)
        ax2.plot(track[:, 0], track[:, 1], style, color=colour, lw=1.4, label=label)
    spray = route.spray_points_enu
    ax3.scatter(
        spray[:, 0], spray[:, 1], spray[:, 2], c="white", edgecolors="k", s=25, depthshade=False
    )
    ax2.scatter(
        spray[:, 0], spray[:, 1], c="white", edgecolors="k", s=25, zorder=5, label="targets"
    )
    for i, name in enumerate(route.target_ids):
        xy = (float(spray[i, 0]), float(spray[i, 1]))
        ax2.annotate(name, xy, fontsize=5, xytext=(3, 3), textcoords="offset points")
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
    ax2.legend(loc="upper right", fontsize=7)
    fig.suptitle(title or f"{len(route.target_ids)} targets, {route.path_length_m:.0f} m flown")
    fig.tight_layout()
    out = Path(path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out
