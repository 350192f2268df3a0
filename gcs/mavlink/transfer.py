"""Mission upload, download and clear as state machines with no I/O inside (mission protocol).

Each transfer is driven from outside: `start(now_s)` returns the first messages to send,
`on_message(msg, now_s)` feeds one received message and returns the answers, `on_tick(now_s)`
handles timeouts and returns retransmissions, `cancel(now_s)` aborts. The caller (link.py, or
a test with fake time) sends what is returned. When `done` is True, `error` is None on success
or the typed TransferError that ended it; `items` holds the downloaded items.

Timing follows the protocol and MAVSDK's client: a 1500 ms timeout waiting for MISSION_COUNT /
the first request / MISSION_ACK, a 250 ms timeout per item during download, and 5 retries in a
row without progress before TransferTimeoutError. On top of that every transfer has an overall
deadline that grows with the item count (`deadline_base_s` + `deadline_per_item_s` per item,
10 s + 1.5 s by default, never more than `deadline_max_s`, 600 s), checked in `on_tick`: a vehicle
that re-requests forever, or claims 65535 items and drips them, ends in TransferTimeoutError.

On upload the vehicle drives the item exchange; every MISSION_REQUEST_INT or legacy
MISSION_REQUEST (ArduPilot asks with the legacy one, MissionItemProtocol::queued_request_send) is
answered, in any order, so the vehicle may re-request what it lost. A vehicle with
MAV_PROTOCOL_CAPABILITY_MISSION_INT (`TransferConfig.mission_int`) gets MISSION_ITEM_INT even for a
legacy request, as QGroundControl's PlanManager answers: the float32 MISSION_ITEM would move every
position by up to ~0.4 m. Only a vehicle without it gets the legacy MISSION_ITEM, and is
downloaded with the legacy MISSION_REQUEST. ArduPilot answers an item it did not ask for (a
duplicate) with MISSION_ACK INVALID_SEQUENCE and carries on (MissionItemProtocol::
handle_mission_item): during SENDING that acknowledgement is not fatal. MISSION_ACK DENIED means
another ground station is uploading (VehicleBusyError).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import (
    TransferCancelledError,
    TransferError,
    TransferRejectedError,
    TransferTimeoutError,
    TransferUnconfirmedError,
    VehicleBusyError,
)
from gcs.mission.items import MissionItem

__all__ = [
    "MISSION_RESULT_TEXT",
    "ClearTransfer",
    "DownloadTransfer",
    "TransferConfig",
    "UploadTransfer",
    "firmware_from_heartbeat",
    "rejection_error",
]

log = logging.getLogger(__name__)

ACCEPTED = mavlink.MAV_MISSION_ACCEPTED
CANCELLED = mavlink.MAV_MISSION_OPERATION_CANCELLED
DENIED = int(mavlink.MAV_MISSION_DENIED)
INVALID_SEQUENCE = int(mavlink.MAV_MISSION_INVALID_SEQUENCE)
GENERIC_ERROR = int(mavlink.MAV_MISSION_ERROR)
_STALE_ACKS = frozenset({GENERIC_ERROR, INVALID_SEQUENCE, int(CANCELLED)})
#: stale error acknowledgements tolerated while one item is awaited (a third one is a refusal)
_STALE_ACKS_PER_ITEM = 2
MISSION_TYPE_NAMES = {0: "mission", 1: "fence", 2: "rally"}

#: What each MAV_MISSION_RESULT means to a field operator.
MISSION_RESULT_TEXT: dict[int, str] = {
    1: "generic error",
    2: "a coordinate frame is not supported",
    3: "a command is not supported",
    4: "the mission does not fit in the vehicle's memory",
    5: "a mission item is invalid",
    6: "param1 of an item is invalid",
    7: "param2 of an item is invalid",
    8: "param3 of an item is invalid",
    9: "param4 of an item is invalid",
    10: "the latitude (x) of an item is invalid",
    11: "the longitude (y) of an item is invalid",
    12: "the altitude (z) of an item is invalid",
    13: "an item arrived out of sequence",
    14: "the vehicle is not accepting missions now",
    15: "the operation was cancelled",
}


def result_name(result: int) -> str:
    """MAV_MISSION_RESULT name ("MAV_MISSION_NO_SPACE") or "MAV_MISSION_RESULT_<n>"."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT_{result}"


