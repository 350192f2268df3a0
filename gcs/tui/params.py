"""The planning parameters the TUI edits: their fields, defaults and parsing into a PlanRequest.

Pure (no Textual): the form widget shows FIELDS and CHOICES, and `plan_request` turns the texts
the operator typed into a PlanRequest, with GcsError messages naming the field at fault.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from gcs.commands._args import parse_lat_lon
from gcs.errors import GcsError
from gcs.mission.planning import PlanRequest


@dataclass(frozen=True, slots=True, kw_only=True)
class NumberField:
    """A numeric parameter: `key` is the PlanRequest field; `low` is the bound, inclusive or
    not; `optional` fields may be left blank (None)."""

    key: str
    label: str
    default: str
    low: float = 0.0
    low_inclusive: bool = False
    integer: bool = False
    optional: bool = False


FIELDS: tuple[NumberField, ...] = (
    NumberField(key="clearance_m", label="clearance (m)", default="1.0", low_inclusive=True),
    NumberField(key="voxel_m", label="voxel (m)", default="0.5"),
    NumberField(key="speed_m_s", label="speed (m/s)", default="5.0"),
    NumberField(key="spray_height_m", label="spray height (m)", default="4.0"),
    NumberField(key="tank_l", label="tank (L, blank: none)", default="", optional=True),
    NumberField(key="dose_l", label="dose (L/plant)", default="0.25", low_inclusive=True),
    NumberField(key="drones", label="drones", default="1", low=1, low_inclusive=True,
                integer=True),
    NumberField(key="seed", label="seed", default="0", low=-math.inf, integer=True),
)  # fmt: skip

CHOICES: dict[str, tuple[str, tuple[str, ...]]] = {
    "solver": ("solver", ("auto", "ga", "nn")),
    "refill_mode": ("refill mode", ("land", "loiter")),
    "alt_frame": ("altitude frame", ("relative", "amsl", "terrain")),
    "spray_action": ("spray action", ("sprayer", "servo", "relay")),
    "firmware": ("firmware", ("ardupilot", "px4")),
}


def parse_number(spec: NumberField, text: str) -> float | int | None:
    """The value of one field, or GcsError naming it."""
    text = text.strip()
    if not text:
        if spec.optional:
            return None
        raise GcsError(f"{spec.label}: a value is needed")
    try:
        value: float | int = int(text) if spec.integer else float(text)
    except ValueError:
        kind = "a whole number" if spec.integer else "a number"
        raise GcsError(f"{spec.label}: {text!r} is not {kind}") from None
    if not math.isfinite(value):
        raise GcsError(f"{spec.label}: must be finite, got {text}")
    ok = value >= spec.low if spec.low_inclusive else value > spec.low
    if not ok:
        sign = ">=" if spec.low_inclusive else ">"
        raise GcsError(f"{spec.label}: must be {sign} {spec.low:g}, got {text}")
    return value


def _path(label: str, text: str, *, optional: bool = False) -> Path | None:
    text = text.strip()
    if not text:
        if optional:
            return None
        raise GcsError(f"{label}: give a file path (or press d for the demo vineyard)")
    return Path(text).expanduser()


def plan_request(paths: Mapping[str, str], values: Mapping[str, str]) -> PlanRequest:
    """PlanRequest from the texts of the form: paths has dem, targets, obstacles, home;
    values has every FIELDS key and CHOICES key (missing ones take their defaults)."""
    dem = _path("DEM", paths.get("dem", ""))
    targets = _path("targets", paths.get("targets", ""))
    assert dem is not None and targets is not None
    home_text = paths.get("home", "").strip()
    kwargs: dict[str, object] = {
        "dem": dem,
        "targets": targets,
        "obstacles": _path("obstacles", paths.get("obstacles", ""), optional=True),
        "home": parse_lat_lon(home_text) if home_text else None,
    }
    for spec in FIELDS:
        kwargs[spec.key] = parse_number(spec, values.get(spec.key, spec.default))
    for key, (label, options) in CHOICES.items():
        choice = values.get(key, options[0])
        if choice not in options:
            raise GcsError(f"{label}: {choice!r} is not one of {', '.join(options)}")
        kwargs[key] = choice
    return PlanRequest(**kwargs)  # type: ignore[arg-type]
