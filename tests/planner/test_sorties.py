"""planner.sorties: every target once, tank and battery limits hold on every sortie, depots
chain, more drones never finish later, and the unlimited single-drone case is the TSP."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import tsp
from planner.errors import CapacityError, TourError
from planner.sorties import SortiePlan, solve_sorties
from planner.sorties_problem import SortieProblem


def field(n: int, depots: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Cost matrix (d + n, d + n) over depots then n targets in a 200 m x 200 m field."""
    rng = np.random.default_rng(seed)
    pts = np.vstack((depots, rng.random((n, 3)) * [200.0, 200.0, 10.0]))
    cost = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    return cost, pts


def check_plan(problem: SortieProblem, plan: SortiePlan) -> None:
    """Independent check of every promise a plan makes."""
    d, n = problem.n_depots, problem.n_targets
    visited = [t for s in plan.sorties for t in s.targets]
    assert sorted(visited) == list(range(n)), "every target exactly once"
    busy = np.zeros(problem.n_drones)
    for drone in range(problem.n_drones):
        mine = plan.drone_sorties(drone)
        if not mine:
            continue
        assert mine[0].start_depot == 0 and mine[-1].end_depot == 0, "drones start/end at home"
        for prev, nxt in itertools.pairwise(mine):
            assert nxt.start_depot == prev.end_depot, "a sortie starts where the last ended"
    for s in plan.sorties:
        assert 0 <= s.start_depot < d and 0 <= s.end_depot < d
        nodes = [s.start_depot, *(d + t for t in s.targets), s.end_depot]
        length = sum(problem.cost_m[a, b] for a, b in itertools.pairwise(nodes))
        assert s.length_m == pytest.approx(length)
        litres = float(np.sum(problem.demand_l[list(s.targets)]))
        assert s.litres == pytest.approx(litres)
        service = float(np.sum(problem.service_arr[list(s.targets)]))
        assert s.flight_time_s == pytest.approx(length / problem.speed_m_s + service)
        if problem.tank_l is not None:
            assert s.litres <= problem.tank_l + 1e-9, "tank"
        if problem.max_sortie_s is not None:
            assert s.flight_time_s <= problem.max_sortie_s + 1e-9, "battery"
        busy[s.drone] += s.flight_time_s
    assert plan.length_m == pytest.approx(sum(s.length_m for s in plan.sorties))
    assert plan.makespan_s == pytest.approx(busy.max())


HOME = np.array([[0.0, 0.0, 0.0]])
TWO_DEPOTS = np.array([[0.0, 0.0, 0.0], [150.0, 150.0, 0.0]])


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(1, 40),
    seed=st.integers(0, 10_000),
    two_depots=st.booleans(),
    tank=st.one_of(st.none(), st.floats(1.5, 12.0)),
    battery=st.one_of(st.none(), st.floats(130.0, 400.0)),
    drones=st.integers(1, 3),
    objective=st.sampled_from(["distance", "makespan"]),
)
def test_limits_hold_on_every_sortie(
    n: int,
    seed: int,
    two_depots: bool,
    tank: float | None,
    battery: float | None,
    drones: int,
    objective: str,
) -> None:
    depots = TWO_DEPOTS if two_depots else HOME
    cost, _ = field(n, depots, seed)
    demand = np.random.default_rng(seed + 1).uniform(0.1, 1.5, n)
    problem = SortieProblem(
        cost_m=cost,
        demand_l=demand,
        n_depots=depots.shape[0],
        tank_l=tank,
        speed_m_s=5.0,
        service_s=2.0,
        max_sortie_s=battery,
        n_drones=drones,
        objective=objective,
    )
    check_plan(problem, solve_sorties(problem, seed=seed, time_limit_s=0.2))


def test_single_drone_unlimited_is_the_tsp() -> None:
    cost, pts = field(50, TWO_DEPOTS, 3)
    problem = SortieProblem(cost_m=cost, demand_l=np.ones(50), n_depots=2)
    plan = solve_sorties(problem)
    nodes = np.concatenate(([0], np.arange(2, 52)))
    tour = tsp.solve(pts[nodes])
    assert len(plan.sorties) == 1 and plan.solver == tour.method == "ils"
    assert plan.length_m == pytest.approx(tour.length)
    assert [2 + t for t in plan.sorties[0].targets] == nodes[tour.order[1:]].tolist()


