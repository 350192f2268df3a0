"""gcs.validate.stats.wilson against published values (Brown, Cai & DasGupta 2001; Newcombe)."""

from __future__ import annotations

import pytest

from gcs.validate.stats import wilson


@pytest.mark.parametrize(
    ("k", "n", "low", "high"),
    [
        (98, 100, 0.9300, 0.9945),
        (0, 10, 0.0, 0.2775),
        (10, 10, 0.7225, 1.0),
        (5, 10, 0.2366, 0.7634),
        (81, 263, 0.2553, 0.3662),  # Newcombe 1998, example (a)
        (1, 29, 0.0061, 0.1718),  # Newcombe 1998, example (c)
    ],
)
def test_wilson_95_matches_published_values(k: int, n: int, low: float, high: float) -> None:
    p = wilson(k, n)
    assert p.low == pytest.approx(low, abs=6e-5)
    assert p.high == pytest.approx(high, abs=6e-5)
    assert p.p == k / n


def test_wilson_other_confidence_and_edges() -> None:
    wide, narrow = wilson(50, 100, 0.99), wilson(50, 100, 0.90)
    assert wide.low < narrow.low < 0.5 < narrow.high < wide.high
    assert wilson(0, 0).low == 0.0 and wilson(0, 0).high == 1.0
    with pytest.raises(ValueError):
        wilson(5, 3)
