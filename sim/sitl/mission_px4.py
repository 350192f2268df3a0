"""The mission protocol as PX4's vehicle side runs it (one transfer at a time, all lists).

After src/modules/mavlink/mavlink_mission.cpp (`handle_mission_count`, `handle_mission_item_both`,
`handle_mission_request_both`, `handle_mission_request_list`, `handle_mission_ack`,
`handle_mission_clear_all`, `send`) and mavlink_mission.h (250 ms retry, 5 s protocol timeout):

- requests are MISSION_REQUEST_INT once the ground station spoke INT (`_int_mode`, set by the
  type of the last request/item received, false at start), the float MISSION_REQUEST otherwise;
  a request is repeated every 250 ms until 5 s pass without any message from the partner, then
  the transfer is dropped silently (a STATUSTEXT, no MISSION_ACK);
- items are written to the inactive storage and the list is switched only when the last item
  arrived: a cut-off or refused upload leaves the previous list untouched;
- an item with the wrong seq is ignored; MISSION_COUNT while receiving repeats the first request
  if nothing arrived yet, else answers ERROR (to the partner of the transfer in progress);
  a repeated last item after the final ACK is re-acknowledged; MISSION_ACK CANCELLED from the
  partner ends the transfer;
- downloads are a transfer too (MISSION_REQUEST_LIST first, then requests in order; a request
  outside a download is ignored); there is no home at seq 0; frames come back 5/6 in INT mode.

Acks that PX4 addresses to a stale partner (NO_SPACE, CLEAR_ALL) go to the sender here.
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.mission_storage import FENCE, MISSION, RALLY, ItemRejected, StoredItem, WireItem
from sim.sitl.mission_storage_px4 import px4_echo, px4_store

if TYPE_CHECKING:
    from sim.sitl.mission_server import MissionServer

__all__ = ["PX4MissionProtocol"]

log = logging.getLogger(__name__)
R = mavlink
ALL = 255
IDLE, GETLIST, SENDLIST = "idle", "getlist", "sendlist"
_WRONG_LIST = {MISSION: frozenset({5000, 5001, 5002, 5003, 5004, 5100})}


class PX4MissionProtocol:
    """PX4's MavlinkMissionManager for the mission, fence and rally lists of `host`."""

    def __init__(self, host: MissionServer, *, retry_s: float, timeout_s: float) -> None:
        self.host = host
        self.retry_s = retry_s
        self.timeout_s = timeout_s
        self.state = IDLE
        self.mission_type = MISSION
        self.int_mode = False
        self.partner = (0, 0)
        self.transfer_seq = 0
        self.transfer_count = 0
        self.in_progress = False
        self.last_sent_s: float | None = None
        self.last_recv_s: float | None = None
        self._staged: list[StoredItem] = []

    @property
    def uploading(self) -> bool:
        return self.state == GETLIST

    def _for_us(self, msg: Any) -> bool:
        """CHECK_SYSID_COMPID_MISSION: our system, and our component, 190 or all."""
        mav = self.host.mav
        comp = int(getattr(msg, "target_component", 0))
        return int(getattr(msg, "target_system", 0)) == mav.srcSystem and comp in (
            mav.srcComponent, R.MAV_COMP_ID_MISSIONPLANNER, 0,
        )  # fmt: skip

    def _idle(self) -> None:
        self.state = IDLE

    # -- upload -------------------------------------------------------------------------------
    def on_count(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        if not self._for_us(msg):
            return []
        if self.state == GETLIST:
            self.last_recv_s = now_s
            if self.transfer_seq == 0:  # our first request was lost: ask again
                return [self._request(now_s)]
            return [self._text("WPM: REJ. CMD: Busy"), self._ack(self.partner, R.MAV_MISSION_ERROR)]
        if self.state != IDLE:
            return [self._text("WPM: IGN MISSION_COUNT: Busy"),
                    self._ack(self.partner, R.MAV_MISSION_ERROR)]  # fmt: skip
        self.last_recv_s = now_s
        if self.in_progress:
            return [self._ack(self.partner, R.MAV_MISSION_ERROR)]
        self.mission_type = mtype
        count = int(msg.count)
        if count > self.host.capacity:
            return [self._ack(partner, R.MAV_MISSION_NO_SPACE)]
        if count == 0:
            self._replace(mtype, ())
            return [self._ack(partner, R.MAV_MISSION_ACCEPTED)]
        self.in_progress = True
        self.state = GETLIST
        self.transfer_seq = 0
        self.partner = partner
        self.transfer_count = count
        self._staged = []
        return [self._request(now_s)]

    def on_item(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        del partner
        wire = WireItem.from_message(msg)
        self.int_mode = wire.is_int
        if not self._for_us(msg):
            return []
        if mtype != self.mission_type:
            return [self._ack(self.partner, R.MAV_MISSION_ERROR)]
        if self.state == IDLE:
            if self.transfer_seq == wire.seq + 1:  # the final ACK was lost: say it again
                return [self._ack(self.partner, R.MAV_MISSION_ACCEPTED)]
            return [self._text("IGN MISSION_ITEM: No transfer"),
                    self._ack(self.partner, R.MAV_MISSION_ERROR)]  # fmt: skip
        if self.state != GETLIST:
            busy = self._text("IGN MISSION_ITEM: Busy")
            return [busy, self._ack(self.partner, R.MAV_MISSION_ERROR)]
        self.last_recv_s = now_s
        if wire.seq != self.transfer_seq:
            return []  # not the one we asked for: ignored
        try:
            item = px4_store(wire, mtype, int_mode=self.int_mode)
            self._check(item, mtype)
        except ItemRejected as exc:
            log.info("mission item %d rejected: %s (result %d)", wire.seq, exc, exc.result)
            self._idle()
            self.in_progress = False
            invalid = self._text("IGN MISSION_ITEM: Invalid item")
            return [invalid, self._ack(self.partner, exc.result)]
        self._staged.append(item)
        self.transfer_seq = wire.seq + 1
        if self.transfer_seq < self.transfer_count:
            return [self._request(now_s)]
        self._replace(mtype, tuple(self._staged))
        self._idle()
        self.in_progress = False
        return [self._ack(self.partner, R.MAV_MISSION_ACCEPTED)]

    def _check(self, item: StoredItem, mtype: int) -> None:
        if item.command in _WRONG_LIST.get(mtype, frozenset()):
            raise ItemRejected(R.MAV_MISSION_ERROR, f"command {item.command} in the mission")
        if mtype == FENCE and item.command in (5001, 5002) and item.param1 < 3:
            self._replace(FENCE, ())  # PX4 drops the stored fence on this feasibility check
            raise ItemRejected(R.MAV_MISSION_ERROR, "fence polygon with fewer than 3 vertices")

    def on_ack(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        if not self._for_us(msg) or partner != self.partner:
            return []
        kind = int(msg.type)
        if self.state == SENDLIST and mtype == self.mission_type:
            self.last_recv_s = now_s
            self._idle()
        elif self.state == GETLIST:
            if kind == R.MAV_MISSION_UNSUPPORTED:  # the client cannot do this flavour: switch
                self.int_mode = not self.int_mode
                return [self._request(now_s)]
            if kind == R.MAV_MISSION_OPERATION_CANCELLED:
                self._idle()
                self.in_progress = False
        return []

    def tick(self, now_s: float) -> list[Any]:
        """MavlinkMissionManager::send: re-request after 250 ms, drop after 5 s of silence."""
        sent, recv = self.last_sent_s, self.last_recv_s
        if self.state != IDLE and recv is not None and now_s - recv > self.timeout_s:
            log.warning("mission transfer (%s) timed out", self.state)
            self._idle()
            self.in_progress = False
            return [self._text("Operation timeout")]
        if self.state == GETLIST and sent is not None and now_s - sent > self.retry_s:
            return [self._request(now_s)]
        if self.state == IDLE:
            self.last_sent_s = self.last_recv_s = None
        return []

    # -- download -----------------------------------------------------------------------------
    def on_request_list(
        self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float
    ) -> list[Any]:
        if not self._for_us(msg):
            return []
        if self.transfer_seq == len(self.host.lists[self.mission_type]):
            self._idle()  # all items went out but the ACK never came: a new download may start
        if not (self.state == IDLE or (self.state == SENDLIST and mtype == self.mission_type)):
            return [self._text("Mission download request ignored, already active", info=True)]
        self.last_recv_s = now_s
        self.state = SENDLIST
        self.mission_type = mtype
        self.transfer_seq = 0
        self.transfer_count = len(self.host.lists[mtype])
        self.partner = partner
        self.last_sent_s = now_s
        return [self.host.mav.mission_count_encode(*partner, self.transfer_count, mtype)]

    def on_request(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        self.int_mode = msg.get_type() == "MISSION_REQUEST_INT"
        if not self._for_us(msg):
            return []
        if partner != self.partner:
            return [self._text("WPM: REJ. CMD: partner id mismatch")]
        if self.state == IDLE:
            return []  # silently ignored
        if self.state != SENDLIST:
            return [self._text("WPM: REJ. CMD: Busy")]
        if mtype != self.mission_type:
            return []
        self.last_recv_s = now_s
        seq = int(msg.seq)
        if seq == self.transfer_seq and self.transfer_seq < self.transfer_count:
            self.transfer_seq += 1
        elif seq != self.transfer_seq - 1:
            self._idle()
            return [self._ack(self.partner, R.MAV_MISSION_ERROR),
                    self._text("WPM: REJ. CMD: Req. WP was unexpected")]  # fmt: skip
        items = self.host.lists[mtype]
        if seq >= len(items):
            self._idle()
            return [self._ack(self.partner, R.MAV_MISSION_ERROR)]
        self.last_sent_s = now_s
        item = px4_echo(items[seq], int_mode=self.int_mode)
        args = (
            *partner, seq, item.frame, item.command, 0, int(item.autocontinue),
            item.param1, item.param2, item.param3, item.param4,
        )  # fmt: skip
        if self.int_mode:
            return [self.host.mav.mission_item_int_encode(*args, item.x, item.y, item.z, mtype)]
        x, y = (item.x, item.y) if item.frame == 2 else (item.x * 1e-7, item.y * 1e-7)
        return [self.host.mav.mission_item_encode(*args, x, y, item.z, mtype)]

    def on_clear(self, msg: Any, partner: tuple[int, int], mtype: int, now_s: float) -> list[Any]:
        if not self._for_us(msg):
            return []
        if self.state != IDLE:
            return [self._text("WPM: IGN CLEAR CMD: Busy")]
        self.last_recv_s = now_s
        self.mission_type = mtype if mtype != ALL else MISSION
        for kind in (MISSION, FENCE, RALLY) if mtype == ALL else (mtype,):
            self._replace(kind, ())
        return [self.host.mav.mission_ack_encode(*partner, R.MAV_MISSION_ACCEPTED, mtype)]

    # -- helpers ------------------------------------------------------------------------------
    def _replace(self, mtype: int, items: tuple[StoredItem, ...]) -> None:
        self.host.lists[mtype] = items
        self.host.changed(mtype)

    def _ack(self, partner: tuple[int, int], result: int) -> Any:
        return self.host.mav.mission_ack_encode(*partner, int(result), self.mission_type)

    def _request(self, now_s: float) -> Any:
        self.last_sent_s = now_s
        mav, seq = self.host.mav, self.transfer_seq
        if self.int_mode:
            return mav.mission_request_int_encode(*self.partner, seq, self.mission_type)
        return mav.mission_request_encode(*self.partner, seq, self.mission_type)

    def _text(self, text: str, *, info: bool = False) -> Any:
        severity = R.MAV_SEVERITY_INFO if info else R.MAV_SEVERITY_CRITICAL
        return self.host.mav.statustext_encode(severity, text.encode())