def rejection_error(result: int, *, uploading: bool = True) -> TransferRejectedError:
    """The typed error for a MISSION_ACK with an error `result` (field-operator wording)."""
    if result == DENIED:
        busy = VehicleBusyError(result, result_name(result))
        busy.args = (
            (
                "another ground station is uploading to the vehicle"
                if uploading
                else "the vehicle is receiving a mission from another ground station"
            )
            + f" ({result_name(result)}): wait until it has finished and try again",
        )
        return busy
    error = TransferRejectedError(result, result_name(result))
    text = MISSION_RESULT_TEXT.get(result, "unknown error")
    error.args = (f"vehicle rejected the mission: {text} ({result_name(result)}, {result})",)
    return error


def firmware_from_heartbeat(msg: Any) -> str:
    """ "ardupilot", "px4" or "generic" from a HEARTBEAT's `autopilot` field."""
    autopilot = int(msg.autopilot)
    if autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return "ardupilot"
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return "px4"
    return "generic"


@dataclass(frozen=True, slots=True, kw_only=True)
class TransferConfig:
    """Addressing and timing of one transfer (times in seconds)."""

    target_system: int = 1
    target_component: int = 1
    mission_type: int = 0
    ack_timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    mission_int: bool = True  # answer legacy MISSION_REQUEST with MISSION_ITEM_INT; download INT
    deadline_base_s: float = 10.0
    deadline_per_item_s: float = 1.5
    deadline_max_s: float = 600.0

    def budget_s(self, items: int) -> float:
        """The overall time allowed for a transfer of `items` items."""
        return min(
            self.deadline_base_s + self.deadline_per_item_s * max(items, 0), self.deadline_max_s
        )

    def __post_init__(self) -> None:
        if not 0 <= self.target_system <= 255 or not 0 <= self.target_component <= 255:
            raise TransferError(
                f"target {self.target_system}/{self.target_component} is outside 0..255"
            )
        if self.mission_type not in MISSION_TYPE_NAMES:
            raise TransferError(f"mission_type {self.mission_type} is not 0, 1 or 2")
        if self.ack_timeout_s <= 0.0 or self.item_timeout_s <= 0.0 or self.retries < 0:
            raise TransferError("transfer timeouts must be > 0 and retries >= 0")
        if min(self.deadline_base_s, self.deadline_max_s) <= 0.0 or self.deadline_per_item_s < 0.0:
            raise TransferError("transfer deadlines must be > 0")


class _Phase(Enum):
    IDLE = "idle"
    WAIT_COUNT = "wait_count"  # download: MISSION_REQUEST_LIST sent
    WAIT_REQUEST = "wait_request"  # upload: MISSION_COUNT sent, nothing requested yet
    SENDING = "sending"  # upload: answering requests
    WAIT_ITEM = "wait_item"  # download: MISSION_REQUEST_INT sent
    WAIT_ACK = "wait_ack"  # clear: MISSION_CLEAR_ALL sent
    DONE = "done"


