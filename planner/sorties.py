"""Sorties: the targets split into trips that fit the tank and the battery, over one or more
drones, with refill points.

Model and assumptions (what a field operator should know):
- Nodes 0..d-1 of the cost matrix are depots: 0 is home, where every drone starts and ends;
  the others are refill points. Refilling the tank and swapping the battery are both possible
  at every depot, so a sortie may end at any depot and the next one start from there.
- A sortie's flight time is its length / speed plus the service (hover + spray) time of its
  targets; the battery limit applies to each sortie, depot to depot. Time on the ground at a
  depot is not counted; a drone's working time is the sum of its sorties' flight times.
- Method: route first, cluster second. A giant tour over home + targets (``planner.tsp``,
  both directions tried) is split optimally into feasible sorties by dynamic programming;
  each sortie's own order is then re-optimised. For several drones, "distance" deals the
  home-to-home blocks of that split to the drones (longest first, to the least busy drone);
  "makespan" also cuts the giant tour into K consecutive parts minimising the longest working
  time, and keeps whichever plan finishes sooner. Where it applies, PyVRP's hybrid genetic
  search (warm-started from the split) is a further candidate; the best plan wins.
- With one drone and no tank or battery limit the plan is exactly ``tsp.solve`` over home and
  the targets (other depots unused).
- Drones are numbered 0..K-1. A drone is never sent out empty: with fewer trips than drones
  (say 3 drones for 2 targets) the extra drones stay idle and have no sortie; the flying ones
  are always drones 0..m-1 (``SortiePlan.drones_flying`` = m).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np
import numpy.typing as npt

from planner import tsp
from planner.errors import CapacityError, SortieTimeError, TourError
from planner.sorties_polish import polish as _polish
from planner.sorties_polish import trip_length as _trip_length
from planner.sorties_problem import SortieProblem
from planner.sorties_pyvrp import pyvrp_trips
from planner.sorties_split import Trip, home_costs, min_max_partition, split_from

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

@dataclass(frozen=True, slots=True, kw_only=True)
class Sortie:
    """One trip of one drone: from ``start_depot`` through ``targets`` (target indices 0..n-1
    in visiting order) to ``end_depot``."""

    drone: int
    start_depot: int
    end_depot: int
    targets: tuple[int, ...]
    litres: float
    length_m: float
    flight_time_s: float

    def __post_init__(self) -> None:
        if self.drone < 0 or self.start_depot < 0 or self.end_depot < 0:
            raise CapacityError(f"sortie with a negative drone or depot index: {self}")
        if not self.targets:
            raise CapacityError("a sortie must visit at least one target")
        if min(self.litres, self.length_m, self.flight_time_s) < 0.0:
            raise CapacityError(f"sortie with negative litres, length or time: {self}")


@dataclass(frozen=True, slots=True, kw_only=True)
class SortiePlan:
    """All sorties (per drone in flying order); total ``length_m``; ``makespan_s`` the longest
    drone working time; the ``solver`` that made it.

    Only drones that fly have sorties, and they are the first ones: with m flying drones the
    sorties use drone numbers 0..m-1 exactly, and drones m..K-1 of the problem stay idle (no
    sortie at all; this happens when there are fewer trips than drones, e.g. 3 drones for 2
    targets)."""

    sorties: tuple[Sortie, ...]
    length_m: float
    makespan_s: float
    solver: str

    def __post_init__(self) -> None:
        if not math.isfinite(self.length_m) or not math.isfinite(self.makespan_s):
            raise CapacityError("sortie plan length and makespan must be finite")
        flying = sorted({s.drone for s in self.sorties})
        if flying != list(range(len(flying))):
            raise CapacityError(f"flying drones must be numbered 0..m-1, got {flying}")

    @property
    def drones_flying(self) -> int:
        """How many drones have at least one sortie (they are drones 0..drones_flying-1)."""
        return len({s.drone for s in self.sorties})

    def drone_sorties(self, drone: int) -> tuple[Sortie, ...]:
        """The sorties of one drone, in flying order."""
        return tuple(s for s in self.sorties if s.drone == drone)


def solve_sorties(
    problem: SortieProblem,
    *,
    seed: int = 0,
    time_limit_s: float | None = 1.0,
    use_pyvrp: bool = True,
) -> SortiePlan:
    """Plan the sorties of ``problem``; raises CapacityError when no plan can exist.

    ``time_limit_s`` caps the giant-tour search and, separately, PyVRP (None: fixed budgets,
    PyVRP capped at a few seconds). ``use_pyvrp`` adds PyVRP's plan as a candidate where it
    applies (see planner.sorties_pyvrp); the shorter (or sooner, for "makespan") plan wins.
    ``SortiePlan.solver`` names the TSP method and the split, e.g. "ils", "ils+split+deal".
    """
    d, n = problem.n_depots, problem.n_targets
    cost = problem.search_cost
    nodes = np.concatenate(([0], np.arange(d, d + n)))
    tour = tsp.solve(
        cost if d == 1 else cost[np.ix_(nodes, nodes)],
        method=problem.tsp_method,
        seed=seed,
        time_limit_s=time_limit_s,
        is_cost=True,
    )
    seq0 = nodes[tour.order[1:]]
    unlimited = problem.tank_l is None and problem.max_sortie_s is None
    direct = math.isfinite(_trip_length(problem, 0, 0, seq0))  # no leg without a path
    if unlimited and problem.n_drones == 1 and direct:
        sortie = _make_sortie(problem, 0, 0, 0, seq0, tour.length)
        return SortiePlan(
            sorties=(sortie,),
            length_m=tour.length,
            makespan_s=sortie.flight_time_s,
            solver=tour.method,
        )
    best: SortiePlan | None = None
    warm: list[Trip] = []
    memo: dict[object, Trip] = {}
    for seq in (seq0, seq0[::-1].copy()):
        trips, plans = _plans_for(problem, seq, seed, memo)
        if not warm or _total(problem, trips) < _total(problem, warm):
            warm = trips
        for plan in plans:
            if best is None or _key(problem, plan) < _key(problem, best):
                best = plan
    if best is None:
        raise SortieTimeError("no split of the targets fits the tank and the battery")
    if use_pyvrp:
        found = pyvrp_trips(problem, warm, seed=seed, time_limit_s=time_limit_s)
        if found is not None and _feasible(problem, found):
            polished = [_polish(problem, t, seed, memo) for t in found]
            plan = _deal_blocks(problem, polished, "pyvrp")
            if _key(problem, plan) < _key(problem, best):
                best = plan
    return replace(best, solver=f"{tour.method}+{best.solver}")


def _key(problem: SortieProblem, plan: SortiePlan) -> tuple[float, float]:
    if problem.objective == "makespan":
        return (round(plan.makespan_s, 6), plan.length_m)
    return (round(plan.length_m, 6), plan.makespan_s)


def _limits(problem: SortieProblem) -> tuple[float, float]:
    tank = math.inf if problem.tank_l is None else problem.tank_l
    battery = math.inf if problem.max_sortie_s is None else problem.max_sortie_s
    return tank, battery


def _arrays(problem: SortieProblem, seq: IntArray) -> tuple[FloatArray, FloatArray]:
    idx = seq - problem.n_depots
    return problem.demand_l[idx].copy(), problem.service_arr[idx].copy()


def _split(problem: SortieProblem, seq: IntArray, a: int, b: int) -> list[Trip]:
    """Sorties (start depot, end depot, node ids) of the best home-to-home split of seq[a:b]."""
    if a == b:
        return []
    demand, service = _arrays(problem, seq)
    tank, battery = _limits(problem)
    best, from_j, from_dep = split_from(
        problem.cost_m, seq, demand, service, problem.n_depots, a, tank, battery,
        problem.speed_m_s,
    )  # fmt: skip
    if not math.isfinite(best[b, 0]):
        raise SortieTimeError("no split of the targets fits the tank and the battery")
    trips: list[Trip] = []
    j, dep = b, 0
    while j > a:
        k, prev = int(from_j[j, dep]), int(from_dep[j, dep])
        trips.append((prev, dep, seq[k:j]))
        j, dep = k, prev
    return trips[::-1]


def _plans_for(
    problem: SortieProblem, seq: IntArray, seed: int, memo: dict[object, Trip]
) -> tuple[list[Trip], list[SortiePlan]]:
    """The distance split of ``seq`` and the plans made from it."""
    n = seq.shape[0]
    trips = [_polish(problem, t, seed, memo) for t in _split(problem, seq, 0, n)]
    plans = [_deal_blocks(problem, trips, "split")]
    if problem.objective == "makespan" and problem.n_drones > 1:
        demand, service = _arrays(problem, seq)
        tank, battery = _limits(problem)
        metres = home_costs(
            problem.cost_m, seq, demand, service, problem.n_depots, tank, battery,
            problem.speed_m_s,
        )  # fmt: skip
        cum = np.concatenate(([0.0], np.cumsum(service)))
        seconds = metres / problem.speed_m_s + (cum[None, :] - cum[:, None])
        cuts = min_max_partition(seconds, problem.n_drones)
        per_drone = [
            [_polish(problem, t, seed, memo) for t in _split(problem, seq, int(a), int(b))]
            for a, b in itertools.pairwise(cuts)
        ]
        plans.append(_assemble(problem, per_drone, "split+partition"))
    return trips, plans


def _total(problem: SortieProblem, trips: list[Trip]) -> float:
    return sum(_trip_length(problem, *t) for t in trips)


def _feasible(problem: SortieProblem, trips: list[Trip]) -> bool:
    """Every target once, a chain from home to home, every sortie within tank and battery."""
    tank, battery = _limits(problem)
    seen = np.concatenate([t[2] for t in trips]) if trips else np.empty(0, dtype=np.int64)
    d = problem.n_depots
    if not np.array_equal(np.sort(seen), np.arange(d, d + problem.n_targets)):
        return False
    where = 0
    for start, end, nodes in trips:
        s = _make_sortie(problem, 0, start, end, nodes)
        if start != where or s.litres > tank + 1e-9 or not s.flight_time_s <= battery + 1e-9:
            return False
        where = end
    return where == 0


def _deal_blocks(problem: SortieProblem, trips: list[Trip], name: str) -> SortiePlan:
    """Deal the home-to-home blocks of one split to the drones: longest first to the least
    busy drone, then single moves and swaps of blocks that shorten the busiest drone's day."""
    blocks: list[list[Trip]] = []
    for trip in trips:
        if not blocks or blocks[-1][-1][1] == 0:
            blocks.append([])
        blocks[-1].append(trip)
    times = np.array([_block_time(problem, blk) for blk in blocks])
    owner = np.zeros(len(blocks), dtype=np.int64)
    busy = np.zeros(problem.n_drones)
    for b in np.argsort(-times, kind="stable"):
        owner[b] = int(np.argmin(busy))
        busy[owner[b]] += times[b]
    if problem.n_drones > 1:
        _rebalance(times, owner, busy)
    per_drone: list[list[Trip]] = [[] for _ in range(problem.n_drones)]
    for b, block in enumerate(blocks):
        per_drone[int(owner[b])].extend(block)
    return _assemble(problem, per_drone, name if problem.n_drones == 1 else f"{name}+deal")


