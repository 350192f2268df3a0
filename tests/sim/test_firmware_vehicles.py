"""`gcs upload` against test vehicles that run ArduPilot's and PX4's mission protocol, over UDP.

Each vehicle is only a heartbeat, an AUTOPILOT_VERSION answer and sim.sitl.mission_server in the
firmware's flavour, on a real loopback socket: what the ground station must cope with is the
firmware's protocol (legacy requests, normalised echo, partial uploads), not our flight model.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.errors import TransferError
from gcs.mavlink.link import Link, Timing, upload_mission
from gcs.mission.items import Mission, MissionItem
from sim.sitl.mission_server import MISSION, MissionServer

HOME = (45.0, 7.6, 250.0)
AUTOPILOT = {"ardupilot": 3, "px4": 12}
CAPABILITIES = (
    mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE
    | mavutil.mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)
FAST = Timing(ack_timeout_s=0.5, item_timeout_s=0.1, retries=5, attempts=1)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class FirmwareVehicle:
    """A MAVLink vehicle that is nothing but `flavour`'s mission protocol."""

    def __init__(self, url: str, flavour: str, *, drop: Callable[[Any], bool] | None = None):
        self.conn = mavutil.mavlink_connection(url, source_system=1, source_component=1)
        self.conn.mav = mavlink2.MAVLink(self.conn, srcSystem=1, srcComponent=1)  # MAVLink 2
        self.conn.mav.robust_parsing = True
        self.flavour = flavour
        self.drop = drop or (lambda msg: False)
        self.server = MissionServer(
            mav=self.conn.mav, flavour=flavour,  # type: ignore[arg-type]
            home=lambda: HOME, item_timeout_s=0.1 if flavour == "ardupilot" else None,
            upload_timeout_s=1.5,
        )  # fmt: skip
        self.requests: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        mav, last_beat = self.conn.mav, 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last_beat > 0.2:
                last_beat = now
                mav.send(mav.heartbeat_encode(2, AUTOPILOT[self.flavour], 0x51, 0, 4))
            msg = self.conn.recv_match(blocking=True, timeout=0.02)
            out: list[Any] = []
            if msg is not None and msg.get_type() == "COMMAND_LONG" and msg.command in (512, 520):
                zero = [0] * 8
                out.append(mav.autopilot_version_encode(
                    CAPABILITIES, 0x04050700, 0, 0, 0, zero, zero, zero, 0, 0, 0
                ))  # fmt: skip
            elif msg is not None and msg.get_type().startswith("MISSION_") and not self.drop(msg):
                out += self.server.handle(msg, time.monotonic())
            out += self.server.tick(time.monotonic())
            for m in out:
                if m.get_type() in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    self.requests.append(m.get_type())
                mav.send(m)

    def __enter__(self) -> FirmwareVehicle:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.conn.close()


@contextmanager
def vehicle_and_link(flavour: str, **kw: Any) -> Iterator[tuple[FirmwareVehicle, Link]]:
    port = free_udp_port()
    with (
        FirmwareVehicle(f"udpin:127.0.0.1:{port}", flavour, **kw) as vehicle,
        Link(f"udpout:127.0.0.1:{port}") as link,
    ):
        link.wait_vehicle(5.0)
        yield vehicle, link


def survey(n: int, *, far: bool = True) -> Mission:
    """Takeoff, n waypoints far from the equator's float32 sweet spot, RTL."""
    items = [MissionItem.takeoff(12.0)]
    for i in range(n):
        lat = HOME[0] + 1.2345678e-3 * i + (0.5 if far else 0.0)
        items.append(MissionItem.waypoint(lat, HOME[1] + 7.654321e-4 * i, 10.057 + i, hold_s=2.0))
    items.append(MissionItem.return_to_launch())
    return Mission(items=tuple(items), home_lat_deg=HOME[0], home_lon_deg=HOME[1],
                   home_alt_m=HOME[2])  # fmt: skip


