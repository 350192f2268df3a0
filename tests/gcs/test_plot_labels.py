"""Target names on the route figure never overlap each other or another target."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.mission.plot_labels import place_labels
from gcs.mission.route_plot import trip_colours


def _boxes(points, sizes, corners):
    return [
        (c[0], c[1], c[0] + s[0], c[1] + s[1])
        for c, s in zip(corners, sizes, strict=True)
        if c is not None
    ]


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@pytest.mark.parametrize("seed", range(4))
def test_placed_labels_overlap_nothing_and_crowds_drop_some(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = rng.uniform(0, 400, size=(250, 2))
    sizes = np.column_stack([rng.uniform(20, 45, 250), np.full(250, 8.0)])
    corners = place_labels(pts, sizes, marker_px=4.0)
    boxes = _boxes(pts, sizes, corners)
    assert 0 < len(boxes) < len(pts)  # this crowd cannot all be named
    for a, b in itertools.combinations(boxes, 2):
        assert not _overlap(a, b)
    placed = [k for k, c in enumerate(corners) if c is not None]
    for k, box in zip(placed, boxes, strict=True):
        for m, (x, y) in enumerate(pts):
            if m != k:
                assert not _overlap(box, (x - 4, y - 4, x + 4, y + 4))
        x, y = pts[k]  # and each label sits next to its own point
        assert abs(box[0] - x) <= sizes[k][0] + 4.01 and abs(box[1] - y) <= sizes[k][1] + 4.01
    assert place_labels(pts, sizes) == corners  # deterministic


def test_sparse_points_are_all_named_upper_right() -> None:
    pts = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    corners = place_labels(pts, np.full((3, 2), 10.0), gap_px=4.0)
    assert corners == [(4.0, 4.0), (104.0, 4.0), (4.0, 104.0)]


def test_every_trip_gets_its_own_colour() -> None:
    for count in (1, 7, 15, 40):
        colours = trip_colours(count)
        assert len(colours) == count == len(set(colours))
