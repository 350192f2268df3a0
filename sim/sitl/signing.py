"""MAVLink 2 signature checks that a forged packet cannot turn against the key's owner.

pymavlink's `MAVLink.check_signature` records a new stream's timestamp before it compares the
signature, so one unsigned-but-signed-looking packet with a timestamp near 2^48 on the owner's
(link id, system, component) makes every later genuine packet "old" and locks the owner out.
`VerifiedSigningMAVLink` compares the signature first; only a packet signed with the key may move
a stream's timestamp or the clock the replies are signed with. Several parsers (one per ground
station, sim.sitl.link) can share one `StreamTimestamps` table, so that a packet replayed from
another address is as old there as on the link it was captured from.

The timestamp rules are ArduPilot's and pymavlink's: a stream's timestamps must increase; a new
stream is accepted when it is at most a minute behind our own clock (units of 10 us since
2015-01-01).
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import os
import time
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = [
    "NEW_STREAM_WINDOW",
    "SigningTimestampStore",
    "StreamTimestamps",
    "VerifiedSigningMAVLink",
    "make_codec",
    "signing_timestamp_now",
]

log = logging.getLogger(__name__)

#: how far (10 us units: one minute) behind our clock a stream never seen before may start
NEW_STREAM_WINDOW = 6_000_000
_EPOCH_2015_S = 1420070400

StreamTimestamps = dict[tuple[int, int, int], int]


def signing_timestamp_now() -> int:
    """The wall clock as a MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    return int((max(time.time(), _EPOCH_2015_S) - _EPOCH_2015_S) * 100_000)


class VerifiedSigningMAVLink(mavlink2.MAVLink):  # type: ignore[misc]
    """pymavlink's MAVLink 2 codec with the signature compared before any timestamp is kept."""

    def share_streams(self, table: StreamTimestamps) -> None:
        """Use `table` for the per-stream timestamps (shared with other parsers)."""
        self.signing.stream_timestamps = table

    def check_signature(self, msgbuf: bytearray, srcSystem: int, srcComponent: int) -> bool:
        key = self.signing.secret_key
        if key is None or len(msgbuf) < 13:
            return False
        expected = hashlib.sha256(bytes(key) + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            return False  # forged or corrupted: it changes nothing
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        stream = (int(link_id), int(srcSystem), int(srcComponent))
        known = self.signing.stream_timestamps.get(stream)
        if known is not None and timestamp <= known:
            return False  # replayed or reordered
        if known is None and timestamp + NEW_STREAM_WINDOW < self.signing.timestamp:
            return False  # a new stream far in the past: a replay of old traffic
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True


def make_codec(
    src_system: int,
    src_component: int,
    *,
    key: bytes | None,
    sign_outgoing: bool,
    timestamp: int | None = None,
    file: Any = None,
) -> VerifiedSigningMAVLink:
    """A MAVLink 2 codec; with `key`, unsigned and wrongly signed messages are refused."""
    mav = VerifiedSigningMAVLink(file, srcSystem=src_system, srcComponent=src_component)
    mav.robust_parsing = True
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = sign_outgoing
        mav.signing.allow_unsigned_callback = None
        mav.signing.link_id = 0
        mav.signing.timestamp = max(timestamp or 0, signing_timestamp_now())
    return mav


class SigningTimestampStore:
    """The signing clock kept in a file across restarts, as ArduPilot keeps it in its storage:
    a vehicle that restarts never signs with (or accepts new streams from) a time before what
    it had reached, even when the wall clock stepped back."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = Path(path)

    def load(self) -> int | None:
        try:
            text = self.path.read_text(encoding="ascii").strip()
        except (OSError, UnicodeDecodeError):
            return None
        if not text.isdigit() or len(text) > 16:
            log.warning("%s: not a signing timestamp, ignored", self.path)
            return None
        return int(text)

    def save(self, timestamp: int) -> None:
        """Write `timestamp` (kept if the stored one is later) atomically; errors are logged."""
        stored = self.load() or 0
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            tmp = self.path.with_name(f".{self.path.name}.tmp")
            tmp.write_text(f"{max(stored, int(timestamp))}\n", encoding="ascii")
            os.replace(tmp, self.path)
        except OSError as exc:
            log.warning("cannot store the signing timestamp in %s: %s", self.path, exc)
