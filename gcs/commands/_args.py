"""Parsers for command-line values shared by several commands (LAT,LON, SPEED,FROM_DEG, and
argparse types for positive finite numbers)."""

from __future__ import annotations

import argparse
import math

from gcs.errors import GcsError

__all__ = [
    "add_link_arguments",
    "at_least_one",
    "lat_lon_arg",
    "non_negative_float",
    "parse_lat_lon",
    "parse_wind",
    "positive_float",
]


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0 (seconds, speed-ups, distances)."""
    value = _finite(text)
    if value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = _finite(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return value


def at_least_one(text: str) -> int:
    """argparse type: a whole number >= 1 (drones, targets)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {text}")
    return value


def lat_lon_arg(text: str) -> tuple[float, float]:
    """argparse type around parse_lat_lon."""
    try:
        return parse_lat_lon(text)
    except GcsError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _two_numbers(text: str, what: str) -> tuple[float, float]:
    parts = text.replace(" ", "").split(",")
    try:
        a, b = (float(p) for p in parts)
    except ValueError:
        raise GcsError(f"{what} must be two numbers separated by a comma, got {text!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise GcsError(f"{what} must be finite numbers, got {text!r}")
    return a, b


def parse_lat_lon(text: str) -> tuple[float, float]:
    """'45.1,7.6' -> (45.1, 7.6), checked to be a latitude and a longitude."""
    lat, lon = _two_numbers(text, "the position LAT,LON")
    if not -90.0 < lat < 90.0 or not -180.0 <= lon <= 180.0:
        raise GcsError(f"{text!r} is not a valid LAT,LON")
    return lat, lon


def parse_wind(text: str) -> object:
    """'5,270' -> a sim.wind.ConstantWind of 5 m/s blowing from 270 deg (west)."""
    from sim.wind import MAX_WIND_M_S, ConstantWind

    speed_m_s, from_deg = _two_numbers(text, "the wind SPEED,FROM_DEG")
    if not 0.0 <= speed_m_s <= MAX_WIND_M_S:
        raise GcsError(
            f"wind speed {speed_m_s:g} m/s is outside 0..{MAX_WIND_M_S:g} m/s (no multirotor "
            "sprays in a gale; crop spraying stops well below 10 m/s)"
        )
    if not -360.0 <= from_deg <= 360.0:
        raise GcsError(f"wind direction {from_deg:g} deg is not a compass bearing (0..360)")
    return ConstantWind(speed_m_s=speed_m_s, from_deg=from_deg)


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    """--connect, --signing-key and --timeout: how a command reaches a vehicle."""
    parser.add_argument(
        "--connect", required=True, help="MAVLink connection, e.g. udpin:0.0.0.0:14550"
    )
    parser.add_argument("--signing-key", help="MAVLink 2 signing key, 64 hex digits")
    parser.add_argument(
        "--timeout",
        type=positive_float,
        default=10.0,
        help="seconds to wait for the vehicle (default 10)",
    )