class _Transfer:
    """Shared bookkeeping: phase, deadline, retries, completion, progress callback."""

    def __init__(self, config: TransferConfig, mav: Any | None) -> None:
        self.config = config
        self.mav = mav if mav is not None else mavlink.MAVLink(None, 255, 190)
        self._phase = _Phase.IDLE
        self._deadline_s = 0.0
        self._started_s = 0.0
        self._overall_s = math.inf
        self._retries_left = config.retries
        self.deadline_passed = False  # the overall deadline ended it (retrying will not help)
        self.error: TransferError | None = None
        self.progress: Callable[[int, int], None] | None = None

    @property
    def done(self) -> bool:
        return self._phase is _Phase.DONE

    @property
    def succeeded(self) -> bool:
        return self.done and self.error is None

    @property
    def deadline_s(self) -> float:
        """When on_tick should next be called (meaningless once done)."""
        return min(self._deadline_s, self._overall_s)

    def _set_budget(self, items: int) -> None:
        self._overall_s = self._started_s + self.config.budget_s(items)

    def _begin(self, now_s: float, items: int) -> None:
        self._started_s = now_s
        self._set_budget(items)

    def _arm(self, now_s: float, timeout_s: float, *, progress: bool) -> None:
        self._deadline_s = now_s + timeout_s
        if progress:
            self._retries_left = self.config.retries

    def _finish(self, error: TransferError | None) -> None:
        self._phase = _Phase.DONE
        self.error = error
        if error is not None:
            log.info("%s transfer failed: %s", self._kind(), error)

    def _kind(self) -> str:
        return MISSION_TYPE_NAMES[self.config.mission_type]

    def _from_target(self, msg: Any) -> bool:
        src = msg.get_srcSystem(), msg.get_srcComponent()
        cfg = self.config
        if cfg.target_system != 0 and src[0] != cfg.target_system:
            return False
        return cfg.target_component == 0 or src[1] == cfg.target_component

    def _type_matches(self, msg: Any) -> bool:
        return int(getattr(msg, "mission_type", 0)) == self.config.mission_type

    def _ack(self, result: int) -> Any:
        cfg = self.config
        return self.mav.mission_ack_encode(
            cfg.target_system, cfg.target_component, result, cfg.mission_type
        )

    def _timeout(self, what: str) -> TransferTimeoutError:
        return TransferTimeoutError(
            f"the vehicle stopped answering ({what}, {self.config.retries} retries)"
        )

    def on_tick(self, now_s: float) -> list[Any]:
        if self.done:
            return []
        if now_s >= self._overall_s:
            self.deadline_passed = True
            budget = self._overall_s - self._started_s
            self._finish(
                TransferTimeoutError(
                    f"the {self._kind()} {self._direction()} did not finish within {budget:.0f} s "
                    f"({self._overall_detail()})"
                )
            )
            return [self._ack(CANCELLED)]
        if now_s < self._deadline_s:
            return []
        if self._retries_left <= 0:
            self._finish(self._timeout(self._waiting_for()))
            return []
        self._retries_left -= 1
        return self._retransmit(now_s)

    def cancel(self, now_s: float) -> list[Any]:
        """Abort: tell the vehicle (MISSION_ACK OPERATION_CANCELLED) and end with an error."""
        del now_s
        if self.done:
            return []
        self._finish(TransferCancelledError(f"{self._kind()} transfer cancelled by the operator"))
        return [self._ack(CANCELLED)]

    def _waiting_for(self) -> str:
        raise NotImplementedError

    def _direction(self) -> str:
        raise NotImplementedError

    def _overall_detail(self) -> str:
        raise NotImplementedError

    def _retransmit(self, now_s: float) -> list[Any]:
        raise NotImplementedError