def _rebalance(times: FloatArray, owner: IntArray, busy: FloatArray) -> None:
    """Improve the block-to-drone assignment in place until no move or swap lowers the
    busiest drone's time (each accepted change strictly lowers the pair's maximum)."""
    for _ in range(10 * len(times) + 10):
        top = int(np.argmax(busy))
        improved = False
        for b in np.flatnonzero(owner == top):
            for other in range(busy.shape[0]):
                if other == top:
                    continue
                if busy[other] + times[b] < busy[top] - 1e-9:  # move b to the other drone
                    owner[b] = other
                    busy[top] -= times[b]
                    busy[other] += times[b]
                    improved = True
                    break
                for c in np.flatnonzero(owner == other):  # swap b with a shorter block c
                    delta = times[b] - times[c]
                    if delta > 1e-9 and busy[other] + delta < busy[top] - 1e-9:
                        owner[b], owner[c] = other, top
                        busy[top] -= delta
                        busy[other] += delta
                        improved = True
                        break
                if improved:
                    break
            if improved:
                break
        if not improved:
            return


def _block_time(problem: SortieProblem, block: list[Trip]) -> float:
    return sum(_make_sortie(problem, 0, *t).flight_time_s for t in block)


def _assemble(problem: SortieProblem, per_drone: list[list[Trip]], solver: str) -> SortiePlan:
    """The plan of per-drone trip lists; drones with no trip stay idle and the flying ones are
    renumbered 0..m-1 in order (so an idle drone never sits between two flying ones)."""
    sorties: list[Sortie] = []
    busy = [0.0]
    for drone, trips in enumerate(t for t in per_drone if t):
        made = [_make_sortie(problem, drone, *t) for t in trips]
        sorties.extend(made)
        busy.append(sum(s.flight_time_s for s in made))
    length = sum(s.length_m for s in sorties)
    return SortiePlan(sorties=tuple(sorties), length_m=length, makespan_s=max(busy), solver=solver)


def _make_sortie(
    problem: SortieProblem,
    drone: int,
    start: int,
    end: int,
    nodes: IntArray,
    length_m: float | None = None,
) -> Sortie:
    idx = np.asarray(nodes, dtype=np.int64) - problem.n_depots
    if idx.size == 0 or idx.min() < 0:
        raise TourError(f"sortie visits a depot as a target: {nodes}")
    length = _trip_length(problem, start, end, nodes) if length_m is None else length_m
    flight = length / problem.speed_m_s + float(problem.service_arr[idx].sum())
    return Sortie(
        drone=drone,
        start_depot=start,
        end_depot=end,
        targets=tuple(int(i) for i in idx),
        litres=float(problem.demand_l[idx].sum()),
        length_m=float(length),
        flight_time_s=flight,
    )
