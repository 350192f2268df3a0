"""A*, Theta*, Lazy Theta* and the line-of-sight tests.

Every planner runs the scenarios of tests/data/path_scenarios.json; Hypothesis checks on random
grids that every path is collision-free under an independent checker written here (dense
sampling plus the exact boundary crossings), joins start and goal, and that Theta* is never
longer than A*.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.errors import PathError
from planner.search import (
    a_star,
    lazy_theta_star,
    line_of_sight,
    path_length,
    search,
    theta_star,
)

DATA = Path(__file__).parents[1] / "data"
PLANNERS = {"a_star": a_star, "theta": theta_star, "lazy_theta": lazy_theta_star}
SCENARIOS = json.loads((DATA / "path_scenarios.json").read_text())["scenarios"]


# ---------------------------------------------------------------- independent checker


def segment_hits(occ: np.ndarray, a: np.ndarray, b: np.ndarray) -> bool:
    """True when the segment a-b (index coordinates) touches an occupied or outside voxel.

    Voxel (i, j, k) is the closed box [i-1/2, i+1/2] x ...; the segment is sampled densely and at
    every parameter where it crosses a voxel boundary plane (where edge and corner touches
    happen); at each sample every voxel whose closed box holds the point is looked up.
    """
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    d = b - a
    ts = [np.linspace(0.0, 1.0, 64 * (1 + int(np.abs(d).max())))]
    for ax in range(3):
        if d[ax] != 0:
            lo, hi = sorted((a[ax], b[ax]))
            planes = np.arange(math.floor(lo) + 0.5, hi + 1.0, 1.0)
            ts.append((planes - a[ax]) / d[ax])
    t = np.concatenate(ts)
    t = t[(t >= 0) & (t <= 1)]
    pts = a + t[:, None] * d
    tol = 1e-9
    lo = np.ceil(pts - 0.5 - tol).astype(int)  # smallest i with i + 1/2 >= p
    hi = np.floor(pts + 0.5 + tol).astype(int)  # largest i with i - 1/2 <= p
    shape = np.array(occ.shape)
    for low, high in zip(lo, hi, strict=True):
        for i in range(low[0], high[0] + 1):
            for j in range(low[1], high[1] + 1):
                for k in range(low[2], high[2] + 1):
                    c = np.array([i, j, k])
                    if (c < 0).any() or (c >= shape).any() or occ[i, j, k]:
                        return True
    return False


def path_ok(occ: np.ndarray, path: np.ndarray, start, goal) -> bool:
    assert path.ndim == 2 and path.shape[1] == 3
    assert tuple(path[0]) == tuple(start) and tuple(path[-1]) == tuple(goal)
    return not any(segment_hits(occ, u, w) for u, w in itertools.pairwise(path))


# ---------------------------------------------------------------- scenarios


def build(s: dict) -> np.ndarray:
    occ = np.zeros(s["shape"], dtype=bool)
    for x0, y0, z0, x1, y1, z1 in s["boxes"]:
        occ[x0:x1, y0:y1, z0:z1] = True
    for x, y, z in s.get("free", []):
        occ[x, y, z] = False
    return occ


@pytest.mark.parametrize("method", list(PLANNERS))
@pytest.mark.parametrize("scenario", SCENARIOS, ids=[s["name"] for s in SCENARIOS])
def test_scenario(scenario: dict, method: str) -> None:
    occ = build(scenario)
    plan = PLANNERS[method]
    options = scenario.get("options", {})
    start, goal = scenario["start"], scenario["goal"]
    if scenario["expect"] == "error":
        with pytest.raises(PathError):
            plan(occ, start, goal, **options)
        return
    before = occ.copy()
    path = plan(occ, start, goal, **options)
    assert np.array_equal(occ, before), "the planner wrote to the grid"
    if scenario["expect"] == "none":
        assert path is None
        return
    assert path is not None
    assert path_ok(occ, path, start, goal)
    straight = math.dist(start, goal)
    assert path_length(path) >= straight - 1e-9
    if "max_ratio_to_straight" in scenario:
        assert path_length(path) <= scenario["max_ratio_to_straight"] * straight
    if scenario.get("direct") and method != "a_star" and not options.get("no_vertical"):
        assert len(path) <= 2
    if method == "theta":
        reference = a_star(occ, start, goal, **options)
        assert reference is not None
        assert path_length(path) <= path_length(reference) + 1e-9


def test_paper_scenario_theta_shorter_than_a_star() -> None:
    s = next(s for s in SCENARIOS if s["name"].startswith("paper-like"))
    occ = build(s)
    a = search(occ, s["start"], s["goal"], method="a_star")
    t = search(occ, s["start"], s["goal"], method="theta")
    lz = search(occ, s["start"], s["goal"], method="lazy_theta")
    assert t.length < a.length  # any-angle beats the 26-neighbour grid path here
    assert lz.length < a.length
    assert t.los_checks > 0 and lz.los_checks > 0 and a.los_checks == 0


def test_no_search_when_in_sight() -> None:
    occ = np.zeros((40, 40, 10), bool)
    occ[20, 0:10, :] = True  # off the straight line
    r = search(occ, (1, 30, 2), (38, 35, 7), method="theta")
    assert r.status == "direct" and r.expansions == 0 and len(r.path) == 2
    r = search(occ, (1, 30, 2), (38, 35, 7), method="a_star")
    assert r.status == "found" and r.expansions > 0


def test_no_path_returns_quickly() -> None:
    occ = np.zeros((120, 120, 40), bool)
    occ[60:63, 60:63, 20:23] = True
    occ[61, 61, 21] = False  # sealed pocket
    search(occ, (1, 1, 1), (61, 61, 21), method="theta")  # compile outside the timing
    t0 = time.perf_counter()
    for method in PLANNERS:
        assert PLANNERS[method](occ, (1, 1, 1), (61, 61, 21)) is None
        assert PLANNERS[method](occ, (61, 61, 21), (1, 1, 1)) is None
    assert time.perf_counter() - t0 < 1.0


def test_alpha_weights_the_heuristic() -> None:
    occ = np.zeros((40, 40, 6), bool)
    occ[20, 5:40, :] = True
    occ[10:20, 5, :] = True
    opt = search(occ, (5, 30, 2), (35, 30, 2), method="theta", alpha=1.0)
    fast = search(occ, (5, 30, 2), (35, 30, 2), method="theta", alpha=3.0)
    assert fast.path is not None and opt.path is not None
    assert fast.expansions < opt.expansions
    assert path_ok(occ, fast.path, (5, 30, 2), (35, 30, 2))
    with pytest.raises(PathError):
        search(occ, (5, 30, 2), (35, 30, 2), alpha=0.0)


def test_no_vertical_paths_have_no_vertical_segment() -> None:
    occ = np.zeros((12, 12, 20), bool)
    occ[3:9, 3:9, 0:15] = True  # a tower to climb over
    start, goal = (1, 6, 1), (10, 6, 1)
    for method, plan in PLANNERS.items():
        path = plan(occ, start, goal, no_vertical=True)
        assert path is not None, method
        steps = np.diff(path, axis=0)
        assert (np.abs(steps[:, :2]).sum(axis=1) > 0).all(), method
        assert path_ok(occ, path, start, goal)


def test_bad_inputs() -> None:
    occ = np.zeros((5, 5, 5), bool)
    with pytest.raises(PathError, match="outside"):
        theta_star(occ, (0, 0, -1), (4, 4, 4))
    with pytest.raises(PathError, match="three integer"):
        theta_star(occ, (0.5, 0, 0), (4, 4, 4))
    with pytest.raises(PathError, match="3-D"):
        theta_star(np.zeros((5, 5), bool), (0, 0, 0), (4, 4, 4))
    with pytest.raises(PathError, match="unknown search method"):
        search(occ, (0, 0, 0), (4, 4, 4), method="dijkstra")


# ---------------------------------------------------------------- line of sight


def test_bresenham_misses_an_edge_touch_that_supercover_catches() -> None:
    occ = np.zeros((3, 3, 1), bool)
    occ[1, 0, 0] = True  # shares only an edge with the diagonal (0,0,0) -> (1,1,0)
    a, b = (0, 0, 0), (1, 1, 0)
    assert segment_hits(occ, np.array(a), np.array(b))  # the segment touches the voxel
    assert line_of_sight(occ, a, b, method="bresenham")  # the paper's test lets it through
    assert not line_of_sight(occ, a, b)  # the supercover does not
    # A 3-D line passing through voxel edges: Bresenham misses some voxels touching it.
    occ3 = np.zeros((5, 3, 3), bool)
    a3, b3 = np.array([0, 0, 0]), np.array([4, 2, 2])
    missed = []
    for cell in np.ndindex(occ3.shape):
        if cell in ((0, 0, 0), (4, 2, 2)):
            continue
        trial = occ3.copy()
        trial[cell] = True
        if line_of_sight(trial, a3, b3, method="bresenham") and segment_hits(trial, a3, b3):
            missed.append(cell)
            assert not line_of_sight(trial, a3, b3)
    assert missed, "Bresenham should miss at least one voxel touching this 3-D line"


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.05, 0.5),
    shape=st.tuples(st.integers(2, 9), st.integers(2, 9), st.integers(1, 6)),
)
def test_supercover_is_exact(seed: int, density: float, shape: tuple[int, int, int]) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < density
    a = np.array([rng.integers(0, n) for n in shape])
    b = np.array([rng.integers(0, n) for n in shape])
    assert line_of_sight(occ, a, b) == (not segment_hits(occ, a, b))


# ---------------------------------------------------------------- properties of the planners


@st.composite
def grids(draw: st.DrawFn) -> tuple[np.ndarray, tuple[int, ...], tuple[int, ...]]:
    shape = (draw(st.integers(4, 14)), draw(st.integers(4, 14)), draw(st.integers(1, 7)))
    seed = draw(st.integers(0, 2**31 - 1))
    density = draw(st.floats(0.0, 0.4))
    rng = np.random.default_rng(seed)
    occ = rng.random(shape) < density
    if draw(st.booleans()):  # a wall with random holes, the paper's kind of obstacle
        x = shape[0] // 2
        occ[x, :, :] = rng.random(shape[1:]) < 0.85
    free = np.argwhere(~occ)
    if len(free) < 2:
        occ[0, 0, 0] = occ[-1, -1, -1] = False
        free = np.argwhere(~occ)
    i, j = rng.choice(len(free), size=2, replace=len(free) < 2)
    return occ, tuple(int(v) for v in free[i]), tuple(int(v) for v in free[j])


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(case=grids())
def test_planner_properties(case: tuple[np.ndarray, tuple[int, ...], tuple[int, ...]]) -> None:
    occ, start, goal = case
    results = {m: plan(occ, start, goal) for m, plan in PLANNERS.items()}
    found = {m: r is not None for m, r in results.items()}
    assert len(set(found.values())) == 1, f"planners disagree on reachability: {found}"
    if not found["a_star"]:
        return
    for method, path in results.items():
        assert path is not None
        assert path_ok(occ, path, start, goal), method
    la = path_length(results["a_star"])
    assert path_length(results["theta"]) <= la + 1e-9
    assert path_length(results["lazy_theta"]) >= math.dist(start, goal) - 1e-9
