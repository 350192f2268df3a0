"""The sortie problem: travel costs over depots and targets, demands, service times, the tank,
the battery's time limit and the drones, checked on construction (planner.sorties_check)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner import tsp
from planner.errors import CapacityError, TourError
from planner.sorties_check import check_problem

FloatArray = npt.NDArray[np.float64]

__all__ = ["OBJECTIVES", "SortieProblem"]

OBJECTIVES = ("distance", "makespan")


@dataclass(frozen=True, slots=True, kw_only=True)
class SortieProblem:
    """``cost_m`` (d + n, d + n) travel metres, depots first (0 = home); ``demand_l`` (n,)
    litres per target; ``service_s`` scalar or (n,) seconds per target. ``tank_l`` and
    ``max_sortie_s`` None mean unlimited. ``target_ids`` (n,) optional names of the targets
    (e.g. ``Targets.ids``), used in every message naming a target; without them targets are
    named by their position 0..n-1. Drones are numbered 0..n_drones-1."""

    cost_m: FloatArray
    demand_l: FloatArray
    n_depots: int = 1
    tank_l: float | None = None
    speed_m_s: float = 5.0
    service_s: FloatArray | float = 0.0
    max_sortie_s: float | None = None
    n_drones: int = 1
    objective: str = "distance"
    tsp_method: str = "auto"  # planner.tsp method for the giant tour and each sortie's order
    target_ids: tuple[str, ...] | None = None
    service_arr: FloatArray = field(init=False, repr=False)
    search_cost: FloatArray = field(init=False, repr=False)  # inf -> a finite penalty

    def __post_init__(self) -> None:
        cost, demand, service = check_problem(
            cost_m=self.cost_m,
            demand_l=self.demand_l,
            n_depots=self.n_depots,
            tank_l=self.tank_l,
            speed_m_s=self.speed_m_s,
            service_s=self.service_s,
            max_sortie_s=self.max_sortie_s,
            n_drones=self.n_drones,
            target_ids=None if self.target_ids is None else tuple(self.target_ids),
        )
        if self.objective not in OBJECTIVES:
            raise CapacityError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.tsp_method not in tsp.METHODS:
            raise TourError(
                f"unknown TSP method {self.tsp_method!r}; use one of {', '.join(tsp.METHODS)}"
            )
        if self.target_ids is not None:
            object.__setattr__(self, "target_ids", tuple(str(t) for t in self.target_ids))
        object.__setattr__(self, "cost_m", cost)
        object.__setattr__(self, "demand_l", demand)
        object.__setattr__(self, "service_arr", service)
        object.__setattr__(self, "search_cost", _finite(cost))

    @property
    def n_targets(self) -> int:
        return int(self.demand_l.shape[0])


def _finite(cost: FloatArray) -> FloatArray:
    """``cost`` with inf (no path) replaced by a penalty dearer than any tour of finite legs."""
    if np.isfinite(cost).all():
        return cost
    finite = cost[np.isfinite(cost)]
    penalty = (float(finite.max(initial=0.0)) + 1.0) * cost.shape[0] * 10.0
    return np.where(np.isfinite(cost), cost, penalty)
