"""Helpers for tests that run the SITL on real loopback sockets."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator
from contextlib import contextmanager

from gcs.mission.items import Mission, MissionItem
from sim.sitl.autopilot import AutopilotConfig
from sim.sitl.sitl import Sitl, build_autopilot

HOME = (45.0, 7.6)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def survey(n_items: int, *, spacing_deg: float = 2e-5) -> Mission:
    """A takeoff, `n_items - 3` waypoints on a lawnmower, spray on/off and RTL."""
    items = [MissionItem.takeoff(10.0), MissionItem.sprayer(True)]
    rows = n_items - 4
    for i in range(rows):
        lat = HOME[0] + (i // 10) * spacing_deg
        lon = HOME[1] + ((i % 10) if (i // 10) % 2 == 0 else 9 - i % 10) * spacing_deg
        items.append(MissionItem.waypoint(lat, lon, 10.0 + (i % 3), hold_s=float(i % 2)))
    items += [MissionItem.sprayer(False), MissionItem.return_to_launch()]
    assert len(items) == n_items and not math.isnan(items[2].lat_deg)
    return Mission(items=tuple(items), home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=0.0)


@contextmanager
def running_sitl(
    url: str,
    *,
    speedup: float = 1.0,
    signing_key: bytes | None = None,
    model: str = "kinematic",
    config: AutopilotConfig | None = None,
) -> Iterator[Sitl]:
    autopilot = build_autopilot(home_lat_lon=HOME, model=model, config=config)
    sitl = Sitl(autopilot, url, speedup=speedup, signing_key=signing_key)
    sitl.start()
    try:
        yield sitl
    finally:
        sitl.stop()
