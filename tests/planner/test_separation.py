"""How close several drones come in the air on their planned timelines, and the staggered
starts that keep them apart."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.mission.planning import PlanRequest, plan
from planner.route import CLIMB_RATE_M_S
from planner.separation import REFILL_S, closest_approach, stagger, timeline


@pytest.fixture(scope="module")
def three_drones(vineyard):
    request = PlanRequest(
        dem=vineyard.dem, targets=vineyard.targets, obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg), drones=3, seed=1,
    )  # fmt: skip
    return plan(request).route


def test_a_timeline_runs_pad_to_pad_at_the_planned_pace(three_drones) -> None:
    route = three_drones
    for drone in (1, 2, 3):
        t, pos = timeline(route, drone)
        pad = route.launch_of(drone)
        assert np.allclose(pos[0], pad) and np.allclose(pos[-1], pad)
        assert (np.diff(t) >= 0).all()
        sorties = route.sorties_of(drone)
        flying = sum(s.length_m for s in sorties) / route.speed_m_s
        hover = sum(float(route.hover_s[list(s.target_index)].sum()) for s in sorties)
        climbs = sum(2 * route.takeoff_alt_m / CLIMB_RATE_M_S for _ in sorties)
        refills = REFILL_S * (len(sorties) - 1)
        assert t[-1] == pytest.approx(flying + hover + climbs + refills, rel=0.02)


def test_closest_approach_agrees_with_a_fine_resampling(three_drones) -> None:
    route = three_drones
    found = closest_approach(route)
    assert found is not None
    lines = {d: timeline(route, d) for d in (1, 2, 3)}
    end = max(float(t[-1]) for t, _ in lines.values())
    at = np.arange(0.0, end, 0.05)
    best = np.inf
    for a, b in itertools.combinations((1, 2, 3), 2):
        pa = np.column_stack([np.interp(at, lines[a][0], lines[a][1][:, i]) for i in range(3)])
        pb = np.column_stack([np.interp(at, lines[b][0], lines[b][1][:, i]) for i in range(3)])
        up = (np.linalg.norm(pa - route.launch_of(a), axis=1) > 0.5) | (
            np.linalg.norm(pb - route.launch_of(b), axis=1) > 0.5
        )
        best = min(best, float(np.linalg.norm(pa - pb, axis=1)[up].min()))
    assert found.distance_m == pytest.approx(best, abs=0.3)


def test_staggered_starts_keep_the_separation(three_drones) -> None:
    route = three_drones
    delays = stagger(route, 5.0)
    assert delays is not None and set(delays) == {2, 3}
    after = closest_approach(route, delays)
    assert after is not None and after.distance_m >= 5.0
    together = closest_approach(route)
    assert together is not None
    if together.distance_m < 5.0:
        assert max(delays.values()) > 0
    else:
        assert delays == {2: 0.0, 3: 0.0}
