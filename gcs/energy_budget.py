"""Battery budget of a route, from the simulator's energy model.

The sortie solver limits each sortie by flight time; what a battery limits is energy. This
module closes the gap: it estimates every sortie's energy with `sim.energy.sortie_energy_wh`
(the same airframe, speed profile, hover and falling tank mass the simulator flies), starts
from the time limit the usable battery allows at full-tank power, and tightens that limit until
every sortie fits the usable energy (battery less its reserve). It is the ground station's own
estimate: the simulator is used as a model here, not flown (that is `gcs validate`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from planner.errors import CapacityError
from planner.route import Route, RouteSortie
from sim.energy import cruise_power_w, hover_power_w, sortie_energy_wh
from sim.params import AIRFRAMES, Airframe

_MAX_REPLANS = 5
_MARGIN = 0.97  # aim a little below the limit when tightening, so one more pass rarely fails


def airframe_for(name: str, battery_wh: float | None = None) -> Airframe:
    """The named airframe (sim.params.AIRFRAMES), with its battery replaced when given."""
    if name not in AIRFRAMES:
        raise CapacityError(f"unknown airframe {name!r} (use {', '.join(AIRFRAMES)})")
    airframe = AIRFRAMES[name]
    if battery_wh is None:
        return airframe
    if not (math.isfinite(battery_wh) and battery_wh > 0):
        raise CapacityError(f"battery capacity must be > 0 Wh, got {battery_wh}")
    return dataclasses.replace(airframe, battery_wh=battery_wh)


def sortie_energy(
    route: Route, sortie: RouteSortie, airframe: Airframe, tank_l: float | None
) -> float:
    """Estimated energy (Wh) of one sortie: takeoff, every leg, the hover and spray at each
    target (the tank lighter after each), landing. tank_l: litres loaded (default: the
    sortie's own litres)."""
    points = [sortie.legs[0].path_enu[:1]]
    holds: list[np.ndarray] = [np.zeros(1)]
    sprays: list[np.ndarray] = [np.zeros(1)]
    for k, leg in enumerate(sortie.legs):
        tail = leg.path_enu[1:]
        hold = np.zeros(len(tail))
        spray = np.zeros(len(tail))
        if k < len(sortie.target_index):
            target = sortie.target_index[k]
            hold[-1] = route.hover_s[target]
            spray[-1] = route.dose_l[target]
        points.append(tail)
        holds.append(hold)
        sprays.append(spray)
    loaded = sortie.litres if tank_l is None else tank_l
    return sortie_energy_wh(
        airframe,
        np.vstack(points),
        speed_m_s=route.speed_m_s,
        hold_s=np.concatenate(holds),
        spray_l=np.concatenate(sprays),
        tank_l=min(loaded, airframe.tank_capacity_l),
        takeoff_up_m=float(route.home_enu[2]),
    )


def full_tank_time_limit_s(airframe: Airframe, speed_m_s: float) -> float:
    """Flight time the usable battery allows at the higher of hover and cruise power with a
    full tank: a first, safe guess of the sortie limit."""
    power = max(hover_power_w(airframe, pumping=True), cruise_power_w(airframe, speed_m_s))
    return airframe.usable_energy_wh * 3600.0 / power


def fit_battery(
    plan: Callable[[float | None], Route],
    airframe: Airframe,
    *,
    speed_m_s: float,
    tank_l: float | None,
    max_sortie_s: float | None = None,
    replan: bool = True,
) -> tuple[Route, tuple[float, ...]]:
    """Plan with `plan(time_limit_s)` until every sortie's energy fits the usable battery;
    returns the route and the energy (Wh) of each sortie."""
    usable = airframe.usable_energy_wh
    limit = full_tank_time_limit_s(airframe, speed_m_s)
    if max_sortie_s is not None:
        limit = min(limit, max_sortie_s)
    try:
        route = plan(limit if replan else max_sortie_s)
    except CapacityError as exc:
        if not replan or (max_sortie_s is not None and max_sortie_s <= limit):
            raise  # the operator's own time limit, not the battery
        raise CapacityError(
            f"the {airframe.battery_wh:.0f} Wh battery ({usable:.0f} Wh above its "
            f"{airframe.battery_reserve_pct:.0f} % reserve, about {limit:.0f} s of flight) is "
            f"too small: {exc}"
        ) from exc
    for _ in range(_MAX_REPLANS):
        energies = tuple(sortie_energy(route, s, airframe, tank_l) for s in route.sorties)
        worst = max(energies) / usable
        if worst <= 1.0:
            return route, energies
        if not replan:
            break
        limit *= _MARGIN / worst
        route = plan(limit)
    raise CapacityError(
        f"a sortie needs {max(energies):.0f} Wh but the {airframe.name} battery gives "
        f"{usable:.0f} Wh above its {airframe.battery_reserve_pct:.0f} % reserve: use a bigger "
        "battery (--battery), a smaller tank, or split the field"
    )
