"""Figures of a Monte-Carlo validation: metric histograms with their limits, and the flown
tracks of the worst runs over the terrain (hillshade) with the planned path."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from gcs.validate.judge import ValidationLimits
from gcs.validate.plots import _hillshade
from planner.atomic import atomic_path

if TYPE_CHECKING:
    from gcs.validate.judge import FlightLog
    from gcs.validate.montecarlo import RunResult
    from planner.terrain import Terrain

__all__ = ["write_histograms", "write_worst_tracks"]

_PANELS = (
    ("max_cross_track_m", "max cross-track (m)", "max_cross_track_m"),
    ("min_terrain_clearance_m", "min terrain clearance (m)", "min_terrain_clearance_m"),
    ("min_obstacle_clearance_m", "min obstacle clearance (m)", "min_obstacle_clearance_m"),
    ("battery_left_pct", "battery left (%)", "min_battery_left_pct"),
    ("energy_wh", "energy (Wh)", None),
    ("flight_time_s", "flight time (s)", None),
)


def write_histograms(
    results: Sequence[RunResult], limits: ValidationLimits, path: str | Path
) -> Path:
    """histograms.png: one panel per key metric, the limit as a red line."""
    fig, axes = plt.subplots(2, 3, figsize=(13, 7))
    for ax, (key, label, limit) in zip(axes.ravel(), _PANELS, strict=True):
        values = [r.metrics.get(key) for r in results]
        v = np.array([x for x in values if x is not None], dtype=np.float64)
        if len(v):
            ax.hist(v, bins=min(40, max(5, len(v) // 5)), color="tab:blue", alpha=0.8)
        else:
            ax.text(0.5, 0.5, "not measured", ha="center", transform=ax.transAxes)
        if limit is not None:
            ax.axvline(getattr(limits, limit), color="tab:red", lw=1.5, label="limit")
            ax.legend(loc="best", fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
    fig.suptitle(f"Monte-Carlo validation: {len(results)} runs")
    fig.tight_layout()
    out = Path(path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out


def write_worst_tracks(
    flights: Sequence[tuple[int, FlightLog]], terrain: Terrain, path: str | Path
) -> Path:
    """worst_tracks.png: the flown tracks of the given runs (seed, log) over the hillshade."""
    fig, ax = plt.subplots(figsize=(9, 8))
    z = terrain.heights_m
    ny, nx = z.shape
    extent = (terrain.x0_m, terrain.x0_m + nx * terrain.cell_m,
              terrain.y0_m, terrain.y0_m + ny * terrain.cell_m)  # fmt: skip
    ax.imshow(_hillshade(z, terrain.cell_m), cmap="gray", origin="lower", extent=extent)
    ax.imshow(z, cmap="terrain", origin="lower", extent=extent, alpha=0.35)
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for k, (seed, log) in enumerate(flights):
        if k == 0 and len(log.planned_enu):
            p = log.planned_enu
            ax.plot(p[:, 0], p[:, 1], "w--", lw=1.0, label="planned")
        if len(log.pos_enu):
            ax.plot(log.pos_enu[:, 0], log.pos_enu[:, 1], lw=1.2, label=f"seed {seed}")
            lo = np.minimum(lo, log.pos_enu[:, :2].min(axis=0))
            hi = np.maximum(hi, log.pos_enu[:, :2].max(axis=0))
    if np.all(np.isfinite(lo)):
        pad = 10.0
        ax.set_xlim(lo[0] - pad, hi[0] + pad)
        ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title("flown tracks of the worst runs")
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    out = Path(path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out
