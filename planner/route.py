"""plan_route: targets on a terrain -> a Route of sorties (per drone, per trip) and safe legs.

The pipeline reads top to bottom: spraying points above the plants; a voxel grid of the field
with the clearance grown around terrain and obstacles; the obstacle-aware cost matrix between
depots (home, refill points) and targets (path lengths, direct where in sight); the sorties
(TSP, or capacitated / battery-limited / multi-drone routing); the legs of every sortie as
flyable waypoints checked against the terrain itself.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner.errors import CapacityError, PathError, PlanningError, UnreachableTargetError
from planner.geo import FloatArray, GeoOrigin
from planner.leg_costs import LegCosts, leg_cost_matrix
from planner.leg_lazy import LazyLegCosts, solve_exactly
from planner.obstacles import Obstacles
from planner.paths import ClearanceProbe, flyable_path, polyline_length
from planner.progress import Progress, silent, steps
from planner.sorties import Sortie, SortiePlan, solve_sorties
from planner.sorties_problem import SortieProblem
from planner.targets import Targets
from planner.terrain import Terrain
from planner.voxels import CEILING_AGL_M, VoxelGrid, voxelize

CLIMB_RATE_M_S = 1.5
MAX_SPEED_M_S = 20.0  # ArduCopter's WPNAV_SPEED range ends at 2000 cm/s
#: the lazy leg costs keep dense (n, n) bounds and the sortie solvers copy them (PyVRP as
#: integers): ~56 bytes a pair at the peak (5000 targets on 25 ha: 1.7 GB in all, measured)
MAX_TARGETS = 10_000
_BYTES_PER_PAIR = 56
DETOUR_FRACTION = 1e-3  # a leg counts as detoured when it is 0.1 % longer than straight
_GRID_MARGIN_M = 12.0

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True, kw_only=True)
class RouteOptions:
    """What the operator chose. Heights in metres, speed in m/s, times in seconds."""

    spray_height_m: float = 4.0
    clearance_m: float = 1.0
    voxel_m: float = 0.5
    speed_m_s: float = 5.0
    solver: str = "auto"
    tank_l: float | None = None
    pump_l_s: float = 0.2
    min_hover_s: float = 2.0
    drones: int = 1
    objective: str = "makespan"
    max_sortie_s: float | None = None
    refill_enu: tuple[tuple[float, float], ...] = ()
    seed: int = 0
    time_limit_s: float | None = None
    max_segment_m: float = 15.0
    search: str = "theta"
    leg_costs: str = "lazy"  # "full": every pair searched (the reference for small fields)
    separation_m: float = 5.0  # between the launch pads of several drones
    # the pads of drones 2..K chosen by the operator (ENU x, y); empty: spaced automatically
    pads_enu: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        checks = {
            "spray height": self.spray_height_m > 0,
            "clearance": self.clearance_m >= 0,
            "voxel size": self.voxel_m > 0,
            "speed": self.speed_m_s > 0,
            "pump rate": self.pump_l_s > 0,
            "maximum segment": self.max_segment_m > 0,
            "separation": self.separation_m > 0,
        }
        for name, ok in checks.items():
            if not ok:
                raise PlanningError(f"{name} must be positive (clearance may be 0)")
        if self.clearance_m >= self.spray_height_m:
            raise PlanningError(
                f"clearance {self.clearance_m} m must be below the spray height "
                f"{self.spray_height_m} m, or no spraying waypoint is safe"
            )
        if self.spray_height_m + self.clearance_m >= CEILING_AGL_M:
            raise PlanningError(
                f"spray height {self.spray_height_m:g} m (+ {self.clearance_m:g} m clearance) "
                f"reaches the {CEILING_AGL_M:g} m ceiling above ground the planner keeps to "
                "(the usual legal limit): spray from a few metres above the plants"
            )
        if self.speed_m_s > MAX_SPEED_M_S:
            raise PlanningError(
                f"speed {self.speed_m_s:g} m/s is above {MAX_SPEED_M_S:g} m/s, the fastest "
                "an ArduCopter mission flies (WPNAV_SPEED at most 2000 cm/s)"
            )
        if self.drones < 1:
            raise CapacityError(f"number of drones must be at least 1, got {self.drones}")
        if self.leg_costs not in ("lazy", "full"):
            raise PlanningError(f"unknown leg costs {self.leg_costs!r} (use lazy or full)")
        if self.solver not in ("auto", "ga", "nn"):
            raise PlanningError(f"unknown solver {self.solver!r} (use auto, ga or nn)")
        if self.tank_l is not None and not self.tank_l > 0:
            raise CapacityError(f"tank capacity must be > 0 litres, got {self.tank_l}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Leg:
    """One leg: path_enu (k, 3) from its start to its end point, both included."""

    start: str
    end: str
    path_enu: FloatArray
    detoured: bool
    spray: bool = False

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.path_enu, axis=0), axis=1).sum())


@dataclass(frozen=True, slots=True, kw_only=True)
class RouteSortie:
    """One trip of one drone: from a depot over its targets (in order) to a depot."""

    drone: int
    trip: int
    target_ids: tuple[str, ...]
    target_index: tuple[int, ...]
    litres: float
    legs: tuple[Leg, ...]
    flight_time_s: float
    start_depot: int = 0
    end_depot: int = 0

    @property
    def length_m(self) -> float:
        return float(sum(leg.length_m for leg in self.legs))

    def track_enu(self) -> FloatArray:
        """(k, 3) every waypoint of the trip in order."""
        parts = [self.legs[0].path_enu] + [leg.path_enu[1:] for leg in self.legs[1:]]
        return np.vstack(parts)


@dataclass(frozen=True, slots=True, kw_only=True)
class Route:
    """A planned route. spray_points_enu (n, 3): the waypoint over each target (targets order);
    depots_enu (d, 3): home (0) and refill points at flight height; hover_s (n,)."""

    origin: GeoOrigin
    home_enu: FloatArray
    target_ids: tuple[str, ...]
    spray_points_enu: FloatArray
    hover_s: FloatArray
    dose_l: FloatArray
    depots_enu: FloatArray
    sorties: tuple[RouteSortie, ...]
    solver: str
    tour_length_m: float
    tsp_time_s: float
    path_time_s: float
    planning_time_s: float
    clearance_m: float
    speed_m_s: float
    takeoff_alt_m: float
    kind: str = "targets"
    grid: VoxelGrid | None = field(default=None, repr=False, compare=False)
    launch_enu: FloatArray | None = None  # (K, 3) each drone's pad on the ground (None: home)

    def launch_of(self, drone: int) -> FloatArray:
        """(3,) where drone (1-based) takes off and lands: its pad, or home."""
        if self.launch_enu is None or drone > len(self.launch_enu):
            return self.home_enu
        return np.asarray(self.launch_enu[drone - 1], dtype=np.float64)

    @property
    def path_length_m(self) -> float:
        return float(sum(s.length_m for s in self.sorties))

    @property
    def detoured_legs(self) -> int:
        return sum(leg.detoured for s in self.sorties for leg in s.legs)

    @property
    def drones(self) -> int:
        return max(s.drone for s in self.sorties)

    def all_points_enu(self) -> FloatArray:
        return np.vstack([s.track_enu() for s in self.sorties])

    def sorties_of(self, drone: int) -> tuple[RouteSortie, ...]:
        return tuple(s for s in self.sorties if s.drone == drone)


def _stops(sortie: Sortie, n_depots: int, solved: int) -> list[int]:
    """The nodes a sortie flies through: its depots, its targets; home is the drone's own pad
    (node solved + drone - 1 for drones 2..K)."""
    pad = 0 if sortie.drone == 0 else solved + sortie.drone - 1
    start = pad if sortie.start_depot == 0 else sortie.start_depot
    end = pad if sortie.end_depot == 0 else sortie.end_depot
    return [start, *(n_depots + t for t in sortie.targets), end]


def _plan_legs(plan: SortiePlan, n_depots: int) -> npt.NDArray[np.int64]:
    """(m, 2) node pairs of every leg the solution uses, as the solver sees them (home for
    every drone: the pads' legs are made exact when the paths are built)."""
    pairs: list[tuple[int, int]] = []
    for sortie in plan.sorties:
        stops = [sortie.start_depot, *(n_depots + t for t in sortie.targets), sortie.end_depot]
        pairs.extend(itertools.pairwise(stops))
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


_PAD_DIRECTIONS = ((1.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 1.0))


PAD_MARGIN_M = 1.0  # launch pads are --separation plus this apart


def launch_pads(
    terrain: Terrain, obstacles: Obstacles, home: FloatArray, drones: int, options: RouteOptions
) -> FloatArray:
    """(K, 3) ground points where K drones take off, drone 1 at home and the others in a line
    options.separation_m + PAD_MARGIN_M apart (east first, then west, south, north), each on
    the DEM and the new ones clear of every obstacle by the clearance plus half the spacing
    (home is the operator's choice); PlanningError when no line fits. The margin is GNSS
    error: two drones climbing out side by side must not meet the separation exactly."""
    if drones <= 1:
        return home[None, :].copy()
    spacing = options.separation_m + PAD_MARGIN_M
    keep_off = options.clearance_m + spacing / 2.0
    if options.pads_enu:
        return _chosen_pads(terrain, obstacles, home, drones, options)
    for dx, dy in _PAD_DIRECTIONS:
        xy = home[:2] + np.outer(np.arange(drones), [dx * spacing, dy * spacing])
        ground = terrain.height_at(xy)
        if not np.isfinite(ground).all():
            continue
        near = [i.name for i in obstacles.items if (i.distance_to(xy[1:]) < keep_off).any()]
        if near:
            continue
        return np.column_stack([xy, ground])
    raise PlanningError(
        f"no room for {drones} launch pads {spacing:g} m apart in a line from home (each "
        f"{keep_off:g} m clear of obstacles, on the DEM): move home or lower --separation"
    )


def _chosen_pads(
    terrain: Terrain, obstacles: Obstacles, home: FloatArray, drones: int, options: RouteOptions
) -> FloatArray:
    """Home and the operator's pads of drones 2..K (options.pads_enu), checked: one per drone,
    on the DEM, at least options.separation_m apart and clear of obstacles by the clearance."""
    chosen = np.asarray(options.pads_enu, dtype=np.float64).reshape(-1, 2)
    if len(chosen) != drones - 1:
        raise PlanningError(
            f"{len(chosen) + 1} launch points (--home) for {drones} drones: give one per drone, "
            "or only the first (the others are then spaced by --separation)"
        )
    xy = np.vstack([home[None, :2], chosen])
    ground = terrain.height_at(xy)
    for k in range(1, drones):
        where = f"drone {k + 1}'s launch point"
        if not math.isfinite(float(ground[k])):
            raise PlanningError(f"{where} is outside the DEM")
        gaps = np.hypot(*(xy[:k] - xy[k]).T)
        if gaps.min() < options.separation_m:
            other = int(np.argmin(gaps)) + 1
            raise PlanningError(
                f"{where} is {gaps.min():.1f} m from drone {other}'s, less than the separation "
                f"({options.separation_m:g} m)"
            )
        near = [i.name or i.kind for i in obstacles.items
                if (i.distance_to(xy[k : k + 1]) < options.clearance_m).any()]  # fmt: skip
        if near:
            raise PlanningError(f"{where} is within the clearance of {near[0]}")
    return np.column_stack([xy, ground])


_LANDING_DRIFT_M = 1.0  # a landing's overshoot (beyond the clearance) a refill point needs


def _check_refill_points(obstacles: Obstacles, depots: FloatArray, options: RouteOptions) -> None:
    """A refill point is landed on (or hovered over, low): it must be clear of every obstacle
    by the clearance plus a landing's drift. Home is the operator's place and is not checked."""
    keep_off = options.clearance_m + _LANDING_DRIFT_M
    for k, xy in enumerate(depots[1:, :2], start=1):
        near = [(float(i.distance_to(xy[None, :])[0]), i.name or i.kind) for i in obstacles.items]
        close = [n for n in near if n[0] < keep_off]
        if close:
            dist, name = min(close)
            raise PlanningError(
                f"refill point {k} is {dist:.1f} m from {name}: a landing there needs "
                f"{keep_off:g} m clear (--clearance + {_LANDING_DRIFT_M:g} m); move it"
            )


def _depots(terrain: Terrain, home_enu: FloatArray, options: RouteOptions) -> FloatArray:
    xy = np.vstack([home_enu[None, :2], np.asarray(options.refill_enu, dtype=float).reshape(-1, 2)])
    ground = terrain.height_at(xy)
    if not np.isfinite(ground).all():
        bad = int(np.nonzero(~np.isfinite(ground))[0][0])
        where = "home" if bad == 0 else f"refill point {bad}"
        raise PlanningError(f"{where} is outside the DEM")
    return np.column_stack([xy, ground + options.spray_height_m])


def grid_for(
    points: FloatArray, terrain: Terrain, obstacles: Obstacles, options: RouteOptions
) -> VoxelGrid:
    lo = points[:, :2].min(axis=0) - _GRID_MARGIN_M
    hi = points[:, :2].max(axis=0) + _GRID_MARGIN_M
    tb = terrain.bounds
    area = (max(lo[0], tb[0]), max(lo[1], tb[1]), min(hi[0], tb[2]), min(hi[1], tb[3]))
    top = float(points[:, 2].max()) + max(10.0, 3.0 * options.spray_height_m)
    return voxelize(
        terrain,
        obstacles,
        voxel_m=options.voxel_m,
        clearance_h_m=options.clearance_m,
        clearance_v_m=options.clearance_m,
        area_enu=area,
        top_m=top,
    )


def _check_free(
    grid: VoxelGrid, points: FloatArray, names: list[str], options: RouteOptions
) -> None:
    free = grid.is_free(points)
    if not free.all():
        bad = [names[i] for i in np.nonzero(~free)[0]]
        raise PathError(
            f"spraying waypoint {options.spray_height_m} m above {', '.join(bad[:5])} is within "
            f"{options.clearance_m} m of terrain or an obstacle: raise --spray-height or lower "
            "--clearance"
        )


def plan_route(
    terrain: Terrain,
    targets: Targets,
    obstacles: Obstacles,
    options: RouteOptions,
    *,
    home_enu: npt.ArrayLike = (0.0, 0.0),
    progress: Progress | None = None,
) -> Route:
    """Plan the whole spraying route over targets; see the module docstring for the steps.
    progress (planner.progress) hears the stages "voxels", "leg costs", "sorties" and
    "paths"."""
    t_start = time.perf_counter()
    n = len(targets)
    if n < 1:
        raise PlanningError("no targets to plan")
    if n > MAX_TARGETS:
        raise CapacityError(
            f"{n} targets in one plan would need about {n * n * _BYTES_PER_PAIR / 2**30:.0f} GiB "
            f"for the leg costs and sorties; plan at most {MAX_TARGETS} at a time (split the "
            "field into blocks)"
        )
    home_xy = np.asarray(home_enu, dtype=np.float64).reshape(-1)[:2]
    home_ground = float(terrain.height_at(home_xy))
    if not math.isfinite(home_ground):
        raise PlanningError("home is outside the DEM")
    home = np.array([home_xy[0], home_xy[1], home_ground])
    depots = _depots(terrain, home, options)
    _check_refill_points(obstacles, depots, options)
    pads = launch_pads(terrain, obstacles, home, options.drones, options)
    spray = targets.points_enu + np.array([0.0, 0.0, options.spray_height_m])
    hover = np.maximum(options.min_hover_s, targets.dose_l / options.pump_l_s)
    # the pads of drones 2..K come after the targets: the sorties are solved from home (depot
    # 0) and then each drone's trips start and end at its own pad, a few metres away
    pad_nodes = pads[1:] + np.array([0.0, 0.0, options.spray_height_m])
    nodes = np.vstack([depots, spray, pad_nodes])
    names = ["home"] + [f"refill {k}" for k in range(1, len(depots))] + list(targets.ids)
    names += [f"pad of drone {k}" for k in range(2, len(pads) + 1)]
    solved = len(depots) + n  # the nodes the sortie solver sees

    t_path = time.perf_counter()
    report = progress or silent
    report("voxels", 0, 1)
    grid = grid_for(nodes, terrain, obstacles, options)
    report("voxels", 1, 1)
    _check_free(grid, nodes, names, options)
    costs: LegCosts | LazyLegCosts
    if options.leg_costs == "full":
        costs = leg_cost_matrix(grid, nodes, method=options.search, names=names)
    else:
        costs = LazyLegCosts(
            grid, nodes, method=options.search, names=names, hubs=len(depots), progress=progress
        )
    path_time = time.perf_counter() - t_path
    unreachable = [names[i] for i in range(len(nodes)) if not np.isfinite(costs.lengths_m[0, i])]
    if unreachable:
        raise UnreachableTargetError(
            f"no safe path from home to {', '.join(unreachable[:5])}"
            + (f" and {len(unreachable) - 5} more" if len(unreachable) > 5 else "")
        )

    t_tsp = time.perf_counter()
    d = len(depots)

    def solve(cost_m: FloatArray) -> SortiePlan:
        return solve_sorties(
            SortieProblem(
                cost_m=cost_m[:solved, :solved],
                n_depots=d,
                demand_l=targets.dose_l,
                tank_l=options.tank_l,
                speed_m_s=options.speed_m_s,
                service_s=hover,
                max_sortie_s=options.max_sortie_s,
                n_drones=options.drones,
                objective=options.objective if options.drones > 1 else "distance",
                tsp_method=options.solver,
                target_ids=tuple(targets.ids),
            ),
            seed=options.seed,
            time_limit_s=options.time_limit_s,
        )

    legs_time = 0.0
    if not isinstance(costs, LegCosts):
        before = costs.time_s
        plan, rounds = solve_exactly(costs, solve, lambda p: _plan_legs(p, d), progress=progress)
        legs_time = costs.time_s - before
        log.info(
            "lazy leg costs: %d solves, %d of %d pairs exact, %d searches (%d expansions), "
            "%.2f s of leg costs",
            rounds,
            costs.checked_pairs,
            len(nodes) * (len(nodes) - 1) // 2,
            costs.searches,
            costs.expansions,
            costs.time_s,
        )
    else:
        report("sorties", 0, 1)
        plan = solve(costs.lengths_m)
        report("sorties", 1, 1)
    tsp_time = time.perf_counter() - t_tsp - legs_time
    path_time += legs_time

    t_legs = time.perf_counter()
    probe = ClearanceProbe(terrain, obstacles, options.clearance_m, options.clearance_m, None)
    legs_done = 0
    tick = steps(progress, "paths", sum(len(s.targets) + 1 for s in plan.sorties), every=50)
    sorties: list[RouteSortie] = []
    trips: dict[int, int] = {}
    for sortie in plan.sorties:
        stops = _stops(sortie, d, solved)
        legs = []
        for a, b in itertools.pairwise(stops):
            raw = costs.path(a, b)
            path = flyable_path(
                raw,
                terrain=terrain,
                grid=grid,
                obstacles=obstacles,
                clearance_m=options.clearance_m,
                max_segment_m=options.max_segment_m,
                reuse=probe,
            )
            straight = float(np.linalg.norm(nodes[b] - nodes[a]))
            bent = len(raw) > 2 and polyline_length(raw) > straight * (1 + DETOUR_FRACTION)
            legs.append(Leg(start=names[a], end=names[b], path_enu=path, detoured=bent))
            legs_done += 1
            tick(legs_done)
        trips[sortie.drone] = trips.get(sortie.drone, 0) + 1
        length = sum(leg.length_m for leg in legs)
        climb = 2.0 * options.spray_height_m / CLIMB_RATE_M_S
        sorties.append(
            RouteSortie(
                drone=sortie.drone + 1,
                trip=trips[sortie.drone],
                target_ids=tuple(targets.ids[t] for t in sortie.targets),
                target_index=tuple(int(t) for t in sortie.targets),
                litres=float(targets.dose_l[list(sortie.targets)].sum()),
                legs=tuple(legs),
                flight_time_s=length / options.speed_m_s
                + float(hover[list(sortie.targets)].sum())
                + climb,
                start_depot=sortie.start_depot,
                end_depot=sortie.end_depot,
            )
        )
    path_time += time.perf_counter() - t_legs
    tour = 0.0
    for sortie in plan.sorties:
        stops = _stops(sortie, d, solved)
        tour += float(np.linalg.norm(np.diff(nodes[stops], axis=0), axis=1).sum())
    return Route(
        origin=terrain.origin,
        home_enu=home,
        target_ids=targets.ids,
        spray_points_enu=spray,
        hover_s=hover,
        dose_l=targets.dose_l,
        depots_enu=depots,
        sorties=tuple(sorties),
        solver=plan.solver,
        tour_length_m=tour,
        tsp_time_s=tsp_time,
        path_time_s=path_time,
        planning_time_s=time.perf_counter() - t_start,
        clearance_m=options.clearance_m,
        speed_m_s=options.speed_m_s,
        takeoff_alt_m=options.spray_height_m,
        grid=grid,
        launch_enu=pads if options.drones > 1 else None,
    )