def test_small_tank_gives_refill_trips() -> None:
    cost, _ = field(30, HOME, 4)
    problem = SortieProblem(cost_m=cost, demand_l=np.full(30, 0.5), tank_l=4.0)
    plan = solve_sorties(problem)
    check_plan(problem, plan)
    assert len(plan.sorties) >= 4  # 15 l in a 4 l tank
    free = solve_sorties(SortieProblem(cost_m=cost, demand_l=np.full(30, 0.5)))
    assert plan.length_m >= free.length_m - 1e-9  # refilling never shortens the flight


def test_refill_point_near_the_work_saves_distance() -> None:
    rng = np.random.default_rng(8)
    corner = rng.random((25, 2)) * 50.0
    targets = np.c_[1000.0 + corner[:, 0], corner[:, 1], np.zeros(25)]
    depots = np.array([[0.0, 0.0, 0.0], [1025.0, -20.0, 0.0]])
    pts = np.vstack((depots, targets))
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    demand = np.full(25, 1.0)
    only_home = np.delete(np.delete(cost, 1, axis=0), 1, axis=1)
    far = solve_sorties(SortieProblem(cost_m=only_home, demand_l=demand, tank_l=5.0))
    near = solve_sorties(SortieProblem(cost_m=cost, demand_l=demand, n_depots=2, tank_l=5.0))
    assert len(far.sorties) >= 5 and len(near.sorties) >= 5
    assert near.length_m < 0.5 * far.length_m
    assert any(s.end_depot == 1 for s in near.sorties)


@pytest.mark.parametrize("objective", ["distance", "makespan"])
def test_more_drones_never_finish_later(objective: str) -> None:
    cost, _ = field(60, HOME, 5)
    demand = np.random.default_rng(2).uniform(0.2, 1.0, 60)
    spans = []
    for drones in (1, 2, 3):
        problem = SortieProblem(
            cost_m=cost,
            demand_l=demand,
            tank_l=5.0,
            service_s=3.0,
            max_sortie_s=200.0,
            n_drones=drones,
            objective=objective,
        )
        plan = solve_sorties(problem, time_limit_s=0.3)
        check_plan(problem, plan)
        spans.append(plan.makespan_s)
    assert spans[1] <= spans[0] + 1e-9 and spans[2] <= spans[1] + 1e-9
    assert spans[2] < 0.6 * spans[0]


def test_many_sorties_are_balanced_between_drones() -> None:
    cost, _ = field(120, HOME, 12)
    demand = np.random.default_rng(4).uniform(0.2, 1.0, 120)
    problem = SortieProblem(
        cost_m=cost,
        demand_l=demand,
        tank_l=4.0,
        service_s=2.0,
        max_sortie_s=250.0,
        n_drones=3,
        objective="makespan",
    )
    plan = solve_sorties(problem, time_limit_s=0.5)
    check_plan(problem, plan)
    total = sum(s.flight_time_s for s in plan.sorties)
    longest = max(s.flight_time_s for s in plan.sorties)
    assert plan.makespan_s <= total / 3 + longest / 2  # near the even share


def test_makespan_splits_an_unlimited_field_between_drones() -> None:
    cost, _ = field(80, HOME, 6)
    one = solve_sorties(SortieProblem(cost_m=cost, demand_l=np.ones(80)))
    problem = SortieProblem(cost_m=cost, demand_l=np.ones(80), n_drones=3, objective="makespan")
    three = solve_sorties(problem)
    check_plan(problem, three)
    assert {s.drone for s in three.sorties} == {0, 1, 2}
    assert three.makespan_s < 0.5 * one.makespan_s


