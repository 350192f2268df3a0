"""Sorties by PyVRP (MIT): hybrid genetic search for the capacitated / battery-limited case.

Two models, both for one drone's chain of sorties (the caller deals them to the drones):
- one depot: every PyVRP route is one sortie, with the tank as capacity and the battery as
  the route's shift duration (flight time + service time);
- several depots, no battery limit: one vehicle from home back home that may reload its tank
  at any depot (PyVRP's multi-trip reload depots); each trip is a sortie.
PyVRP works in integers: millimetres, milliseconds and millilitres, rounded so that a plan
feasible for PyVRP is feasible in floating point too (every sortie is re-checked anyway).
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import pyvrp
from pyvrp.stop import MaxIterations, MaxRuntime, MultipleCriteria, NoImprovement

from planner.sorties_split import Trip

if TYPE_CHECKING:
    from planner.sorties_problem import SortieProblem

IntArray = npt.NDArray[np.int64]

log = logging.getLogger(__name__)

DEFAULT_ITERATIONS = 1_000  # PyVRP iterations at most
NO_IMPROVEMENT = 300  # ... and at most this many without a better plan
DEFAULT_CAP_S = 3.0  # wall-clock cap without a time limit


def pyvrp_trips(
    problem: SortieProblem, initial: list[Trip], *, seed: int, time_limit_s: float | None
) -> list[Trip] | None:
    """Sorties (start depot, end depot, node ids) found by PyVRP, warm-started from
    ``initial``; None when the problem does not fit the models above or no feasible plan is
    found."""
    d, n = problem.n_depots, problem.n_targets
    multi_trip = d > 1
    if multi_trip and (problem.max_sortie_s is not None or problem.tank_l is None):
        return None
    if not multi_trip and problem.tank_l is None and problem.max_sortie_s is None:
        return None
    cost = problem.search_cost  # inf (no path) is a finite penalty there
    scaled = np.multiply(cost, 1000.0)  # one float buffer reused: these are (d + n)^2
    distance = np.rint(scaled, out=scaled).astype(np.int64)
    np.multiply(cost, 1000.0 / problem.speed_m_s, out=scaled)
    duration = np.ceil(scaled, out=scaled).astype(np.int64)
    del scaled
    locations = [pyvrp.Location(x=0.0, y=0.0) for _ in range(d + n)]
    depots = [pyvrp.Depot(location=k) for k in range(d)]
    clients = [
        pyvrp.Client(
            location=d + i,
            delivery=[math.ceil(problem.demand_l[i] * 1000.0 - 1e-6)],
            service_duration=math.ceil(problem.service_arr[i] * 1000.0),
        )
        for i in range(n)
    ]
    tank_ml = 0 if problem.tank_l is None else math.floor(problem.tank_l * 1000.0 + 1e-6)
    capacity = [tank_ml] if problem.tank_l is not None else [sum(c.delivery[0] for c in clients)]
    shift = np.iinfo(np.int64).max
    if problem.max_sortie_s is not None:
        shift = math.floor(problem.max_sortie_s * 1000.0)
    if multi_trip:
        vehicle = pyvrp.VehicleType(
            num_available=1, capacity=capacity, reload_depots=list(range(d))
        )
    else:
        vehicle = pyvrp.VehicleType(num_available=n, capacity=capacity, shift_duration=shift)
    data = pyvrp.ProblemData(
        locations=locations,
        clients=clients,
        depots=depots,
        vehicle_types=[vehicle],
        # pyvrp's stubs spell the matrix type np.ndarray[int] (an int *shape* parameter).
        distance_matrices=[distance],  # type: ignore[list-item]
        duration_matrices=[duration],  # type: ignore[list-item]
    )
    del distance, duration  # ProblemData holds its own copies
    start = _initial_solution(data, initial, d, multi_trip)
    limit = DEFAULT_CAP_S if time_limit_s is None else time_limit_s
    stop = MultipleCriteria(
        [MaxIterations(DEFAULT_ITERATIONS), NoImprovement(NO_IMPROVEMENT), MaxRuntime(limit)]
    )
    result = pyvrp.solve(
        data, stop, seed=seed, collect_stats=False, display=False, initial_solution=start
    )
    if not result.is_feasible():
        log.info("PyVRP found no feasible sortie plan")
        return None
    return _trips(result.best, d)


def _initial_solution(
    data: pyvrp.ProblemData, initial: list[Trip], d: int, multi_trip: bool
) -> pyvrp.Solution | None:
    try:
        if not multi_trip:
            return pyvrp.Solution(data, [[int(v) - d for v in nodes] for _, _, nodes in initial])
        acts: list[pyvrp.Activity] = []
        for k, (_, end, nodes) in enumerate(initial):
            acts.extend(pyvrp.Activity(f"C{int(v) - d}") for v in nodes)
            if k < len(initial) - 1:
                acts.append(pyvrp.Activity(f"D{end}"))
        route = pyvrp.Route(data, acts, 0)
        return pyvrp.Solution(data, [route])
    except (ValueError, RuntimeError) as exc:  # an unusable warm start is not an error
        log.debug("PyVRP warm start rejected: %s", exc)
        return None


def _trips(solution: pyvrp.Solution, d: int) -> list[Trip]:
    trips: list[Trip] = []
    for route in solution.routes():
        where = route.start_depot()
        current: list[int] = []
        for act in route:
            if act.is_client():
                current.append(d + act.idx)
            elif act.is_depot() and current:
                trips.append((where, act.idx, np.array(current, dtype=np.int64)))
                where, current = act.idx, []
            elif act.is_depot():
                where = act.idx
        if current:
            trips.append((where, route.end_depot(), np.array(current, dtype=np.int64)))
    return trips
