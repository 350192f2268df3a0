"""The blocking jobs behind the TUI's actions, as plain functions (no Textual).

The app runs each in a thread worker and turns its return value or typed error into a message.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.errors import GcsError
from gcs.mission.items import Mission
from gcs.mission.planning import (
    PlanInputs,
    PlanRequest,
    PlanResult,
    battery_summary,
    load_inputs,
    plan,
    plan_report,
)
from gcs.tui.map_raster import MapLayers

DEMO_TARGETS = 30
DEMO_SEED = 0

#: progress(stage, done, total), called from the worker thread
Progress = Callable[[str, int, int], None]  # = planner.progress.Progress


@dataclass(frozen=True, slots=True, kw_only=True)
class Planned:
    """A plan and its report (gcs.mission.planning.plan_report, without mission paths)."""

    request: PlanRequest
    result: PlanResult
    report: dict[str, Any]


def write_demo(out_dir: Path) -> dict[str, str]:
    """Write the demo vineyard into out_dir; the texts of the input fields that load it."""
    from planner.vineyard import write_vineyard

    scenario = write_vineyard(out_dir, n_targets=DEMO_TARGETS, seed=DEMO_SEED)
    return {
        "dem": str(scenario.dem),
        "targets": str(scenario.targets),
        "obstacles": str(scenario.obstacles),
        "home": f"{scenario.home_lat_deg:.7f},{scenario.home_lon_deg:.7f}",
    }


def read_inputs(request: PlanRequest) -> PlanInputs:
    return load_inputs(request)


def make_plan(request: PlanRequest, progress: Progress | None = None) -> Planned:
    result = plan(request, progress=progress)
    report = plan_report(
        result.route, result.missions, result.inputs, (), result.energy_wh,
        battery_summary(result), result.flight_time_s,
    )  # fmt: skip  (the same times and energies as gcs plan's report)
    return Planned(request=request, result=result, report=report)


def inputs_layers(inputs: PlanInputs) -> MapLayers:
    """The map before planning: terrain, targets, obstacles and home (ENU origin); no targets
    for a field (coverage) request."""
    targets = inputs.targets
    targets_xy = np.zeros((0, 2)) if targets is None else targets.points_enu[:, :2]
    return MapLayers(
        terrain=inputs.terrain, targets_xy=targets_xy,
        obstacles=inputs.obstacles, depots_xy=np.zeros((1, 2)),
    )  # fmt: skip


def plan_layers(planned: Planned) -> MapLayers:
    """The map of a plan: the above plus depots and every sortie's track, by drone."""
    route, inputs = planned.result.route, planned.result.inputs
    return MapLayers(
        terrain=inputs.terrain, targets_xy=route.spray_points_enu[:, :2],
        obstacles=inputs.obstacles, depots_xy=route.depots_enu[:, :2],
        tracks=tuple((s.drone, s.track_enu()[:, :2]) for s in route.sorties),
    )  # fmt: skip


def save_missions(planned: Planned, path_text: str) -> tuple[Path, ...]:
    """Write one mission file per drone (mission-K.plan when there are several; parts when a
    mission needs more than one battery or the --max-items storage), all or nothing, never
    over an input (gcs.mission.planning.save_missions)."""
    if not path_text:
        raise GcsError("mission file: give a path ending in .plan, .waypoints or .txt")
    from gcs.mission.planning import save_missions as save

    output = Path(path_text).expanduser()
    paths, _removed = save(planned.result.missions, output, planned.request,
                           result=planned.result)  # fmt: skip
    return paths


def pick_mission(planned: Planned, drone_text: str) -> tuple[int, Mission]:
    """The drone number typed by the operator and its mission."""
    missions = planned.result.missions
    try:
        drone = int(drone_text)
    except ValueError:
        raise GcsError(f"drone: {drone_text!r} is not a drone number") from None
    if not 1 <= drone <= len(missions):
        raise GcsError(f"drone: choose 1..{len(missions)}, got {drone}")
    return drone, missions[drone - 1]


def upload_text(
    url: str,
    mission: Mission,
    progress: Progress,
    cancel: threading.Event,
    timeout_s: float = 10.0,
    signing_key: bytes | None = None,
    *,
    set_params: bool = False,
    drone: int = 1,
    drones: int = 1,
) -> str:
    """Upload and verify; the operator's result line (with any parameter it set).
    With several drones in the plan, drone k goes to system k when the link carries several
    vehicles (gcs.tui.vehicles)."""
    from gcs.errors import MissionParamsError
    from gcs.mavlink.link import Link, upload_mission
    from gcs.tui.vehicles import system_for, vehicles_heard

    try:
        with Link(url, signing_key=signing_key) as base:
            link = base
            if drones > 1:
                heard = vehicles_heard(base, expect=drones, timeout_s=timeout_s, cancel=cancel)
                system_id = system_for(drone, heard)
                link = base if system_id is None else base.for_system(system_id)
            link.wait_vehicle(timeout_s, cancel=cancel)
            result = upload_mission(link, mission, progress=progress, cancel=cancel,
                                    set_params=set_params)  # fmt: skip
    except MissionParamsError as exc:  # the CLI's flag is a box here
        text = str(exc).replace("rerun with --set-params", "tick 'set the parameters' and upload")
        raise MissionParamsError(text) from None
    done = "; ".join(result.params_set)
    return (
        f"OK: {len(mission.items)} items ({result.wire_items} on the wire) to "
        f"{result.vehicle.firmware} vehicle {result.vehicle.system_id} in "
        f"{result.upload_s:.2f} s, verified by download in {result.verify_s:.2f} s"
        + (f"; {done}" if done else "")
    )


def signing_key(text: str) -> bytes | None:
    """The signing key typed by the operator (blank: unsigned link)."""
    if not text.strip():
        return None
    from gcs.mavlink.link import parse_signing_key

    return parse_signing_key(text)