class UploadTransfer(_Transfer):
    """Upload `items` (the wire items, home included for ArduPilot) as `config.mission_type`."""

    def __init__(
        self, items: Sequence[MissionItem], config: TransferConfig, *, mav: Any | None = None
    ) -> None:
        super().__init__(config, mav)
        self.items = tuple(items)
        self._sent: set[int] = set()
        self._highest_requested = -1
        self._legacy = False  # the vehicle asks with the legacy MISSION_REQUEST
        self._requests = 0

    @property
    def _last_sent(self) -> bool:
        return bool(self.items) and self._highest_requested == len(self.items) - 1

    def start(self, now_s: float) -> list[Any]:
        self._phase = _Phase.WAIT_REQUEST
        self._begin(now_s, len(self.items))
        self._arm(now_s, self.config.ack_timeout_s, progress=True)
        return [self._count()]

    def _direction(self) -> str:
        return "upload"

    def _overall_detail(self) -> str:
        return (
            f"{len(self.items)} items, {len(self._sent)} requested at least once, "
            f"{self._requests} requests in all"
        )

    def _count(self) -> Any:
        cfg = self.config
        return self.mav.mission_count_encode(
            cfg.target_system, cfg.target_component, len(self.items), cfg.mission_type
        )

    def _waiting_for(self) -> str:
        if self._phase is _Phase.WAIT_REQUEST:
            return "no item was requested after MISSION_COUNT"
        return f"no request or acknowledgement after item {self._highest_requested}"

    def _retransmit(self, now_s: float) -> list[Any]:
        self._arm(now_s, self.config.ack_timeout_s, progress=False)
        if self._phase is _Phase.WAIT_REQUEST:
            return [self._count()]
        # The vehicle drives the item exchange; resending the last item nudges a vehicle
        # whose final MISSION_ACK was lost into acknowledging again.
        return [self._item(self._highest_requested, legacy=self._legacy)]

    def _item(self, seq: int, *, legacy: bool) -> Any:
        cfg = self.config
        msg = self.items[seq].to_mavlink(
            self.mav,
            seq=seq,
            target_system=cfg.target_system,
            target_component=cfg.target_component,
            mission_type=cfg.mission_type,
        )
        if not legacy or cfg.mission_int:
            return msg
        return self.mav.mission_item_encode(
            msg.target_system, msg.target_component, msg.seq, msg.frame, msg.command,
            msg.current, msg.autocontinue, msg.param1, msg.param2, msg.param3, msg.param4,
            msg.x * 1e-7, msg.y * 1e-7, msg.z, msg.mission_type,
        )  # fmt: skip

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or self._phase is _Phase.IDLE or not self._from_target(msg):
            return []
        kind = msg.get_type()
        if kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST") and self._type_matches(msg):
            return self._on_request(int(msg.seq), legacy=kind == "MISSION_REQUEST", now_s=now_s)
        if kind == "MISSION_ACK" and self._type_matches(msg):
            return self._on_ack(int(msg.type))
        return []

    def _on_request(self, seq: int, *, legacy: bool, now_s: float) -> list[Any]:
        if not 0 <= seq < len(self.items):
            self._finish(
                TransferError(
                    f"the vehicle asked for item {seq} of a {len(self.items)}-item "
                    f"{self._kind()}: protocol error"
                )
            )
            return [self._ack(mavlink.MAV_MISSION_INVALID_SEQUENCE)]
        self._phase = _Phase.SENDING
        self._legacy = legacy
        self._requests += 1
        progressed = seq > self._highest_requested
        self._highest_requested = max(self._highest_requested, seq)
        self._arm(now_s, self.config.ack_timeout_s, progress=progressed)
        if seq not in self._sent:
            self._sent.add(seq)
            if self.progress is not None:
                self.progress(len(self._sent), len(self.items))
        return [self._item(seq, legacy=legacy)]

    def _on_ack(self, result: int) -> list[Any]:
        if result == INVALID_SEQUENCE and self._phase is _Phase.SENDING:
            # ArduPilot's answer to an item it already has (a duplicate on the radio): the upload
            # goes on with its next request; the retries and the deadline still bound it.
            log.debug("MISSION_ACK INVALID_SEQUENCE during the upload: not fatal, waiting")
            return []
        if result == GENERIC_ERROR and self._last_sent:
            # ArduPilot answers MISSION_ERROR to an item that comes after it completed (our
            # repeat of the last item when its ACCEPTED was lost): stored or not, a download
            # decides (MissionItemProtocol: not receiving any more).
            self._finish(
                TransferUnconfirmedError(
                    f"all {len(self.items)} items were sent but the vehicle's final "
                    "acknowledgement was lost (it then answered MISSION_ERROR)"
                )
            )
            return []
        if result != ACCEPTED:
            self._finish(rejection_error(result))
            return []
        if self.items and self._highest_requested < len(self.items) - 1:
            log.debug("ignoring a stale MISSION_ACK before the last item was requested")
            return []
        self._finish(None)
        return []


