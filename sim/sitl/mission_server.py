"""The vehicle side of the MAVLink mission protocol, as a state machine with no I/O inside.

`MissionServer.handle(msg, now_s)` takes one received message and returns the messages to send;
`tick(now_s)` re-requests lost items and abandons an upload whose ground station went silent.
Three lists are kept (mission, fence, rally) in `lists`, as the firmware stores them
(sim.sitl.mission_storage.StoredItem: what a download echoes).

The protocol is the one of a real firmware, chosen with `flavour`:

- "ardupilot" (default; sim.sitl.mission_ardupilot): legacy MISSION_REQUEST, 1 s re-request, 8 s
  upload timeout with OPERATION_CANCELLED, items written as they arrive (a cut-off upload leaves
  a partial mission), DENIED for a second uploader, home at seq 0, AP_Mission's storage;
- "px4" (sitl.mission_px4): MISSION_REQUEST_INT to INT clients, 250 ms retry, 5 s silent timeout,
  the list switched only once complete (a cut-off upload keeps the old one), no home at seq 0.

Each stored list has an `opaque_id` (CRC-32 of its stored content) that changes with the
content; pymavlink 2.4.50's dialect has no opaque_id fields on the wire, so it is only exposed
here.
"""

from __future__ import annotations

import logging
import zlib
from collections.abc import Callable
from typing import Any, ClassVar, Literal

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.mission_ardupilot import ArduPilotMissionProtocol
from sim.sitl.mission_px4 import PX4MissionProtocol
from sim.sitl.mission_storage import FENCE, MISSION, RALLY, StoredItem

__all__ = ["ALL", "FENCE", "FLAVOURS", "MISSION", "RALLY", "MissionServer", "StoredItem"]

log = logging.getLogger(__name__)

ALL = 255
Flavour = Literal["ardupilot", "px4"]
#: (re-request interval s, upload timeout s) of each firmware
FLAVOURS: dict[str, tuple[float, float]] = {"ardupilot": (1.0, 8.0), "px4": (0.25, 5.0)}


class MissionServer:
    """Mission, fence and rally lists of one vehicle, served over the mission protocol.

    `home` returns the vehicle's current home (lat_deg, lon_deg, alt_m AMSL) for seq 0 (PX4 has
    none); `on_change(mission_type)` is called when a stored list changed (at the end of an
    upload, complete or not, and on clear). `item_timeout_s` is the re-request interval and
    `upload_timeout_s` the silence after which an upload is dropped; None takes the firmware's
    own (ArduPilot 1 s / 8 s, PX4 250 ms / 5 s); tests scale them to loopback. `retries` is
    accepted for backward compatibility and ignored: neither firmware counts retries.
    """

    def __init__(
        self,
        *,
        mav: Any,
        capacity: int = 1000,
        item_timeout_s: float | None = None,
        retries: int = 20,
        home: Callable[[], tuple[float, float, float]] | None = None,
        on_change: Callable[[int], None] | None = None,
        flavour: Flavour = "ardupilot",
        upload_timeout_s: float | None = None,
    ) -> None:
        del retries
        if flavour not in FLAVOURS:
            raise ValueError(f"unknown autopilot flavour {flavour!r} (ardupilot or px4)")
        self.mav = mav
        self.capacity = capacity
        self.home = home if flavour == "ardupilot" else None
        self.on_change = on_change
        self.flavour = flavour
        self.lists: dict[int, tuple[StoredItem, ...]] = {MISSION: (), FENCE: (), RALLY: ()}
        interval, timeout = FLAVOURS[flavour]
        interval = item_timeout_s if item_timeout_s is not None else interval
        timeout = upload_timeout_s if upload_timeout_s is not None else timeout
        self._protocol: ArduPilotMissionProtocol | PX4MissionProtocol
        if flavour == "ardupilot":
            self._protocol = ArduPilotMissionProtocol(
                self, request_interval_s=interval, upload_timeout_s=timeout
            )
        else:
            self._protocol = PX4MissionProtocol(self, retry_s=interval, timeout_s=timeout)

    # -- queries ------------------------------------------------------------------------------
    def opaque_id(self, mission_type: int = MISSION) -> int:
        """CRC-32 of the stored list (0 when empty); changes whenever the content does."""
        items = self.lists[mission_type]
        if not items:
            return 0
        return zlib.crc32(b"".join(i.wire_bytes() for i in items)) or 1

    @property
    def uploading(self) -> bool:
        return self._protocol.uploading

    def changed(self, mission_type: int) -> None:
        """Tell the owner that a stored list changed (called by the protocol)."""
        if self.on_change is not None:
            self.on_change(mission_type)

    # -- protocol -----------------------------------------------------------------------------
    def handle(self, msg: Any, now_s: float) -> list[Any]:
        """Answer one received message (messages not for the mission protocol give [])."""
        kind = msg.get_type()
        handler = self._handlers.get(kind)
        if handler is None:
            return []
        mission_type = int(getattr(msg, "mission_type", 0))
        partner = (msg.get_srcSystem(), msg.get_srcComponent())
        if mission_type not in self.lists and not (
            kind == "MISSION_CLEAR_ALL" and mission_type == ALL
        ):
            return [self.mav.mission_ack_encode(*partner, mavlink.MAV_MISSION_UNSUPPORTED,
                                                mission_type)]  # fmt: skip
        return handler(self, msg, partner, mission_type, now_s)

    def tick(self, now_s: float) -> list[Any]:
        """Re-request a lost item, or give up on a silent ground station."""
        return self._protocol.tick(now_s)

    def _on_count(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        return self._protocol.on_count(msg, partner, mtype, now_s)

    def _on_item(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        return self._protocol.on_item(msg, partner, mtype, now_s)

    def _on_request_list(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        return self._protocol.on_request_list(msg, partner, mtype, now_s)

    def _on_request(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        return self._protocol.on_request(msg, partner, mtype, now_s)

    def _on_clear(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        return self._protocol.on_clear(msg, partner, mtype, now_s)

    def _on_ack(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        return self._protocol.on_ack(msg, partner, mtype, now_s)

    _handlers: ClassVar[dict[str, Callable[..., list[Any]]]] = {
        "MISSION_COUNT": _on_count,
        "MISSION_ITEM_INT": _on_item,
        "MISSION_ITEM": _on_item,
        "MISSION_REQUEST_LIST": _on_request_list,
        "MISSION_REQUEST_INT": _on_request,
        "MISSION_REQUEST": _on_request,
        "MISSION_CLEAR_ALL": _on_clear,
        "MISSION_ACK": _on_ack,
    }
