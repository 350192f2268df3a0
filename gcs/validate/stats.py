"""The Wilson score interval of a success probability (Wilson 1927; Brown, Cai & DasGupta 2001).

For k successes in n trials and z the standard-normal quantile of the confidence (1.95996 for
95 %): centre (k + z^2/2) / (n + z^2), half-width z sqrt(k (n - k) / n + z^2 / 4) / (n + z^2).
Unlike the normal (Wald) interval it stays inside [0, 1] and does not collapse to a point
at k = 0 or k = n, which is where a validation that "always passed" sits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from scipy.stats import norm

__all__ = ["Proportion", "wilson"]


@dataclass(frozen=True, slots=True, kw_only=True)
class Proportion:
    """k of n with its point estimate and Wilson interval at `confidence`."""

    k: int
    n: int
    p: float
    low: float
    high: float
    confidence: float

    def to_json(self) -> dict[str, object]:
        return {"passed": self.k, "runs": self.n, "p": round(self.p, 6),
                "low": round(self.low, 6), "high": round(self.high, 6),
                "confidence": self.confidence}  # fmt: skip


def wilson(k: int, n: int, confidence: float = 0.95) -> Proportion:
    """The Wilson score interval of k successes in n trials (n = 0: the whole [0, 1])."""
    if not (0 <= k <= n):
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    if n == 0:
        return Proportion(k=0, n=0, p=math.nan, low=0.0, high=1.0, confidence=confidence)
    z = float(norm.ppf(0.5 + confidence / 2.0))
    z2 = z * z
    centre = (k + z2 / 2.0) / (n + z2)
    half = z * math.sqrt(k * (n - k) / n + z2 / 4.0) / (n + z2)
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return Proportion(k=k, n=n, p=k / n, low=low, high=high, confidence=confidence)
