"""Which vehicle on the link is the drone the operator picked.

A plan's drone k is the vehicle with system id k when one link carries several vehicles (as
`gcs sim --vehicles K`, `gcs demo --drones K` and `gcs fly` with several files number them);
when the link carries one vehicle (each drone on its own radio, often all with the default
SYSID_THISMAV 1), it is that vehicle, whatever its id. `vehicles_heard` listens to the link's
autopilot heartbeats for a moment to tell the two cases apart.
"""

from __future__ import annotations

import threading
import time

from gcs.errors import GcsError, TransferCancelledError
from gcs.mavlink.link import Link

_GCS_TYPE = 6  # MAV_TYPE_GCS
_AUTOPILOT_COMPONENT = 1  # MAV_COMP_ID_AUTOPILOT1
SETTLE_S = 1.2  # s after the first heartbeat to listen for more vehicles (they beat at 1 Hz)


def vehicles_heard(
    link: Link,
    *,
    expect: int,
    timeout_s: float,
    cancel: threading.Event | None = None,
    settle_s: float = SETTLE_S,
) -> tuple[int, ...]:
    """The system ids of the vehicles whose autopilot heartbeats arrive on `link` (sorted):
    listens up to `timeout_s` for the first one, then `settle_s` more or until `expect` are
    heard. Empty when none answered (the caller's wait for the vehicle says why)."""
    heard: set[int] = set()
    end = time.monotonic() + timeout_s
    while (now := time.monotonic()) < end and len(heard) < expect:
        if cancel is not None and cancel.is_set():
            raise TransferCancelledError("cancelled while waiting for the vehicles' heartbeats")
        link.heartbeat(now)
        msg = link.recv(min(0.1, end - now))
        if msg is None or msg.get_type() != "HEARTBEAT":
            continue
        if msg.get_srcComponent() == _AUTOPILOT_COMPONENT and msg.type != _GCS_TYPE:
            if not heard:
                end = min(end, time.monotonic() + settle_s)
            heard.add(int(msg.get_srcSystem()))
    return tuple(sorted(heard))


def system_for(drone: int, heard: tuple[int, ...]) -> int | None:
    """The system id to talk to for `drone` (None: the one vehicle heard, or none heard)."""
    if len(heard) <= 1:
        return None
    if drone not in heard:
        ids = ", ".join(map(str, heard))
        raise GcsError(
            f"drone {drone}: the link carries vehicles {ids} but none with system id {drone} "
            "(drone k is the vehicle with SYSID_THISMAV k when several share a link)"
        )
    return drone