@pytest.mark.parametrize(("depots", "battery"), [(HOME, 250.0), (HOME, None), (TWO_DEPOTS, None)])
def test_pyvrp_candidate_is_feasible_and_never_worse(
    depots: np.ndarray, battery: float | None
) -> None:
    cost, _ = field(60, depots, 11)
    demand = np.random.default_rng(3).uniform(0.2, 1.0, 60)
    problem = SortieProblem(
        cost_m=cost,
        demand_l=demand,
        n_depots=depots.shape[0],
        tank_l=4.0,
        service_s=2.0,
        max_sortie_s=battery,
    )
    split = solve_sorties(problem, use_pyvrp=False)
    best = solve_sorties(problem, time_limit_s=0.5)
    check_plan(problem, split)
    check_plan(problem, best)
    assert split.solver == "ils+split"
    assert best.length_m <= split.length_m + 1e-9
    assert best.solver in ("ils+split", "ils+pyvrp")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_depot_to_depot_sortie_order_is_the_shortest_path(seed: int) -> None:
    from planner.sorties_polish import polished  # the path re-optimisation of every sortie

    cost, _ = field(7, TWO_DEPOTS, seed)
    problem = SortieProblem(cost_m=cost, demand_l=np.ones(7), n_depots=2)
    nodes = np.arange(2, 9)
    _, _, best = polished(problem, 0, 1, nodes, 0)
    assert sorted(best.tolist()) == nodes.tolist()

    def path(order: tuple[int, ...]) -> float:
        stops = (0, *order, 1)
        return sum(cost[a, b] for a, b in itertools.pairwise(stops))

    optimum = min(path(p) for p in itertools.permutations(nodes.tolist()))
    assert path(tuple(best.tolist())) == pytest.approx(optimum)


def test_tsp_method_is_passed_through() -> None:
    cost, _ = field(25, HOME, 9)
    nn = solve_sorties(SortieProblem(cost_m=cost, demand_l=np.ones(25), tsp_method="nn"))
    assert nn.solver == "nn"
    auto = solve_sorties(SortieProblem(cost_m=cost, demand_l=np.ones(25)))
    assert auto.length_m <= nn.length_m + 1e-9
    tank = SortieProblem(cost_m=cost, demand_l=np.ones(25), tank_l=6.0, tsp_method="nn+ga")
    plan = solve_sorties(tank, time_limit_s=None, use_pyvrp=False)
    check_plan(tank, plan)
    assert plan.solver == "nn+ga+split"
    with pytest.raises(TourError, match="unknown TSP method"):
        SortieProblem(cost_m=cost, demand_l=np.ones(25), tsp_method="lkh")


def test_bad_input_raises_capacity_error() -> None:
    cost, _ = field(5, HOME, 0)
    ok = {"cost_m": cost, "demand_l": np.ones(5)}
    with pytest.raises(CapacityError, match=r"target 2 needs 9\.0 l"):
        SortieProblem(**ok | {"demand_l": np.array([1, 1, 9.0, 1, 1])}, tank_l=5.0)
    with pytest.raises(CapacityError, match="target 3 has an invalid dose -1"):
        SortieProblem(**ok | {"demand_l": np.array([1, 1, 1, -1.0, 1])})
    with pytest.raises(CapacityError, match="at least one drone"):
        SortieProblem(**ok, n_drones=0)
    with pytest.raises(CapacityError, match="battery"):
        SortieProblem(**ok, max_sortie_s=1.0)
    with pytest.raises(CapacityError, match="objective"):
        SortieProblem(**ok, objective="fastest")
    with pytest.raises(CapacityError, match="tank must be > 0"):
        SortieProblem(**ok, tank_l=0.0)
    with pytest.raises(TourError, match="1 depots and 4 targets"):
        SortieProblem(cost_m=cost, demand_l=np.ones(4))


@pytest.mark.parametrize("tank", [None, 6.0])
def test_pairs_without_a_path_are_never_flown(tank: float | None) -> None:
    cost, _ = field(12, HOME, 13)
    blocked = [(1, 2), (1, 3), (4, 7), (5, 6), (2, 9)]  # node pairs with no safe path
    for a, b in blocked:
        cost[a, b] = cost[b, a] = np.inf
    problem = SortieProblem(cost_m=cost, demand_l=np.ones(12), tank_l=tank)
    plan = solve_sorties(problem, time_limit_s=0.3)
    check_plan(problem, plan)
    assert np.isfinite(plan.length_m)
    for s in plan.sorties:
        stops = [s.start_depot, *(1 + t for t in s.targets), s.end_depot]
        assert all(np.isfinite(cost[a, b]) for a, b in itertools.pairwise(stops))


