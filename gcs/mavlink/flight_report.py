"""The flight report of `gcs fly` (JSON) and reading it back for `gcs fly --resume`.

Keys: `completed`, `end` (why the flight ended), `mission` (the .plan flown), `sprayed` (the
plants the vehicle reported sprayed, in order: id, vehicle time, position, mission seq),
`unsprayed` (ids still to spray, in mission order; `partly_sprayed` those among them whose
hover was cut short after the pump started: a resume sprays them again), `items_reached`,
`flight_time_s`, `battery_used_pct`, `landed_at`, `stopped_at_item` (the mission item number,
1-based as in the .plan, where the flight stopped; null when completed), `tlog` (the telemetry
log, readable by pymavlink), `actions` (operator actions), and `field_sprayed` (every plant
sprayed so far across this flight and the ones it resumed).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from gcs.errors import GcsError
from gcs.mavlink.flight import FlightOutcome
from planner.atomic import atomic_path

__all__ = ["flight_report", "read_flight_report", "write_flight_report"]


def flight_report(
    outcome: FlightOutcome,
    *,
    mission_path: Path,
    tlog_path: Path | None,
    seq_offset: int,
    earlier_sprayed: tuple[str, ...] = (),
    resumed_from: Path | None = None,
) -> dict[str, Any]:
    """The report as a JSON-ready dict."""
    done = {r.target_id for r in outcome.sprayed}
    earlier = set(earlier_sprayed)  # a field of 1000 plants: no tuple scan per record
    battery = outcome.battery_used_pct
    stopped = outcome.stopped_at_item
    return {
        "completed": outcome.completed,
        "end": outcome.end,
        "mission": str(mission_path),
        "sprayed": [
            {"id": r.target_id, "t_s": round(r.t_s, 2), "lat_deg": round(r.lat_deg, 8),
             "lon_deg": round(r.lon_deg, 8), "seq": r.seq}
            for r in outcome.sprayed
        ],
        "unsprayed": [p.target_id for p in outcome.plants if p.target_id not in done],
        "partly_sprayed": list(outcome.partly_sprayed),
        "plants": len(outcome.plants),
        "items_reached": list(outcome.items_reached),
        "flight_time_s": outcome.flight_time_s,
        "battery_start_pct": outcome.battery_start_pct,
        "battery_used_pct": None if battery is None else round(battery, 1),
        "landed_at": None
        if outcome.landed_at is None
        else {"lat_deg": round(outcome.landed_at[0], 8), "lon_deg": round(outcome.landed_at[1], 8)},
        "stopped_at_item": None if stopped is None else max(stopped - seq_offset + 1, 0),
        "tlog": None if tlog_path is None else str(tlog_path),
        "actions": list(outcome.actions),
        "field_sprayed": [*earlier_sprayed, *(r.target_id for r in outcome.sprayed
                                              if r.target_id not in earlier)],
        **({"resumed_from": str(resumed_from)} if resumed_from is not None else {}),
    }


def write_flight_report(report: dict[str, Any], path: Path) -> Path:
    """Write the report atomically (planner.atomic)."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    return path


def read_flight_report(path: Path) -> dict[str, Any]:
    """A report written by write_flight_report; GcsError naming the file when it is not one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise GcsError(f"{path}: no such flight report") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GcsError(f"{path}: not a flight report ({exc})") from None
    needed = ("completed", "mission", "sprayed", "field_sprayed")
    if not isinstance(doc, dict) or any(key not in doc for key in needed):
        raise GcsError(f"{path}: not a gcs fly report (keys {', '.join(needed)} expected)")
    return doc
