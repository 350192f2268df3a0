"""Typed planning errors. Each message is written for a field operator: it names the file,
field, target or value at fault and says what is wrong."""

from __future__ import annotations


class PlanningError(Exception):
    """Base of every error the planner raises on bad input or an impossible request."""


class InputFileError(PlanningError):
    """A file is missing, unreadable or malformed."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class TerrainError(PlanningError):
    """The terrain model cannot answer: no CRS, holes where data is needed, outside the DEM."""


class TargetError(PlanningError):
    """Targets that are duplicated, NaN, outside the DEM or otherwise unusable."""


class ObstacleError(PlanningError):
    """An obstacle feature without geometry or height, or of an unknown kind."""


class TourError(PlanningError):
    """The TSP / routing problem is ill-posed (n < 2, NaN costs, ...)."""


class CapacityError(PlanningError):
    """A dose above the tank, a sortie that cannot fit the battery, K < 1 drones, ..."""


class SortieTimeError(CapacityError):
    """A target (or a split of them) does not fit the flight-time limit of one sortie: the
    limit may be the battery's, so the caller may reword it in the battery's terms."""


class PathError(PlanningError):
    """Path planning failed: start or goal blocked or outside the grid, target unreachable."""


class UnreachableTargetError(PathError):
    """No collision-free path reaches a target."""


class OutputFileError(PlanningError):
    """An output file cannot be written where it was asked for."""

    def __init__(self, path: object, problem: str) -> None:
        self.path = str(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
