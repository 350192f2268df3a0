"""DroneKit (dronekit2, an independent MAVLink client) flies our SITL over real UDP the way its
own examples fly ArduCopter: GUIDED, arm, simple_takeoff, simple_goto (MISSION_ITEM with
current = 2), RTL, land and disarm, then arm and fly again; and `vehicle.commands` uploads and
downloads a mission (ArduPilot's legacy MISSION_REQUEST / MISSION_ITEM exchange)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import pytest
from sitl_helpers import HOME, free_udp_port, running_sitl

dronekit = pytest.importorskip("dronekit")

SPEEDUP = 20.0


def _until(check: Callable[[], bool], timeout_s: float) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if check():
            return True
        time.sleep(0.02)
    return check()


def _connect(url: str) -> Any:
    return dronekit.connect(url, wait_ready=True, timeout=20, heartbeat_timeout=15)


def _north_east(lat_deg: float, lon_deg: float) -> tuple[float, float]:
    north = math.radians(lat_deg - HOME[0]) * 6_367_000.0
    east = math.radians(lon_deg - HOME[1]) * 6_378_000.0 * math.cos(math.radians(HOME[0]))
    return north, east


def _take_off(vehicle: Any, alt_m: float) -> None:
    vehicle.wait_for_mode("GUIDED", timeout=5)
    _until(lambda: vehicle.is_armable, 5.0)
    vehicle.arm(timeout=5)
    vehicle.simple_takeoff(alt_m)
    assert _until(lambda: vehicle.location.global_relative_frame.alt >= alt_m * 0.95, 10.0)


def test_guided_takeoff_goto_rtl_and_fly_again() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        vehicle = _connect(f"udpout:127.0.0.1:{port}")
        try:
            _take_off(vehicle, 10.0)
            target = dronekit.LocationGlobalRelative(HOME[0] + 2e-4, HOME[1] + 1e-4, 12.0)
            vehicle.simple_goto(target)  # MISSION_ITEM current=2, frame GLOBAL_RELATIVE_ALT

            def there() -> bool:
                here = vehicle.location.global_relative_frame
                dn, de = _north_east(here.lat, here.lon)
                tn, te = _north_east(target.lat, target.lon)
                return math.hypot(dn - tn, de - te) < 1.0 and abs(here.alt - 12.0) < 0.5

            assert _until(there, 10.0), vehicle.location.global_relative_frame
            assert vehicle.mode.name == "GUIDED"
            vehicle.mode = dronekit.VehicleMode("RTL")
            assert _until(lambda: not vehicle.armed, 15.0), "RTL did not land and disarm"
            assert vehicle.mode.name == "RTL"
            assert vehicle.location.global_relative_frame.alt < 0.5
            # a second flight from the same vehicle, without a restart
            _take_off(vehicle, 5.0)
            assert sitl.ap.model.armed and not sitl.ap.model.landed
        finally:
            vehicle.close()


def _mission(home: Any) -> list[Any]:
    frame = 3  # MAV_FRAME_GLOBAL_RELATIVE_ALT
    cmds = [dronekit.Command(0, 0, 0, frame, 22, 0, 0, 0, 0, 0, 0, 0, 0, 10.0)]
    for k in range(4):
        cmds.append(dronekit.Command(0, 0, 0, frame, 16, 0, 0, float(k % 2), 0, 0, 0,
                                     home[0] + 1e-4 * (k + 1), home[1] + 5e-5 * k, 10.0 + k))
    cmds.append(dronekit.Command(0, 0, 0, frame, 20, 0, 0, 0, 0, 0, 0, 0, 0, 0))
    return cmds


def test_vehicle_commands_upload_download_and_fly_in_auto() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        vehicle = _connect(f"udpout:127.0.0.1:{port}")
        try:
            cmds = vehicle.commands
            cmds.download()
            cmds.wait_ready(timeout=10)
            cmds.clear()
            sent = _mission(HOME)
            for cmd in sent:
                cmds.add(cmd)
            cmds.upload(timeout=15)
            stored = sitl.ap.server.lists[0]
            assert len(stored) == len(sent) + 1  # home at seq 0
            assert [item.command for item in stored[1:]] == [c.command for c in sent]
            cmds.download()
            cmds.wait_ready(timeout=10)
            assert cmds.count == len(sent)
            for got, want in zip(cmds, sent, strict=True):
                assert got.command == want.command
                if want.command == 16:  # float32 MISSION_ITEM both ways: ~1e-7 deg
                    assert got.x == pytest.approx(want.x, abs=2e-6)
                    assert got.y == pytest.approx(want.y, abs=2e-6)
                    assert got.z == pytest.approx(want.z, abs=0.01)
            # fly it: arm in GUIDED, then AUTO (how a ground station starts a mission)
            vehicle.wait_for_mode("GUIDED", timeout=5)
            vehicle.arm(timeout=5)
            vehicle.mode = dronekit.VehicleMode("AUTO")
            assert _until(lambda: not vehicle.armed, 40.0), "the mission did not end"
            assert sitl.ap.reached == list(range(1, len(sent) + 1))
        finally:
            vehicle.close()