@pytest.mark.parametrize("flavour", ["ardupilot", "px4"])
def test_gcs_upload_succeeds_stores_every_position_exactly_and_verifies(flavour: str) -> None:
    mission = survey(12)
    with vehicle_and_link(flavour) as (vehicle, link):
        assert link.vehicle is not None and link.vehicle.firmware == flavour
        result = upload_mission(link, mission, timing=FAST, check_params=False)
        stored = vehicle.server.lists[MISSION]
    first = 1 if flavour == "ardupilot" else 0  # ArduPilot keeps home at seq 0
    assert len(stored) == len(mission.items) + first
    for sent, kept in zip(mission.items, stored[first:], strict=True):
        if sent.has_position:  # to 1e-7 deg: the ground station answered with MISSION_ITEM_INT
            assert (kept.x, kept.y) == (round(sent.lat_deg * 1e7), round(sent.lon_deg * 1e7))
    alts = [k.z for k in stored[first + 1 : first + 13]]
    if flavour == "ardupilot":  # whole centimetres, truncated
        assert alts[0] == pytest.approx(10.05, abs=1e-5)
        assert set(vehicle.requests) == {"MISSION_REQUEST"}
    else:
        assert alts[0] == pytest.approx(10.057, abs=1e-5)
        assert "MISSION_REQUEST_INT" in vehicle.requests
    assert len(result.downloaded.items) == len(mission.items)


def test_a_cut_off_upload_on_ardupilot_leaves_a_partial_mission_and_says_so() -> None:
    old = survey(8, far=False)
    new = survey(8)
    cut = {"on": False}

    def drop(msg: Any) -> bool:  # the radio dies after item 4 of the second upload
        return cut["on"] and msg.get_type().startswith("MISSION_ITEM") and msg.seq > 4

    with vehicle_and_link("ardupilot", drop=drop) as (vehicle, link):
        upload_mission(link, old, timing=FAST, check_params=False)
        cut["on"] = True
        with pytest.raises(TransferError, match=r"partial mission"):
            upload_mission(link, new, timing=FAST, check_params=False)
        stored = vehicle.server.lists[MISSION]
    assert len(stored) == len(new.items) + 1  # truncated/extended to the new count
    assert [s.x for s in stored[1:5]] == [
        0 if math.isnan(i.lat_deg) else round(i.lat_deg * 1e7) for i in new.items[:4]
    ]
    assert stored[6].x == round(old.items[5].lat_deg * 1e7)  # old items behind the new ones


def test_a_cut_off_upload_on_px4_keeps_the_old_mission_and_says_so() -> None:
    near = survey(8, far=False)
    old = Mission(items=(MissionItem.takeoff(15.0), *near.items[1:-1], MissionItem.land()),
                  home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=HOME[2])  # fmt: skip
    cut = {"on": False}

    def drop(msg: Any) -> bool:
        return cut["on"] and msg.get_type().startswith("MISSION_ITEM") and msg.seq > 4

    with vehicle_and_link("px4", drop=drop) as (vehicle, link):
        upload_mission(link, old, timing=FAST, check_params=False)
        before = vehicle.server.lists[MISSION]
        cut["on"] = True
        with pytest.raises(TransferError, match=r"old mission"):
            upload_mission(link, survey(8), timing=FAST, check_params=False)
        assert vehicle.server.lists[MISSION] == before


def test_px4_keeping_an_old_mission_with_the_same_start_is_not_called_partial() -> None:
    new = survey(8)
    old = Mission(items=(*new.items[:-1], MissionItem.land()),  # same takeoff and waypoints
                  home_lat_deg=HOME[0], home_lon_deg=HOME[1], home_alt_m=HOME[2])  # fmt: skip
    cut = {"on": False}

    def drop(msg: Any) -> bool:
        return cut["on"] and msg.get_type().startswith("MISSION_ITEM") and msg.seq > 4

    with vehicle_and_link("px4", drop=drop) as (vehicle, link):
        upload_mission(link, old, timing=FAST, check_params=False)
        cut["on"] = True
        with pytest.raises(TransferError, match=r"kept its old mission") as info:
            upload_mission(link, new, timing=FAST, check_params=False)
        assert "partial" not in str(info.value)