class DownloadTransfer(_Transfer):
    """Download the vehicle's `config.mission_type` list; the result is in `items`.

    `known` (seq -> item) resumes an interrupted download of the same list: those items are
    not requested again when the vehicle reports the same count.
    """

    def __init__(
        self,
        config: TransferConfig,
        *,
        mav: Any | None = None,
        known: dict[int, MissionItem] | None = None,
    ) -> None:
        super().__init__(config, mav)
        self.count: int | None = None
        self.received: dict[int, MissionItem] = dict(known or {})
        self._seq = 0
        self._stale_acks = 0

    @property
    def items(self) -> tuple[MissionItem, ...]:
        if not self.succeeded:
            raise TransferError("the download has not completed")
        return tuple(self.received[i] for i in range(self.count or 0))

    def start(self, now_s: float) -> list[Any]:
        self._phase = _Phase.WAIT_COUNT
        self._begin(now_s, 0)
        self._arm(now_s, self.config.ack_timeout_s, progress=True)
        return [self._request_list()]

    def _direction(self) -> str:
        return "download"

    def _overall_detail(self) -> str:
        if self.count is None:
            return "no MISSION_COUNT"
        return f"the vehicle claims {self.count} items, {len(self.received)} arrived"

    def _request_list(self) -> Any:
        cfg = self.config
        return self.mav.mission_request_list_encode(
            cfg.target_system, cfg.target_component, cfg.mission_type
        )

    def _request(self, seq: int) -> Any:
        cfg = self.config
        encode = (
            self.mav.mission_request_int_encode
            if cfg.mission_int
            else self.mav.mission_request_encode
        )
        return encode(cfg.target_system, cfg.target_component, seq, cfg.mission_type)

    def _waiting_for(self) -> str:
        if self._phase is _Phase.WAIT_COUNT:
            return "no MISSION_COUNT after MISSION_REQUEST_LIST"
        return f"item {self._seq} of {self.count} never arrived"

    def _retransmit(self, now_s: float) -> list[Any]:
        if self._phase is _Phase.WAIT_COUNT:
            self._arm(now_s, self.config.ack_timeout_s, progress=False)
            return [self._request_list()]
        self._arm(now_s, self.config.item_timeout_s, progress=False)
        return [self._request(self._seq)]

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        if self.done or self._phase is _Phase.IDLE or not self._from_target(msg):
            return []
        kind = msg.get_type()
        if not self._type_matches(msg):
            return []
        if kind == "MISSION_COUNT" and self._phase is _Phase.WAIT_COUNT:
            return self._on_count(int(msg.count), now_s)
        if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and self._phase is _Phase.WAIT_ITEM:
            if int(msg.seq) != self._seq:
                log.debug("ignoring item %d while waiting for %d", msg.seq, self._seq)
                return []
            self.received[self._seq] = MissionItem.from_mavlink(msg)
            self._stale_acks = 0
            return self._next(now_s)
        if kind == "MISSION_ACK" and int(msg.type) != ACCEPTED:
            result = int(msg.type)
            if self._phase is _Phase.WAIT_COUNT and result in _STALE_ACKS:
                # an answer to an earlier upload (ArduPilot's MISSION_ERROR to a repeated item,
                # its OPERATION_CANCELLED when it gives up): MISSION_REQUEST_LIST only ever gets
                # MISSION_COUNT or DENIED; the retries bound the wait
                log.debug("ignoring MISSION_ACK %d while waiting for MISSION_COUNT", result)
                return []
            if self._phase is _Phase.WAIT_ITEM and result in _STALE_ACKS:
                # a late answer to an item of the upload just done (a duplicated datagram that
                # arrived after the vehicle finished gets MISSION_ERROR): tolerated once per
                # item asked for; a vehicle that answers our requests with it again is refusing
                self._stale_acks += 1
                if self._stale_acks <= _STALE_ACKS_PER_ITEM:
                    log.debug(
                        "ignoring MISSION_ACK %d while waiting for item %d", result, self._seq
                    )
                    return []
            self._finish(rejection_error(result, uploading=False))
        return []

    def _on_count(self, count: int, now_s: float) -> list[Any]:
        if self.count is not None and count != self.count:
            self.received.clear()
        if any(seq >= count for seq in self.received):
            self.received.clear()
        self.count = count
        self._set_budget(count)
        self._phase = _Phase.WAIT_ITEM
        return self._next(now_s)

    def _next(self, now_s: float) -> list[Any]:
        count = self.count or 0
        if self.progress is not None:
            self.progress(len(self.received), count)
        missing = [seq for seq in range(self._seq, count) if seq not in self.received]
        if not missing:
            missing = [seq for seq in range(count) if seq not in self.received]
        if not missing:
            self._finish(None)
            return [self._ack(ACCEPTED)]
        self._seq = missing[0]
        self._arm(now_s, self.config.item_timeout_s, progress=True)
        return [self._request(self._seq)]


class ClearTransfer(_Transfer):
    """MISSION_CLEAR_ALL for `config.mission_type`, retried until MISSION_ACK."""

    def start(self, now_s: float) -> list[Any]:
        self._phase = _Phase.WAIT_ACK
        self._arm(now_s, self.config.ack_timeout_s, progress=True)
        return [self._clear()]

    def _clear(self) -> Any:
        cfg = self.config
        return self.mav.mission_clear_all_encode(
            cfg.target_system, cfg.target_component, cfg.mission_type
        )

    def _waiting_for(self) -> str:
        return "no acknowledgement of MISSION_CLEAR_ALL"

    def _retransmit(self, now_s: float) -> list[Any]:
        self._arm(now_s, self.config.ack_timeout_s, progress=False)
        return [self._clear()]

    def on_message(self, msg: Any, now_s: float) -> list[Any]:
        del now_s
        if self.done or self._phase is _Phase.IDLE or not self._from_target(msg):
            return []
        if msg.get_type() == "MISSION_ACK" and self._type_matches(msg):
            result = int(msg.type)
            self._finish(None if result == ACCEPTED else rejection_error(result))
        return []
