"""The vehicle side of the MAVLink mission protocol, as a state machine with no I/O inside.

`MissionServer.handle(msg, now_s)` takes one received message and returns the messages to send;
`tick(now_s)` re-requests lost items (250 ms, up to `retries` times in a row) and abandons an
upload whose ground station went silent. Three lists are kept (mission, fence, rally). An upload
is staged and only replaces the stored list once every item arrived and passed the checks; any
error answers MISSION_ACK with the MAV_MISSION_RESULT and keeps the previous list. Downloads are
stateless: every MISSION_REQUEST_LIST / MISSION_REQUEST_INT / MISSION_REQUEST is answered, so a
ground station can re-request in any order. Like ArduPilot, seq 0 of the mission list is home
and a download returns the vehicle's current home there.

Each stored list has an `opaque_id` (CRC-32 of its wire content) that changes with the content;
pymavlink 2.4.50's dialect has no opaque_id fields on the wire, so it is only exposed here.
"""

from __future__ import annotations

import logging
import math
import struct
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["ACCEPTED_COMMANDS", "ACCEPTED_FRAMES", "MissionServer", "StoredItem"]

log = logging.getLogger(__name__)

MISSION, FENCE, RALLY, ALL = 0, 1, 2, 255

#: Commands the mission executor flies (per mission type).
ACCEPTED_COMMANDS: dict[int, frozenset[int]] = {
    MISSION: frozenset({16, 19, 20, 21, 22, 178, 181, 183, 216}),
    FENCE: frozenset({5000, 5001, 5002, 5003, 5004}),
    RALLY: frozenset({5100}),
}
#: Frames accepted: global AMSL, relative to home, above terrain (float and legacy INT
#: variants), and MISSION for commands without a position.
ACCEPTED_FRAMES = frozenset({0, 2, 3, 5, 6, 10, 11})
_POSITIONED = frozenset({16, 19, 21, 22, 5000, 5001, 5002, 5003, 5004, 5100})


@dataclass(frozen=True, slots=True, kw_only=True)
class StoredItem:
    """One mission item as the vehicle stores it: x/y are latitude/longitude * 1e7."""

    seq: int
    frame: int
    command: int
    autocontinue: bool
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    @property
    def lat_deg(self) -> float:
        return self.x * 1e-7

    @property
    def lon_deg(self) -> float:
        return self.y * 1e-7

    def wire_bytes(self) -> bytes:
        return struct.pack(
            "<HBH?4fiif", self.seq, self.frame, self.command, self.autocontinue,
            self.param1, self.param2, self.param3, self.param4, self.x, self.y, self.z,
        )  # fmt: skip

    @classmethod
    def from_message(cls, msg: Any) -> StoredItem:
        if msg.get_type() == "MISSION_ITEM":
            x, y = _deg_to_e7(msg.x), _deg_to_e7(msg.y)
        else:
            x, y = int(msg.x), int(msg.y)
        return cls(
            seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command),
            autocontinue=bool(msg.autocontinue), param1=float(msg.param1),
            param2=float(msg.param2), param3=float(msg.param3), param4=float(msg.param4),
            x=x, y=y, z=float(msg.z),
        )  # fmt: skip


def _deg_to_e7(deg: float) -> int:
    return 0 if not math.isfinite(deg) else round(deg * 1e7)


def _check(item: StoredItem, mission_type: int) -> int:
    """MAV_MISSION_RESULT for one received item (0 = acceptable)."""
    if item.frame not in ACCEPTED_FRAMES:
        return int(mavlink.MAV_MISSION_UNSUPPORTED_FRAME)
    if item.command not in ACCEPTED_COMMANDS[mission_type]:
        return int(mavlink.MAV_MISSION_UNSUPPORTED)
    if item.command in _POSITIONED and not (mission_type == MISSION and item.seq == 0):
        if item.command in (16, 19, 5000, 5001, 5002, 5003, 5004, 5100):
            if not -900_000_000 <= item.x <= 900_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM5_X)
            if not -1_800_000_000 <= item.y <= 1_800_000_000:
                return int(mavlink.MAV_MISSION_INVALID_PARAM6_Y)
        if item.command in (16, 19, 22) and not (math.isfinite(item.z) and -1e4 < item.z < 1e5):
            return int(mavlink.MAV_MISSION_INVALID_PARAM7)
    if item.command == 16 and math.isfinite(item.param1) and item.param1 < 0.0:
        return int(mavlink.MAV_MISSION_INVALID_PARAM1)
    if item.command == 19 and not (math.isfinite(item.param1) and item.param1 >= 0.0):
        return int(mavlink.MAV_MISSION_INVALID_PARAM1)
    return 0


