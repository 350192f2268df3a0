"""Validation of a sortie problem, with messages naming the target or value at fault."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from planner.errors import CapacityError, SortieTimeError, TourError

FloatArray = npt.NDArray[np.float64]


def check_problem(
    *,
    cost_m: npt.ArrayLike,
    demand_l: npt.ArrayLike,
    n_depots: int,
    tank_l: float | None,
    speed_m_s: float,
    service_s: npt.ArrayLike | float,
    max_sortie_s: float | None,
    n_drones: int,
    target_ids: tuple[str, ...] | None = None,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Validated (cost (d + n, d + n), demand (n,), service (n,)) float64 arrays.

    ``inf`` costs mark pairs with no path; every target must be reachable from some depot.
    ``target_ids`` (n,) names the targets in messages (by position 0..n-1 without them).
    Raises TourError for a malformed cost matrix, CapacityError for impossible limits.
    """
    cost = np.array(cost_m, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1]:
        raise TourError(f"cost matrix must be square, got shape {cost.shape}")
    bad = np.argwhere(np.isnan(cost) | (cost < 0.0))
    if bad.size:
        i, j = bad[0]
        raise TourError(f"cost from node {i} to node {j} is not a metres value >= 0 (or inf)")
    if n_drones < 1:
        raise CapacityError(f"at least one drone is needed, got {n_drones}")
    if n_depots < 1:
        raise CapacityError(f"at least one depot (home) is needed, got {n_depots}")
    if not speed_m_s > 0.0 or not math.isfinite(speed_m_s):
        raise CapacityError(f"speed must be > 0 m/s, got {speed_m_s}")
    demand = np.array(demand_l, dtype=np.float64).reshape(-1)
    n = demand.shape[0]
    if n < 1:
        raise CapacityError("no targets to spray")
    if cost.shape[0] != n_depots + n:
        raise TourError(
            f"cost matrix is {cost.shape[0]} x {cost.shape[0]} but there are {n_depots} depots "
            f"and {n} targets"
        )
    if target_ids is not None and len(target_ids) != n:
        raise CapacityError(f"{len(target_ids)} target ids given for {n} targets")

    def name(i: int | np.integer) -> str:
        return f"target {i}" if target_ids is None else f"target {target_ids[i]}"

    for i in np.flatnonzero(~np.isfinite(demand) | (demand < 0.0)):
        raise CapacityError(f"{name(i)} has an invalid dose {demand[i]} l (must be >= 0)")
    service = np.broadcast_to(np.array(service_s, dtype=np.float64), (n,)).copy()
    for i in np.flatnonzero(~np.isfinite(service) | (service < 0.0)):
        raise CapacityError(f"{name(i)} has an invalid service time {service[i]} s")
    depots = np.arange(n_depots)
    targets = np.arange(n_depots, n_depots + n)
    out = cost[np.ix_(depots, targets)].min(axis=0)
    back = cost[np.ix_(targets, depots)].min(axis=1)
    for i in np.flatnonzero(~np.isfinite(out) | ~np.isfinite(back)):
        raise CapacityError(f"{name(i)} cannot be reached from any depot and back (no path)")
    if tank_l is not None:
        if not tank_l > 0.0 or not math.isfinite(tank_l):
            raise CapacityError(f"tank must be > 0 l, got {tank_l}")
        for i in np.flatnonzero(demand > tank_l + 1e-9):
            raise CapacityError(f"{name(i)} needs {demand[i]} l, more than the {tank_l} l tank")
    if max_sortie_s is not None:
        if not max_sortie_s > 0.0 or not math.isfinite(max_sortie_s):
            raise CapacityError(f"battery flight time must be > 0 s, got {max_sortie_s}")
        need_s = (out + back) / speed_m_s + service
        for i in np.flatnonzero(need_s > max_sortie_s + 1e-9):
            raise SortieTimeError(
                f"{name(i)} needs {need_s[i]:.1f} s of flight from the nearest depot and back, "
                f"more than the {max_sortie_s:.1f} s battery"
            )
    return cost, demand, service
