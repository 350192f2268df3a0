"""Metric helpers against independent brute-force computations."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.guidance import Waypoint
from sim.loop import run
from sim.metrics import KEYS, cross_track_m, distance_to_polyline, validation_metrics
from sim.params import Q4T

coords = st.floats(-50.0, 50.0)
point = st.tuples(coords, coords, coords)


@settings(max_examples=80, deadline=None)
@given(line=st.lists(point, min_size=1, max_size=6), pts=st.lists(point, min_size=1, max_size=10))
def test_distance_to_polyline_matches_dense_sampling(line, pts) -> None:
    poly = np.array(line)
    p = np.array(pts)
    got = distance_to_polyline(p, poly)
    samples = [poly[:1]]
    for a, b in itertools.pairwise(poly):
        samples.append(a + np.linspace(0.0, 1.0, 2001)[:, None] * (b - a))
    dense = np.concatenate(samples)
    brute = np.linalg.norm(p[:, None, :] - dense[None, :, :], axis=2).min(axis=1)
    assert np.all(got <= brute + 1e-9)
    seg = max(float(np.linalg.norm(np.diff(poly, axis=0), axis=1).max(initial=0.0)), 1e-9)
    assert np.all(brute - got <= seg / 2000 + 1e-9)


def test_metrics_of_a_timed_out_flight_are_json_ready() -> None:
    wps = [Waypoint(pos_enu=(0.0, 0.0, 5.0)), Waypoint(pos_enu=(40.0, 0.0, 5.0))]
    flight = run(Q4T, wps, terrain=None, max_time_s=8.0)
    m = validation_metrics(flight)
    assert tuple(m) == KEYS
    assert m["completed"] is False and m["exit_status"] == "timeout"
    assert m["waypoints_reached"] == 1 and m["waypoints_total"] == 2
    assert m["min_obstacle_clearance_m"] is None
    assert len(cross_track_m(flight)) > 0 and m["max_cross_track_m"] < 0.2
    assert 0.0 < m["battery_left_pct"] < 100.0 and m["energy_wh"] > 0.0
