"""COMMAND_LONG with retries, and starting a mission the way QGroundControl does on
ArduCopter (which with AUTO_OPTIONS 0 does not arm in AUTO): GUIDED, arm, MISSION_START.
Used by `gcs validate` (against its SITL) and `gcs fly` (against any vehicle)."""

from __future__ import annotations

import time

from gcs.errors import GcsError, LinkError
from gcs.mavlink.link import Link

GUIDED = 4  # ArduCopter custom mode
_SET_MODE, _ARM, _MISSION_START = 176, 400, 300


def command_long(link: Link, command: int, *params: float, timeout_s: float = 3.0) -> int:
    """Send COMMAND_LONG until its COMMAND_ACK arrives; returns MAV_RESULT."""
    vehicle = link.vehicle
    assert vehicle is not None
    p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
    end = time.monotonic() + timeout_s
    confirmation = 0
    while time.monotonic() < end:
        link.send(
            link.mav.command_long_encode(
                vehicle.system_id, vehicle.component_id, command, confirmation, *p
            )
        )
        confirmation = min(confirmation + 1, 255)
        resend = time.monotonic() + 0.3
        while (now := time.monotonic()) < resend:
            msg = link.recv(resend - now)
            if (
                msg is not None
                and msg.get_type() == "COMMAND_ACK"
                and msg.command == command
                and msg.get_srcSystem() == vehicle.system_id
            ):
                return int(msg.result)
    raise LinkError(f"the vehicle did not acknowledge command {command}")


def start_mission(link: Link) -> None:
    """GUIDED, arm, MISSION_START; GcsError naming the step the vehicle refused."""
    if command_long(link, _SET_MODE, 1.0, float(GUIDED)) != 0:
        raise GcsError("the vehicle refused GUIDED mode (needed to arm for the mission)")
    result = command_long(link, _ARM, 1.0)
    if result != 0:
        raise GcsError(f"the vehicle refused to arm (MAV_RESULT {result}); see its messages")
    result = command_long(link, _MISSION_START, 0.0, 0.0)
    if result != 0:
        raise GcsError(f"the vehicle refused to start the mission (MAV_RESULT {result})")
