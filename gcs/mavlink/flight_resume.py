"""The mission that finishes a stopped spraying flight: every plant still unsprayed, once.

`resume_mission(mission, sprayed_ids)` starts with a fresh take-off over home (the original
mission's NAV_TAKEOFF and its DO_CHANGE_SPEED), then flies to the first unsprayed plant and on
through the rest of the original mission (its paths, refill stops and return), with the pump
items of plants already sprayed taken out and their hover cut to nothing. The way to the first
unsprayed plant:

- `leg` given (the planner: gcs.commands.fly plans it over the DEM and obstacles with
  planner.paths.plan_leg): its waypoints from the take-off point straight to that plant's
  arrival waypoint, then the original mission from there;
- otherwise the original mission's own path from home through the plants already sprayed,
  without spraying them: longer, but every leg of it was planned clear of the terrain and the
  obstacles.

This follows QGroundControl's "resume mission" (MissionManager::generateResumeMission: home, the
NAV_TAKEOFF and the camera/speed/fence DO items met before the resume item, then every item from
it on; refused when the mission has a DO_JUMP) made plant-aware: QGC resumes at the last item
current in mission mode and flies straight there from the take-off; here the resume point is
the first plant the vehicle did not report sprayed, and the way there is planned or known.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from gcs.errors import GcsError
from gcs.mission.items import MavCmd, Mission, MissionItem, is_spray_on, spray_on_indices

__all__ = ["ResumePlan", "planner_leg", "resume_mission"]

_NAV_LAST = 95
#: leg(from_item, to_item) -> the waypoint items to fly between them (neither end included)
Leg = Callable[[MissionItem, MissionItem], Sequence[MissionItem]]


def _is_spray_off(item: MissionItem) -> bool:
    return (
        item.command in (MavCmd.DO_SPRAYER, MavCmd.DO_SET_SERVO, MavCmd.DO_SET_RELAY)
        and not is_spray_on(item)
    )


class ResumePlan:
    """The resumed mission and what it does (for the operator's summary)."""

    def __init__(self, mission: Mission, first_id: str, remaining: int, via: str) -> None:
        self.mission = mission
        self.first_id = first_id
        self.remaining = remaining
        self.via = via  # "planner" or "original path"


def resume_mission(
    mission: Mission, sprayed_ids: Sequence[str], *, leg: Leg | None = None
) -> ResumePlan:
    """See the module docstring. GcsError when every plant is sprayed or the mission has no
    plants named (a .plan written by `gcs plan` names them)."""
    items = mission.items
    ons = spray_on_indices(items)
    if not ons:
        raise GcsError("the mission has no spray items: nothing to resume")
    if len(mission.spray_targets) != len(ons):
        raise GcsError(
            "the mission does not name the plant of each spray item (plan it with gcs plan): "
            "cannot tell which are sprayed"
        )
    done = set(sprayed_ids)
    ids = [t.target_id for t in mission.spray_targets]
    todo = [k for k, target_id in enumerate(ids) if target_id not in done]
    if not todo:
        raise GcsError("every plant of the mission is sprayed already: nothing to resume")
    if any(i.command == MavCmd.DO_JUMP for i in items):
        raise GcsError("the mission has a DO_JUMP: which items were flown is not known")
    if items[0].command != MavCmd.NAV_TAKEOFF:
        raise GcsError("the mission does not start with a take-off: cannot build a fresh start")
    head = [items[0]]
    if len(items) > 1 and items[1].command == MavCmd.DO_CHANGE_SPEED:
        head.append(items[1])
    first = todo[0]
    on = ons[first]
    arrival = max(j for j in range(on) if items[j].command <= _NAV_LAST)
    start = len(head) if leg is None else arrival
    skip: set[int] = set()
    unhold: set[int] = set()
    for k, idx in enumerate(ons):
        if ids[k] not in done or idx < start:
            continue
        skip.add(idx)
        hold = next(j for j in range(idx + 1, len(items)) if items[j].command <= _NAV_LAST)
        unhold.add(hold)
        off = next((j for j in range(hold + 1, len(items)) if _is_spray_off(items[j])), None)
        if off is not None:
            skip.add(off)
    rest: list[MissionItem] = []
    for j in range(start, len(items)):
        if j in skip:
            continue
        item = items[j]
        rest.append(replace(item, param1=0.0) if j in unhold else item)
    via = "original path"
    between: Sequence[MissionItem] = ()
    if leg is not None:
        between = leg(items[0], items[arrival])
        via = "planner"
    remaining = [mission.spray_targets[k] for k in todo if ons[k] >= start]
    resumed = replace(mission, items=(*head, *between, *rest), spray_targets=tuple(remaining))
    return ResumePlan(resumed, ids[first], len(remaining), via)


def planner_leg(
    mission: Mission,
    *,
    dem_path: str | Path,
    obstacles_path: str | Path | None = None,
    clearance_m: float = 1.0,
    voxel_m: float = 0.5,
    margin_m: float = 30.0,
) -> Leg:
    """A `leg` for resume_mission that plans the way with the planner (planner.paths.plan_leg
    over a voxel grid of the DEM and obstacles around both ends, with `clearance_m`), then
    writes its inner points as waypoints in the goal item's altitude frame."""
    from gcs.mission.build import waypoint_items
    from gcs.validate.judge import planned_enu
    from gcs.validate.run import mission_area_enu
    from planner.obstacles import read_obstacles
    from planner.paths import plan_leg
    from planner.terrain import load_dem
    from planner.voxels import voxelize

    home = (mission.home_lat_deg, mission.home_lon_deg)
    terrain = load_dem(dem_path, home_lat_lon=home, area_enu=mission_area_enu(mission))
    obstacles = read_obstacles(obstacles_path, terrain.origin) if obstacles_path else None

    def enu(item: MissionItem) -> np.ndarray:
        if not item.has_position:
            item = replace(item, lat_deg=home[0], lon_deg=home[1])
        flat = replace(item, command=int(MavCmd.NAV_WAYPOINT))
        one = Mission(items=(flat,), home_lat_deg=home[0], home_lon_deg=home[1],
                      home_alt_m=terrain.origin.alt_m)  # fmt: skip
        return np.asarray(planned_enu(one, terrain)[0], dtype=np.float64)

    def leg(start: MissionItem, goal: MissionItem) -> Sequence[MissionItem]:
        a, b = enu(start), enu(goal)
        x0, y0, x1, y1 = terrain.bounds
        lo = np.minimum(a[:2], b[:2]) - margin_m
        hi = np.maximum(a[:2], b[:2]) + margin_m
        area = (max(lo[0], x0 + 0.5), max(lo[1], y0 + 0.5), min(hi[0], x1 - 0.5),
                min(hi[1], y1 - 0.5))  # fmt: skip
        grid = voxelize(terrain, obstacles, voxel_m=voxel_m, clearance_h_m=clearance_m,
                        clearance_v_m=clearance_m, area_enu=area,
                        top_m=float(max(a[2], b[2])) + 10.0)  # fmt: skip
        path = plan_leg(grid, a, b, terrain=terrain, obstacles=obstacles, name="the first "
                        "unsprayed plant").points_enu  # fmt: skip
        acceptance = goal.param2 if goal.param2 > 0 else 0.5
        return waypoint_items(
            path[1:-1], origin=terrain.origin, frame=goal.frame,
            home_ground_amsl_m=terrain.origin.alt_m, terrain_height_at=terrain.height_at,
            acceptance_m=acceptance,
        )  # fmt: skip

    return leg