def test_target_unreachable_from_every_depot_is_named() -> None:
    cost, _ = field(4, TWO_DEPOTS, 1)
    cost[[0, 1], 4] = cost[4, [0, 1]] = np.inf  # target 2 (node 4) is walled in
    with pytest.raises(CapacityError, match="target 2 cannot be reached from any depot"):
        SortieProblem(cost_m=cost, demand_l=np.ones(4), n_depots=2)
    cost[2, 3] = np.nan
    with pytest.raises(TourError, match="from node 2 to node 3"):
        SortieProblem(cost_m=cost, demand_l=np.ones(4), n_depots=2)


def test_battery_message_names_the_unreachable_target() -> None:
    pts = np.array([[0.0, 0, 0], [10.0, 0, 0], [500.0, 0, 0], [20.0, 0, 0]])
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    with pytest.raises(CapacityError, match=r"target 1 needs 200\.0 s"):
        SortieProblem(cost_m=cost, demand_l=np.ones(3), speed_m_s=5.0, max_sortie_s=60.0)


def test_messages_name_targets_by_id_when_given() -> None:
    pts = np.array([[0.0, 0, 0], [10.0, 0, 0], [500.0, 0, 0], [20.0, 0, 0]])
    cost = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    ids = ("V-07", "V-12", "V-31")
    ok = {"cost_m": cost, "demand_l": np.full(3, 0.25), "target_ids": ids}
    with pytest.raises(CapacityError, match=r"^target V-07 needs 0\.25 l, more than the 0\.1 l"):
        SortieProblem(**ok, tank_l=0.1)
    with pytest.raises(CapacityError, match=r"^target V-12 needs 200\.0 s"):
        SortieProblem(**ok, speed_m_s=5.0, max_sortie_s=60.0)
    with pytest.raises(CapacityError, match="target V-31 has an invalid dose -1"):
        SortieProblem(**ok | {"demand_l": np.array([1.0, 1.0, -1.0])})
    with pytest.raises(CapacityError, match="target V-12 has an invalid service time"):
        SortieProblem(**ok, service_s=np.array([0.0, np.nan, 0.0]))
    walled = cost.copy()
    walled[0, 3] = walled[3, 0] = np.inf
    with pytest.raises(CapacityError, match="target V-31 cannot be reached"):
        SortieProblem(**ok | {"cost_m": walled})
    with pytest.raises(CapacityError, match="2 target ids given for 3 targets"):
        SortieProblem(**ok | {"target_ids": ("a", "b")})
    problem = SortieProblem(**ok | {"target_ids": ["a", "b", "c"]})  # any sequence
    assert problem.target_ids == ("a", "b", "c")
    assert SortieProblem(cost_m=cost, demand_l=np.ones(3)).target_ids is None


@pytest.mark.parametrize("objective", ["distance", "makespan"])
@pytest.mark.parametrize("tank", [None, 1.0])
def test_more_drones_than_targets_leaves_drones_idle(objective: str, tank: float | None) -> None:
    cost, _ = field(2, HOME, 4)
    problem = SortieProblem(
        cost_m=cost, demand_l=np.ones(2), n_drones=3, objective=objective, tank_l=tank
    )
    plan = solve_sorties(problem)
    check_plan(problem, plan)
    flying = sorted({s.drone for s in plan.sorties})
    assert flying == list(range(plan.drones_flying))  # drones 0..m-1 fly, the rest are idle
    assert 1 <= plan.drones_flying <= 2
    assert plan.drone_sorties(2) == ()
    assert all(s.targets for s in plan.sorties)


def test_plan_rejects_a_gap_in_the_flying_drones() -> None:
    cost, _ = field(2, HOME, 4)
    plan = solve_sorties(SortieProblem(cost_m=cost, demand_l=np.ones(2), tank_l=1.0))
    moved = tuple(replace(s, drone=2 * s.drone + 1) for s in plan.sorties)
    with pytest.raises(CapacityError, match=r"numbered 0\.\.m-1"):
        replace(plan, sorties=moved)