@dataclass(slots=True)
class _Upload:
    partner: tuple[int, int]
    mission_type: int
    count: int
    items: list[StoredItem] = field(default_factory=list)
    deadline_s: float = 0.0
    retries_left: int = 0
    legacy: bool = False


@dataclass(slots=True)
class _Done:
    """The last finished upload, to re-acknowledge a ground station that lost the ACK."""

    partner: tuple[int, int]
    mission_type: int
    last_seq: int
    until_s: float


class MissionServer:
    """Mission, fence and rally lists of one vehicle, served over the mission protocol.

    `home` returns the vehicle's current home (lat_deg, lon_deg, alt_m AMSL) for seq 0;
    `on_change(mission_type)` is called when a stored list changed (upload or clear).
    """

    def __init__(
        self,
        *,
        mav: Any,
        capacity: int = 1000,
        item_timeout_s: float = 0.25,
        retries: int = 20,
        home: Callable[[], tuple[float, float, float]] | None = None,
        on_change: Callable[[int], None] | None = None,
    ) -> None:
        self.mav = mav
        self.capacity = capacity
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        self.home = home
        self.on_change = on_change
        self.lists: dict[int, tuple[StoredItem, ...]] = {MISSION: (), FENCE: (), RALLY: ()}
        self._upload: _Upload | None = None
        self._done: _Done | None = None

    # -- queries ------------------------------------------------------------------------------
    def opaque_id(self, mission_type: int = MISSION) -> int:
        """CRC-32 of the stored list (0 when empty); changes whenever the content does."""
        items = self.lists[mission_type]
        if not items:
            return 0
        return zlib.crc32(b"".join(i.wire_bytes() for i in items)) or 1

    @property
    def uploading(self) -> bool:
        return self._upload is not None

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
            return [self._ack(partner, mission_type, mavlink.MAV_MISSION_UNSUPPORTED)]
        return handler(self, msg, partner, mission_type, now_s)

    def tick(self, now_s: float) -> list[Any]:
        """Re-request a lost item, or give up on a silent ground station."""
        up = self._upload
        if up is None or now_s < up.deadline_s:
            return []
        if up.retries_left <= 0:
            log.warning("mission upload abandoned: item %d never arrived", len(up.items))
            self._upload = None
            return [self._ack(up.partner, up.mission_type, mavlink.MAV_MISSION_OPERATION_CANCELLED)]
        up.retries_left -= 1
        up.deadline_s = now_s + self.item_timeout_s
        return [self._request(up)]

    def _on_count(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        count = int(msg.count)
        up = self._upload
        same = up is not None and (up.partner, up.mission_type) == (partner, mtype)
        if same and up is not None and up.count == count and up.items:
            return []  # a duplicated MISSION_COUNT of the transfer in progress
        if count > self.capacity:
            self._upload = None
            return [self._ack(partner, mtype, mavlink.MAV_MISSION_NO_SPACE)]
        if count == 0:
            self._upload = None
            self._store(mtype, ())
            return [self._ack(partner, mtype, mavlink.MAV_MISSION_ACCEPTED)]
        self._upload = _Upload(partner=partner, mission_type=mtype, count=count)
        self._upload.deadline_s = now_s + self.item_timeout_s
        self._upload.retries_left = self.retries
        self._done = None
        return [self._request(self._upload)]

    def _on_item(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        up = self._upload
        seq = int(msg.seq)
        if up is None or up.partner != partner or up.mission_type != mtype:
            done = self._done
            key = (partner, mtype, seq)
            if (
                done
                and (done.partner, done.mission_type, done.last_seq) == key
                and now_s <= done.until_s
            ):
                return [self._ack(partner, mtype, mavlink.MAV_MISSION_ACCEPTED)]
            return []
        expected = len(up.items)
        if seq < expected:
            return []  # a duplicate of an item already stored
        if seq > expected:
            self._upload = None
            return [self._ack(partner, mtype, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        item = StoredItem.from_message(msg)
        result = _check(item, mtype)
        if result:
            log.info("mission item %d rejected: result %d", seq, result)
            self._upload = None
            return [self._ack(partner, mtype, result)]
        up.items.append(item)
        up.legacy = msg.get_type() == "MISSION_ITEM"
        if len(up.items) < up.count:
            up.deadline_s = now_s + self.item_timeout_s
            up.retries_left = self.retries
            return [self._request(up)]
        self._upload = None
        self._store(mtype, tuple(up.items))
        self._done = _Done(partner=partner, mission_type=mtype, last_seq=seq, until_s=now_s + 5.0)
        return [self._ack(partner, mtype, mavlink.MAV_MISSION_ACCEPTED)]

    def _on_request_list(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        del msg, now_s
        return [self.mav.mission_count_encode(*partner, self._count(mtype), mtype)]

    def _count(self, mission_type: int) -> int:
        """Items served: like ArduPilot, the mission list always holds home at seq 0."""
        n = len(self.lists[mission_type])
        return max(n, 1) if mission_type == MISSION and self.home is not None else n

    def _on_request(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        del now_s
        seq = int(msg.seq)
        items = self.lists[mtype]
        if not 0 <= seq < self._count(mtype):
            return [self._ack(partner, mtype, mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        if mtype == MISSION and seq == 0 and self.home is not None:
            lat, lon, alt = self.home()
            item = StoredItem(
                seq=0, frame=0, command=16, autocontinue=True, param1=0.0, param2=0.0,
                param3=0.0, param4=0.0, x=_deg_to_e7(lat), y=_deg_to_e7(lon), z=alt,
            )  # fmt: skip
        else:
            item = items[seq]
        args = (
            *partner, seq, item.frame, item.command, 0, int(item.autocontinue),
            item.param1, item.param2, item.param3, item.param4,
        )  # fmt: skip
        if msg.get_type() == "MISSION_REQUEST":
            return [self.mav.mission_item_encode(*args, item.lat_deg, item.lon_deg, item.z, mtype)]
        return [self.mav.mission_item_int_encode(*args, item.x, item.y, item.z, mtype)]

    def _on_clear(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del msg, now_s
        if self._upload is not None and (mtype == ALL or self._upload.mission_type == mtype):
            self._upload = None
        for kind in (MISSION, FENCE, RALLY) if mtype == ALL else (mtype,):
            self._store(kind, ())
        return [self._ack(partner, mtype, mavlink.MAV_MISSION_ACCEPTED)]

    def _on_ack(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del now_s
        up = self._upload
        ours = up is not None and (up.partner, up.mission_type) == (partner, mtype)
        if ours and int(msg.type) != mavlink.MAV_MISSION_ACCEPTED:
            log.info("mission upload cancelled by the ground station (%d)", msg.type)
            self._upload = None
        return []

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

    # -- helpers ------------------------------------------------------------------------------
    def _store(self, mission_type: int, items: tuple[StoredItem, ...]) -> None:
        self.lists[mission_type] = items
        if self.on_change is not None:
            self.on_change(mission_type)

    def _ack(self, partner: tuple[int, int], mission_type: int, result: int) -> Any:
        return self.mav.mission_ack_encode(*partner, int(result), mission_type)

    def _request(self, up: _Upload) -> Any:
        seq = len(up.items)
        if up.legacy:
            return self.mav.mission_request_encode(*up.partner, seq, up.mission_type)
        return self.mav.mission_request_int_encode(*up.partner, seq, up.mission_type)
