"""Re-optimising the order of the targets inside one sortie (after the split or PyVRP)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from planner import tsp

if TYPE_CHECKING:
    from planner.sorties_problem import SortieProblem
    from planner.sorties_split import Trip

IntArray = npt.NDArray[np.int64]


def polish(problem: SortieProblem, trip: Trip, seed: int, memo: dict[object, Trip]) -> Trip:
    """Re-optimise the order of the targets inside a sortie; ``memo`` keeps the sorties
    already polished in this solve. The whole giant tour is left as it is."""
    start, end, nodes = trip
    if nodes.shape[0] < 2 or (start == end and nodes.shape[0] < 3):
        return trip
    if start == end and nodes.shape[0] == problem.n_targets:
        return trip
    key = (start, end, frozenset(nodes.tolist()))
    if key not in memo:
        memo[key] = polished(problem, start, end, nodes, seed)
    return memo[key]


def polished(problem: SortieProblem, start: int, end: int, nodes: IntArray, seed: int) -> Trip:
    """The best order found by planner.tsp. A depot-to-other-depot sortie is a path: solved
    as a tour with the closing edge end -> start free and every other edge dearer by M, so
    that the best tour always uses it (M = k * the largest cost, k cities)."""
    method = problem.tsp_method
    if start == end:
        sub = np.concatenate(([start], nodes))
        sub_cost = problem.search_cost[np.ix_(sub, sub)]
        tour = tsp.solve(sub_cost, method=method, seed=seed, is_cost=True)
        best = sub[tour.order[1:]]
    else:
        sub = np.concatenate(([start], nodes, [end]))
        cost = problem.search_cost[np.ix_(sub, sub)]
        k = sub.shape[0]
        cost = cost + k * max(float(cost.max()), 1.0)
        np.fill_diagonal(cost, 0.0)
        cost[0, k - 1] = cost[k - 1, 0] = 0.0
        order = tsp.solve(cost, method=method, seed=seed, is_cost=True).order
        if order[-1] == k - 1:
            best = sub[order[1:-1]]
        elif order[1] == k - 1:
            best = sub[order[2:][::-1]]
        else:
            return start, end, nodes
    if trip_length(problem, start, end, best) < trip_length(problem, start, end, nodes) - 1e-9:
        return start, end, best
    return start, end, nodes


def trip_length(problem: SortieProblem, start: int, end: int, nodes: IntArray) -> float:
    c = problem.cost_m
    path = np.concatenate(([start], nodes, [end]))
    return float(c[path[:-1], path[1:]].sum())
