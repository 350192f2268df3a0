"""Figures of a validation flight from its telemetry: track over the terrain; height, speed,
cross-track, battery, the pump and attitude against time.

The pump trace: ArduPilot's sprayer sends nothing over MAVLink when it switches, so the pump's
windows come from the mission and the items reached: a spray-on item runs once the navigation
item before it is reached, and its spray-off once the hover after it ends (that hover's
MISSION_ITEM_REACHED). With SPRAY_SPEED_MIN 0 (what `gcs fly` checks) the pump runs all along.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from planner.atomic import atomic_path
from planner.terrain import Terrain

if TYPE_CHECKING:
    from gcs.mission.items import Mission
    from gcs.validate.judge import FlightLog

__all__ = ["spray_windows_s", "write_validation_plots"]

_NAV_LAST = 95  # MAV_CMD_NAV_LAST


def spray_windows_s(
    mission: Mission, reached: tuple[tuple[int, float], ...]
) -> list[tuple[float, float]]:
    """(start, end) times (s, the telemetry's clock) the pump ran for each plant whose hover was
    reached: from the navigation item before its spray-on item to the end of its hover."""
    from gcs.mavlink.flight import plants_of

    offset = 1 if mission.firmware == "ardupilot" else 0  # ArduPilot keeps home at seq 0
    first_t: dict[int, float] = {}
    for seq, t_s in reached:
        first_t.setdefault(seq, t_s)
    items = mission.items
    out = []
    for plant in plants_of(mission):
        end = first_t.get(plant.hold_seq)
        if end is None:
            continue
        before = [j for j in range(plant.on_index) if items[j].command <= _NAV_LAST]
        start = first_t.get(before[-1] + offset) if before else None
        hold_s = float(items[plant.hold_seq - offset].param1)  # NAV_WAYPOINT: hold (s)
        out.append((end - hold_s if start is None or start > end else start, end))
    return out


def _hillshade(z: np.ndarray, cell_m: float) -> np.ndarray:
    gy, gx = np.gradient(np.nan_to_num(z, nan=float(np.nanmean(z))), cell_m)
    slope = np.arctan(np.hypot(gx, gy))
    aspect = np.arctan2(-gx, gy)
    az, alt = np.radians(315.0), np.radians(45.0)
    shade = np.sin(alt) * np.cos(slope) + np.cos(alt) * np.sin(slope) * np.cos(az - aspect)
    clipped: np.ndarray = np.clip(shade, 0.0, 1.0)
    return clipped


def write_validation_plots(
    flight: FlightLog, terrain: Terrain, out_dir: str | Path, *, name: str = "flight.png",
    mission: Mission | None = None,
) -> dict[str, Path]:
    """`name` (flight.png: plan view; height above terrain, ground speed, cross-track distance
    to the planned path, battery, the pump (with `mission`) and roll/pitch against time; grey
    lines where a waypoint was reached) in `out_dir`."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig = plt.figure(figsize=(13, 7), layout="constrained")
    left, right = fig.subfigures(1, 2, squeeze=False, width_ratios=[1.2, 1.0])[0]
    ax = left.add_subplot()
    pts = (
        np.vstack([flight.planned_enu, flight.pos_enu])
        if len(flight.pos_enu)
        else flight.planned_enu
    )
    margin = 10.0
    xmin, ymin = pts[:, :2].min(axis=0) - margin
    xmax, ymax = pts[:, :2].max(axis=0) + margin
    x0, y0, x1, y1 = terrain.bounds
    xs = np.linspace(max(xmin, x0), min(xmax, x1), 200)
    ys = np.linspace(max(ymin, y0), min(ymax, y1), 200)
    gx, gy = np.meshgrid(xs, ys)
    z = terrain.height_at(np.stack([gx, gy], axis=-1))
    ax.imshow(_hillshade(z, float(xs[1] - xs[0])), cmap="gray", origin="lower",
              extent=(xs[0], xs[-1], ys[0], ys[-1]), alpha=0.8)  # fmt: skip
    ax.contour(gx, gy, z, levels=12, colors="sienna", linewidths=0.4, alpha=0.6)
    ax.plot(flight.planned_enu[:, 0], flight.planned_enu[:, 1], "--o", color="tab:red", lw=1,
            ms=3, label="planned")  # fmt: skip
    ax.plot(flight.pos_enu[:, 0], flight.pos_enu[:, 1], "-", color="gold", lw=1.8, label="flown")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title("validation flight (telemetry)")
    axes = right.subplots(7, 1, sharex=True, height_ratios=[1, 1, 1, 1, 0.5, 1, 1])
    axes[0].plot(flight.t_s, flight.agl_m, color="tab:green", lw=1)
    axes[0].set_ylabel("AGL (m)", fontsize=8)
    if len(flight.speed_m_s) == len(flight.t_s):
        axes[1].plot(flight.t_s, flight.speed_m_s, color="tab:blue", lw=1)
    axes[1].set_ylabel("speed (m/s)", fontsize=8)
    axes[2].plot(flight.t_s, flight.cross_track_m(), color="tab:red", lw=1)
    axes[2].set_ylabel("cross-track (m)", fontsize=8)
    if len(flight.battery_t_s):
        axes[3].plot(flight.battery_t_s, flight.battery_pct, color="tab:purple", lw=1)
    axes[3].set_ylabel("battery (%)", fontsize=8)
    windows = spray_windows_s(mission, flight.reached) if mission is not None else []
    for start, end in windows:
        axes[4].axvspan(start, end, color="tab:cyan", lw=0)
    axes[4].set_yticks([])
    axes[4].set_ylabel("pump" if mission is not None else "pump\n(n/a)", fontsize=8)
    for i, angle in enumerate(("roll", "pitch")):
        axes[i + 5].plot(flight.att_t_s, np.degrees(flight.euler_rad[:, i]), lw=0.8)
        axes[i + 5].set_ylabel(f"{angle} (deg)", fontsize=8)
    for seq_t in flight.reached:  # the waypoints reached, on the height and speed traces
        for a in axes[:2]:
            a.axvline(seq_t[1], color="0.7", lw=0.5)
    axes[-1].set_xlabel("time (s)")
    for a in axes:
        a.grid(alpha=0.3)
        a.tick_params(labelsize=7)
    path = out / name
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return {"flight": path}
