"""The mission protocol as ArduPilot's vehicle side runs it (one state machine per list).

After libraries/GCS_MAVLink/MissionItemProtocol.cpp (`handle_mission_count`,
`handle_mission_item`, `queued_request_send`, `update`, `handle_mission_request(_int)`,
`handle_mission_request_list`, `handle_mission_clear_all`) and MissionItemProtocol_Waypoints.cpp /
_Fence.cpp / _Rally.cpp (`truncate`, `replace_item`, `append_item`, `get_item`, `complete`):

- uploads are driven with the legacy MISSION_REQUEST whatever the ground station answers with;
  a request is repeated after `request_interval_s` (1 s) without the item, and the upload is
  abandoned with MISSION_ACK OPERATION_CANCELLED after `upload_timeout_s` (8 s) without one;
- mission and rally items are written as they arrive (the list is truncated to the new count at
  MISSION_COUNT, then each item replaces or appends), so an upload cut off after k items leaves
  k new items followed by the old ones up to the new count; a fence is staged and written whole;
- a second ground station's MISSION_COUNT gets DENIED while the first upload goes on (the same
  one may restart); downloads of a list being received get DENIED; an item with the wrong seq
  gets INVALID_SEQUENCE and the upload goes on; an item from another system gets DENIED;
  an item that fails conversion ends the upload with its MAV_MISSION_RESULT;
- a MISSION_ACK from the ground station does not stop an upload (ArduPilot does not read it);
- downloads are stateless: MISSION_REQUEST_INT gets MISSION_ITEM_INT, MISSION_REQUEST the float
  MISSION_ITEM; mission seq 0 is the vehicle's current home.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.mission_storage import FENCE, MISSION, RALLY, ItemRejected, StoredItem, WireItem, u16
from sim.sitl.mission_storage_ardupilot import (
    ardupilot_fence_valid,
    ardupilot_float_item,
    ardupilot_home,
    ardupilot_store,
    ardupilot_to_int,
)

if TYPE_CHECKING:
    from sim.sitl.mission_server import MissionServer

__all__ = ["ArduPilotMissionProtocol"]

log = logging.getLogger(__name__)
R = mavlink
ALL = 255
_NAMES = {MISSION: "Mission", FENCE: "Fence", RALLY: "Rally"}
_RECEIVED = {
    MISSION: "Flight plan received", FENCE: "Fence received", RALLY: "Rally points received",
}


@dataclass(slots=True)
class _Receiving:
    """One list being uploaded (MissionItemProtocol's `receiving` and its counters)."""

    partner: tuple[int, int]
    mission_type: int
    request_i: int
    request_last: int
    last_receive_s: float
    last_request_s: float
    staged: list[StoredItem | None] = field(default_factory=list)  # fence only
    changed: bool = False


class ArduPilotMissionProtocol:
    """ArduPilot's MissionItemProtocol for the mission, fence and rally lists of `host`."""

    def __init__(self, host: MissionServer, *, request_interval_s: float, upload_timeout_s: float):
        self.host = host
        self.request_interval_s = request_interval_s
        self.upload_timeout_s = upload_timeout_s
        self.receiving: dict[int, _Receiving] = {}
        self._warned: set[int] = set()  # lists that already warned about the float MISSION_ITEM

    @property
    def uploading(self) -> bool:
        return bool(self.receiving)

    # -- upload -------------------------------------------------------------------------------
    def on_count(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        count = int(msg.count)
        up = self.receiving.get(mtype)
        if up is not None and up.partner != partner:
            return [self._ack(partner, mtype, R.MAV_MISSION_DENIED)]
        if up is not None:
            self._end(up)  # the same ground station starts again
        if count > self.host.capacity:
            # MissionItemProtocol::handle_mission_count: the refusal, then what fits
            fits = f"Only {self.host.capacity} items are supported"
            return [self._ack(partner, mtype, R.MAV_MISSION_NO_SPACE), self._text(fits, warn=True)]
        changed = False
        if mtype != FENCE:  # truncate: drop what lies beyond the new count, keep the rest
            old = self.host.lists[mtype]
            if len(old) > count:
                self.host.lists[mtype] = old[:count]
                changed = True
        if count == 0:
            if mtype == FENCE and self.host.lists[FENCE]:
                self.host.lists[FENCE] = ()
                changed = True
            if changed:
                self.host.changed(mtype)
            return [self._text(_RECEIVED[mtype]), self._ack(partner, mtype, R.MAV_MISSION_ACCEPTED)]
        up = _Receiving(
            partner=partner, mission_type=mtype, request_i=0, request_last=count - 1,
            last_receive_s=now_s, last_request_s=now_s, changed=changed,
            staged=[None] * count if mtype == FENCE else [],
        )  # fmt: skip
        self.receiving[mtype] = up
        return [self._request(up)]

    def on_item(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        if mtype == MISSION and int(msg.current) in (2, 3):
            return []  # a guided goto / altitude change, for the flight logic, not the list
        received = WireItem.from_message(msg)
        try:
            wire = ardupilot_to_int(received)
        except ItemRejected as exc:  # refused before the protocol sees it: the upload goes on
            return [self._ack(partner, mtype, exc.result)]
        out: list[Any] = []
        if not received.is_int and mtype not in self._warned:
            self._warned.add(mtype)  # send_mission_item_warning: once per list
            out.append(self._text("got MISSION_ITEM; GCS should send MISSION_ITEM_INT", warn=True))
        up = self.receiving.get(mtype)
        if up is None:
            return [*out, self._ack(partner, mtype, R.MAV_MISSION_ERROR)]
        if wire.seq != up.request_i:
            return [*out, self._ack(partner, mtype, R.MAV_MISSION_INVALID_SEQUENCE)]
        if partner != up.partner:
            return [*out, self._ack(partner, mtype, R.MAV_MISSION_DENIED)]
        try:
            item = ardupilot_store(wire, mtype)
            self._write(up, item)
        except ItemRejected as exc:
            log.info("mission item %d rejected: %s (result %d)", wire.seq, exc, exc.result)
            self._end(up)
            return [*out, self._ack(partner, mtype, exc.result)]
        up.last_receive_s = now_s
        up.request_i += 1
        if up.request_i <= up.request_last:
            up.last_request_s = now_s
            return [*out, self._request(up)]
        return [*out, *self._complete(up)]

    def _write(self, up: _Receiving, item: StoredItem) -> None:
        """replace_item / append_item (the fence is staged until complete)."""
        if up.mission_type == FENCE:
            up.staged[item.seq] = item
            return
        if item.command == R.MAV_CMD_DO_JUMP:
            target = u16(item.param1)
            n = len(self.host.lists[MISSION])
            if target == 0 or (target >= n and target > up.request_last):
                raise ItemRejected(R.MAV_MISSION_ERROR, f"DO_JUMP to {target}")
        items = list(self.host.lists[up.mission_type])
        if item.seq < len(items):
            items[item.seq] = item
        elif item.seq == len(items):
            items.append(item)
        else:
            raise ItemRejected(R.MAV_MISSION_ERROR, f"item {item.seq} beyond the list")
        self.host.lists[up.mission_type] = tuple(items)
        up.changed = True

    def _complete(self, up: _Receiving) -> list[Any]:
        mtype = up.mission_type
        result = R.MAV_MISSION_ACCEPTED
        if mtype == FENCE:
            fence = tuple(i for i in up.staged if i is not None)
            if len(fence) != len(up.staged) or not ardupilot_fence_valid(fence):
                result = R.MAV_MISSION_ERROR
            else:
                self.host.lists[FENCE] = fence
                up.changed = True
        out = [self._text(_RECEIVED[mtype])] if result == R.MAV_MISSION_ACCEPTED else []
        self._end(up)
        return [*out, self._ack(up.partner, mtype, result)]

    def _end(self, up: _Receiving) -> None:
        self.receiving.pop(up.mission_type, None)
        if up.changed:
            self.host.changed(up.mission_type)

    def tick(self, now_s: float) -> list[Any]:
        """MissionItemProtocol::update: re-request after 1 s, give up after 8 s of silence."""
        out: list[Any] = []
        for up in list(self.receiving.values()):
            if now_s - up.last_receive_s > self.upload_timeout_s:
                log.warning("%s upload timeout at item %d", _NAMES[up.mission_type], up.request_i)
                self._end(up)
                out.append(self._text(f"{_NAMES[up.mission_type]} upload timeout", warn=True))
                cancelled = R.MAV_MISSION_OPERATION_CANCELLED
                out.append(self._ack(up.partner, up.mission_type, cancelled))
            elif now_s - up.last_request_s > self.request_interval_s:
                up.last_request_s = now_s
                out.append(self._request(up))
        return out

    def on_ack(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del msg, partner, mtype, now_s  # ArduPilot does not act on a ground station's ack
        return []

    # -- download -----------------------------------------------------------------------------
    def on_request_list(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        del msg, now_s
        if mtype in self.receiving:
            return [self._ack(partner, mtype, R.MAV_MISSION_DENIED)]
        return [self.host.mav.mission_count_encode(*partner, self._count(mtype), mtype)]

    def _count(self, mtype: int) -> int:
        n = len(self.host.lists[mtype])
        return max(n, 1) if mtype == MISSION and self.host.home is not None else n

    def on_request(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del now_s
        if mtype in self.receiving:
            return [self._ack(partner, mtype, R.MAV_MISSION_DENIED)]
        seq = int(msg.seq)
        items = self.host.lists[mtype]
        if mtype == MISSION and seq == 0 and self.host.home is not None:
            item = ardupilot_home(0, *self.host.home())
        elif 0 <= seq < len(items):
            item = items[seq]
        elif mtype == MISSION:  # Waypoints::get_item tells the real size, then fails
            count = self.host.mav.mission_count_encode(*partner, len(items), MISSION)
            return [count, self._ack(partner, mtype, R.MAV_MISSION_ERROR)]
        else:
            return [self._ack(partner, mtype, R.MAV_MISSION_INVALID_SEQUENCE)]
        args = (
            *partner, seq, item.frame, item.command, 0, int(item.autocontinue),
            item.param1, item.param2, item.param3, item.param4,
        )  # fmt: skip
        mav = self.host.mav
        if msg.get_type() == "MISSION_REQUEST":
            x, y = ardupilot_float_item(item)
            return [mav.mission_item_encode(*args, x, y, item.z, mtype)]
        return [mav.mission_item_int_encode(*args, item.x, item.y, item.z, mtype)]

    def on_clear(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del msg, now_s
        kinds = (MISSION, FENCE, RALLY) if mtype == ALL else (mtype,)
        if any(k in self.receiving for k in kinds):
            return [self._ack(partner, mtype, R.MAV_MISSION_ERROR)]
        for kind in kinds:
            self.host.lists[kind] = ()
            self.host.changed(kind)
        return [self._ack(partner, mtype, R.MAV_MISSION_ACCEPTED)]

    # -- messages -----------------------------------------------------------------------------
    def _ack(self, partner: tuple[int, int], mtype: int, result: int) -> Any:
        return self.host.mav.mission_ack_encode(*partner, int(result), mtype)

    def _request(self, up: _Receiving) -> Any:
        return self.host.mav.mission_request_encode(*up.partner, up.request_i, up.mission_type)

    def _text(self, text: str, *, warn: bool = False) -> Any:
        severity = R.MAV_SEVERITY_WARNING if warn else R.MAV_SEVERITY_INFO
        return self.host.mav.statustext_encode(severity, text.encode())
