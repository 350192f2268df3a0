"""Battery budget of a route, from the simulator's energy model.

The sortie solver limits each sortie by flight time; what a battery limits is energy. This
module closes the gap: it estimates every sortie's energy with `sim.energy.sortie_energy_wh`
(the same airframe, speed profile, hover and falling tank mass the simulator flies), starts
from the time limit the usable battery allows at full-tank power, and tightens that limit until
every sortie fits the usable energy (battery less its reserve). It is the ground station's own
estimate: the simulator is used as a model here, not flown (that is `gcs validate`).

The speed profile is the one the mission is flown with by ArduCopter (and the SITL, which
follows it): every waypoint without a hover time is a fast waypoint, passed at the corner
speed its turn and WPNAV_RADIUS allow (sim.guidance.corner_speed_m_s); the targets' hovers are
stops; a drone's last sortie ends with the mission's RTL, which climbs to RTL_ALT over home
before it lands (ModeRTL), the others with a landing where they end.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable

import numpy as np

from planner.errors import CapacityError, SortieTimeError
from planner.route import Route, RouteSortie
from sim.energy import cruise_power_w, hover_power_w, sortie_energy_wh, sortie_time_s
from sim.params import AIRFRAMES, Airframe
from sim.sitl.autopilot import AutopilotConfig

_SITL = AutopilotConfig()
WP_RADIUS_M = _SITL.acceptance_m  # WPNAV_RADIUS the missions are flown with (the SITL's)
RTL_ALT_M = _SITL.rtl_alt_m  # RTL_ALT above home
_STOP_S = 1e-3  # a hover this short makes a waypoint a stop (the one before the RTL)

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


def _sortie_points(route: Route, sortie: RouteSortie) -> tuple[np.ndarray, ...]:
    """(k, 3) points of a sortie from its start depot, with the hover (s) and litres sprayed
    at each (non-zero at the targets). A drone's last sortie gets the RTL's climb over its
    last point (the mission stops there first)."""
    points = [sortie.legs[0].path_enu[:1]]
    holds: list[np.ndarray] = [np.zeros(1)]
    sprays: list[np.ndarray] = [np.zeros(1)]
    for k, leg in enumerate(sortie.legs):
        tail = leg.path_enu[1:]
        hold = np.zeros(len(tail))
        spray = np.zeros(len(tail))
        if route.kind == "targets" and k < len(sortie.target_index):  # lanes: full tank, safe
            target = sortie.target_index[k]
            hold[-1] = route.hover_s[target]
            spray[-1] = route.dose_l[target]
        points.append(tail)
        holds.append(hold)
        sprays.append(spray)
    if route.sorties_of(sortie.drone)[-1] is sortie:
        last = points[-1][-1] if len(points[-1]) else points[0][0]
        rtl = np.array([last[0], last[1], max(float(route.home_enu[2]) + RTL_ALT_M, last[2])])
        if rtl[2] > last[2] + 1e-6:
            holds[-1] = holds[-1].copy()
            if len(holds[-1]):
                holds[-1][-1] = max(holds[-1][-1], _STOP_S)
            points.append(rtl[None])
            holds.append(np.zeros(1))
            sprays.append(np.zeros(1))
    return np.vstack(points), np.concatenate(holds), np.concatenate(sprays)


def sortie_energy(
    route: Route, sortie: RouteSortie, airframe: Airframe, tank_l: float | None
) -> float:
    """Estimated energy (Wh) of one sortie: takeoff, every leg, the hover and spray at each
    target (the tank lighter after each), landing. tank_l: litres loaded (default: the
    sortie's own litres)."""
    points, holds, sprays = _sortie_points(route, sortie)
    loaded = sortie.litres if tank_l is None else tank_l
    return sortie_energy_wh(
        airframe,
        points,
        speed_m_s=route.speed_m_s,
        hold_s=holds,
        spray_l=sprays,
        tank_l=min(loaded, airframe.tank_capacity_l),
        takeoff_up_m=float(route.home_enu[2]),
        wp_radius_m=WP_RADIUS_M,
    )


def sortie_time(route: Route, sortie: RouteSortie) -> float:
    """Estimated flight time (s) of one sortie as the mission is flown (takeoff, the corners
    of the fast waypoints, accelerating out of and braking into every stop, hovers, the RTL
    climb of a last sortie, landing). The one estimate `gcs plan` reports and the TUI shows."""
    points, holds, _ = _sortie_points(route, sortie)
    return sortie_time_s(
        points,
        speed_m_s=route.speed_m_s,
        hold_s=holds,
        takeoff_up_m=float(route.home_enu[2]),
        wp_radius_m=WP_RADIUS_M,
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
) -> tuple[Route, tuple[float, ...], tuple[float, ...]]:
    """Plan with `plan(time_limit_s)` until every sortie's energy fits the usable battery and
    its flight time the operator's limit (both by the simulator's models: the solver's own
    time model is kinematic and optimistic); returns the route and each sortie's energy (Wh)
    and flight time (s)."""
    usable = airframe.usable_energy_wh
    limit = full_tank_time_limit_s(airframe, speed_m_s)
    if max_sortie_s is not None:
        limit = min(limit, max_sortie_s)
    try:
        route = plan(limit if replan else max_sortie_s)
    except SortieTimeError as exc:
        if not replan or (max_sortie_s is not None and max_sortie_s <= limit):
            raise  # the operator's own time limit, not the battery
        raise CapacityError(
            f"the {airframe.battery_wh:.0f} Wh battery ({usable:.0f} Wh above its "
            f"{airframe.battery_reserve_pct:.0f} % reserve, about {limit:.0f} s of flight) is "
            f"too small: {exc}"
        ) from exc
    for _ in range(_MAX_REPLANS):
        energies = tuple(sortie_energy(route, s, airframe, tank_l) for s in route.sorties)
        times = tuple(sortie_time(route, s) for s in route.sorties)
        worst = max(energies) / usable
        if max_sortie_s is not None:
            worst = max(worst, max(times) / max_sortie_s)
        if worst <= 1.0:
            return route, energies, times
        if not replan:
            break
        limit *= _MARGIN / worst
        route = plan(limit)
    if max(energies) <= usable and max_sortie_s is not None:
        raise CapacityError(
            f"a sortie needs {max(times):.0f} s of flight, more than the {max_sortie_s:.0f} s "
            "limit (--max-flight), even after splitting: raise the limit"
        )
    raise CapacityError(
        f"a sortie needs {max(energies):.0f} Wh but the {airframe.name} battery gives "
        f"{usable:.0f} Wh above its {airframe.battery_reserve_pct:.0f} % reserve: use a bigger "
        "battery (--battery), a smaller tank, or split the field"
    )
