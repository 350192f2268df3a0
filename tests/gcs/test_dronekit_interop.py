"""DroneKit (dronekit2, an independent MAVLink client) against our SITL: connect(wait_ready=True),
parameters, the attributes DroneKit derives from ArduCopter's telemetry."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import pytest
from sitl_helpers import free_udp_port, running_sitl

dronekit = pytest.importorskip("dronekit")


def _until(check: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(0.05)
    return check()


def _connect(url: str) -> Any:
    return dronekit.connect(url, wait_ready=True, timeout=20, heartbeat_timeout=15)


def test_connect_wait_ready_reads_and_sets_parameters() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        t0 = time.monotonic()
        vehicle = _connect(f"udpout:127.0.0.1:{port}")
        try:
            assert time.monotonic() - t0 < 10.0
            assert len(vehicle.parameters) == sitl.ap.params.count
            assert vehicle.parameters["WPNAV_SPEED"] == sitl.ap.params.get("WPNAV_SPEED")
            assert vehicle.parameters["RTL_ALT"] == 1500.0
            vehicle.parameters["WPNAV_SPEED"] = 750.0  # waits for the PARAM_VALUE echo
            assert sitl.ap.params.get("WPNAV_SPEED") == 750.0
            # an INT16: ArduPilot keeps 42, so DroneKit's own wait for 42.7 would time out
            assert vehicle.parameters.set("LAND_SPEED", 42.7, retries=0) is False
            assert _until(lambda: vehicle.parameters["LAND_SPEED"] == 42.0)
            assert sitl.ap.params.get("LAND_SPEED") == 42.0
            assert vehicle.gps_0.fix_type == 3 and vehicle.gps_0.satellites_visible >= 6
            assert _until(lambda: vehicle.is_armable)
            assert vehicle.ekf_ok
            assert vehicle.mode.name == "STABILIZE" and not vehicle.armed
            assert vehicle.system_status.state == "STANDBY"
            assert _until(lambda: vehicle.version.major is not None)
            version = vehicle.version
            assert (version.major, version.minor, version.patch) == (4, 5, 7)
            assert version.is_stable() and str(version).startswith("APM:Copter-4.5.7")
            assert vehicle.capabilities.mission_int and vehicle.capabilities.command_int
            assert vehicle.battery.voltage is not None and vehicle.battery.level == 100
        finally:
            vehicle.close()


def test_connect_to_a_sitl_that_sends_to_dronekit() -> None:
    """`gcs sim --connect udpout:...` with DroneKit listening, as connect('127.0.0.1:P') does."""
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}"):
        vehicle = _connect(f"udpin:127.0.0.1:{port}")
        try:
            assert vehicle.parameters["SYSID_THISMAV"] == 1.0
            assert vehicle.is_armable or _until(lambda: vehicle.is_armable)
        finally:
            vehicle.close()


def test_two_dronekit_clients_on_one_tcp_listener() -> None:
    from sitl_helpers import free_tcp_port

    port = free_tcp_port()
    with running_sitl(f"tcpin:127.0.0.1:{port}") as sitl:
        first = _connect(f"tcp:127.0.0.1:{port}")
        second = _connect(f"tcp:127.0.0.1:{port}")
        try:
            assert len(sitl.link.peers()) == 2
            second.parameters["WPNAV_RADIUS"] = 350.0
            # the PARAM_SET echo reaches the other client too (broadcast, as ArduPilot)
            assert _until(lambda: first.parameters["WPNAV_RADIUS"] == 350.0)
            assert first.gps_0.fix_type == 3 and second.gps_0.fix_type == 3
        finally:
            first.close()
            second.close()
