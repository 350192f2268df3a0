"""When each drone of a team starts (seconds after the first), for `gcs validate` and `gcs fly`
with several missions: `--start-delays S1,S2,...`, else the plan report's (`--plan-report`),
else what `gcs plan` wrote into each mission file ("sprayStartDelay"), else all at once."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.errors import GcsError
from gcs.mission.items import Mission

__all__ = ["plan_separation", "start_delays"]


def plan_separation(path: str | Path | None) -> dict[str, Any]:
    """The `separation` object of a plan report (empty without a report)."""
    if path is None:
        return {}
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise GcsError(f"cannot read the plan report {path}: {exc}") from None
    sep = data.get("separation") if isinstance(data, dict) else None
    return sep if isinstance(sep, dict) else {}


def start_delays(
    text: str | None, plan: dict[str, Any], missions: Sequence[Mission]
) -> list[float]:
    """The start delay of each of `missions` (see the module docstring)."""
    k = len(missions)
    given = plan.get("start_delays_s")
    if text:
        try:
            delays = [float(x) for x in text.split(",")]
        except ValueError:
            raise GcsError(f"--start-delays: numbers of seconds, got {text!r}") from None
        if len(delays) != k:
            raise GcsError(f"--start-delays gives {len(delays)} delays for {k} drones")
    elif isinstance(given, dict):
        delays = [float(given.get(str(d), 0.0)) for d in range(1, k + 1)]
    else:
        delays = [m.start_delay_s for m in missions]
    if any(not d >= 0.0 for d in delays):
        raise GcsError("start delays must be seconds >= 0")
    return delays
