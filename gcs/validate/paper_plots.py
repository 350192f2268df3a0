"""Flight figures like the paper's Figs 8-11 (matplotlib, Agg, PNG written atomically).

* `plot_trajectories` — ideal (blue, solid), planned (red, dashed) and flown (yellow) paths in
  3-D over the terrain surface (Figs 8 and 10);
* `plot_attitude_controls` — Euler angles (flown and commanded) and the control inputs u1..u4
  over time (Figs 9 and 11);
* `plot_flight` — both side by side (the demo's `flight.png`);
* `write_flight_plots` — all three into a folder.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import numpy.typing as npt
from matplotlib.axes import Axes
from matplotlib.figure import Figure, SubFigure

from planner.atomic import atomic_path
from planner.terrain import Terrain
from sim.loop import Flight


def _terrain_surface(ax: Axes, terrain: Terrain, pts: np.ndarray, margin_m: float) -> None:
    xmin, ymin = pts[:, 0].min() - margin_m, pts[:, 1].min() - margin_m
    xmax, ymax = pts[:, 0].max() + margin_m, pts[:, 1].max() + margin_m
    tx0, ty0, tx1, ty1 = terrain.bounds
    xs = np.linspace(max(xmin, tx0), min(xmax, tx1), 60)
    ys = np.linspace(max(ymin, ty0), min(ymax, ty1), 60)
    gx, gy = np.meshgrid(xs, ys)
    gz = terrain.height_at(np.stack([gx, gy], axis=-1))
    ax.plot_surface(gx, gy, gz, cmap="terrain", alpha=0.55, linewidth=0, antialiased=False)  # type: ignore[attr-defined]


def _draw_trajectories(
    ax: Axes, flight: Flight, terrain: Terrain | None, ideal_enu: npt.ArrayLike | None
) -> None:
    planned = flight.planned_enu
    flown = flight.pos_enu
    pts = np.vstack([planned, flown]) if len(flown) else planned
    if terrain is not None:
        _terrain_surface(ax, terrain, pts, margin_m=5.0)
    if ideal_enu is not None:
        ideal = np.asarray(ideal_enu, dtype=np.float64)
        ax.plot(ideal[:, 0], ideal[:, 1], ideal[:, 2], "-", color="tab:blue", lw=1.2, label="ideal")
    if len(flown):
        ax.plot(flown[:, 0], flown[:, 1], flown[:, 2], "-", color="gold", lw=2.2, label="flown")
    ax.plot(
        planned[:, 0], planned[:, 1], planned[:, 2], "--", color="tab:red", lw=1.0, label="planned"
    )
    holds = np.array([w.hold_s > 0 or w.spray_l > 0 for w in flight.waypoints])
    if np.any(holds):
        t = planned[holds]
        ax.scatter(
            t[:, 0], t[:, 1], t[:, 2], s=18, facecolors="white", edgecolors="k", label="targets"
        )  # type: ignore[misc]
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")  # type: ignore[attr-defined]
    ax.set_title(f"{flight.airframe}: {flight.exit_status.value}, {flight.flight_time_s:.0f} s")
    ax.legend(loc="upper left", fontsize=8)


def _draw_attitude_controls(fig: Figure | SubFigure, flight: Flight) -> None:
    axes = fig.subplots(7, 1, sharex=True)
    t = flight.t_s
    names = ("roll (deg)", "pitch (deg)", "yaw (deg)")
    for i, ax in enumerate(axes[:3]):
        ax.plot(t, np.degrees(flight.euler_rad[:, i]), color="tab:orange", lw=1.0, label="flown")
        cmd = flight.euler_cmd_rad[:, i]
        ax.plot(t, np.degrees(cmd), "--", color="tab:blue", lw=0.8, label="required")
        ax.set_ylabel(names[i], fontsize=8)
    axes[0].legend(loc="upper right", fontsize=7)
    labels = ("u1 (N)", "u2 (N m)", "u3 (N m)", "u4 (N m)")
    for i, ax in enumerate(axes[3:]):
        ax.plot(t, flight.u[:, i], color="tab:green", lw=0.8)
        ax.set_ylabel(labels[i], fontsize=8)
    axes[-1].set_xlabel("time (s)")
    for ax in axes:
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)


def _save(fig: Figure, out_path: str | Path) -> Path:
    out = Path(out_path)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return out


def plot_trajectories(
    flight: Flight,
    out_path: str | Path,
    *,
    terrain: Terrain | None = None,
    ideal_enu: npt.ArrayLike | None = None,
) -> Path:
    """3-D ideal/planned/flown trajectories over the terrain; ideal_enu (m, 3) optional."""
    fig = plt.figure(figsize=(8, 6.5))
    ax = fig.add_subplot(projection="3d")
    _draw_trajectories(ax, flight, terrain, ideal_enu)
    fig.tight_layout()
    return _save(fig, out_path)


def plot_attitude_controls(flight: Flight, out_path: str | Path) -> Path:
    """Euler angles (flown and required) and control inputs u1..u4 against time."""
    fig = plt.figure(figsize=(8, 9))
    _draw_attitude_controls(fig, flight)
    fig.tight_layout()
    return _save(fig, out_path)


def plot_flight(
    flight: Flight,
    out_path: str | Path,
    *,
    terrain: Terrain | None = None,
    ideal_enu: npt.ArrayLike | None = None,
) -> Path:
    """Trajectories (left) and attitude/controls (right) in one figure."""
    fig = plt.figure(figsize=(15, 8), layout="constrained")
    subs = fig.subfigures(1, 2, width_ratios=[1.25, 1.0])
    left, right = subs[0], subs[1]  # type: ignore[index]
    ax = left.add_subplot(projection="3d")
    _draw_trajectories(ax, flight, terrain, ideal_enu)
    _draw_attitude_controls(right, flight)
    return _save(fig, out_path)


def write_flight_plots(
    flight: Flight,
    out_dir: str | Path,
    *,
    terrain: Terrain | None = None,
    ideal_enu: npt.ArrayLike | None = None,
) -> dict[str, Path]:
    """flight.png, flight_3d.png and flight_controls.png in out_dir; returns their paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "flight": plot_flight(flight, out / "flight.png", terrain=terrain, ideal_enu=ideal_enu),
        "trajectories": plot_trajectories(
            flight, out / "flight_3d.png", terrain=terrain, ideal_enu=ideal_enu
        ),
        "controls": plot_attitude_controls(flight, out / "flight_controls.png"),
    }
