"""Cost matrices for the tour: straight 3-D distances, and climb-aware (energy-like) costs.

Climb-aware: a multirotor spends extra energy lifting its mass and hardly recovers it going
down, so a leg costs its length plus ``climb_m_per_m`` equivalent metres per metre climbed and
``descent_m_per_m`` per metre descended (both >= 0). The matrix is asymmetric, but on a
closed tour the total climb equals the total descent, so every closed tour costs the same in
both directions and the symmetrised matrix planner.tsp's ILS searches gives exact tour costs.
(Open legs, e.g. a sortie ending at another depot, do depend on the direction.)
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from planner.errors import TourError
from planner.tsp import cost_matrix

FloatArray = npt.NDArray[np.float64]


def euclidean_costs(points_enu: npt.ArrayLike) -> FloatArray:
    """(n, n) straight-line metres between points (n, 2|3); TourError on NaN or duplicates."""
    return cost_matrix(points_enu, is_cost=False)


def climb_aware_costs(
    lengths_m: npt.ArrayLike,
    up_m: npt.ArrayLike,
    *,
    climb_m_per_m: float = 1.0,
    descent_m_per_m: float = 0.0,
) -> FloatArray:
    """(n, n) ``lengths_m`` (n, n) plus the climb / descent penalties between the heights
    ``up_m`` (n,) of the nodes (row = from, column = to)."""
    lengths = np.asarray(lengths_m, dtype=np.float64)
    up = np.asarray(up_m, dtype=np.float64).reshape(-1)
    if lengths.ndim != 2 or lengths.shape[0] != lengths.shape[1]:
        raise TourError(f"leg lengths must be a square matrix, got shape {lengths.shape}")
    if up.shape[0] != lengths.shape[0]:
        raise TourError(f"{up.shape[0]} heights for {lengths.shape[0]} nodes")
    bad = np.flatnonzero(~np.isfinite(up))
    if bad.size:
        raise TourError(f"node {bad[0]} has no height (NaN)")
    for name, value in (("climb", climb_m_per_m), ("descent", descent_m_per_m)):
        if not math.isfinite(value) or value < 0.0:
            raise TourError(f"{name} penalty must be a finite number >= 0, got {value}")
    rise = up[None, :] - up[:, None]
    return (
        lengths + climb_m_per_m * np.maximum(rise, 0.0) + descent_m_per_m * np.maximum(-rise, 0.0)
    )
