"""The MAVLink link: the only place in gcs/ that opens pymavlink connections and sockets.

`Link(url)` opens a pymavlink connection string (`udpin:H:P`, `udpout:H:P`, `tcp:H:P`,
`tcpin:H:P`, `/dev/ttyUSB0,57600`; checked first by gcs.connection.parse_connection),
optionally with MAVLink 2 signing (a 32-byte key as 64 hex digits), `wait_vehicle()` waits
for an autopilot HEARTBEAT (sending our own GCS heartbeat, so a `udpin` vehicle learns where
we are) and `run(transfer)` drives a gcs.transfer state machine
until it ends. `upload(url, mission)` uploads and then verifies by downloading back;
`download(url)` returns the vehicle's Mission.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.connection import Connection, parse_connection
from gcs.errors import LinkError, TransferError, TransferTimeoutError, VerifyError
from gcs.mission import Mission, MissionItem, mission_from_wire
from gcs.transfer import (
    ClearTransfer,
    DownloadTransfer,
    TransferConfig,
    UploadTransfer,
    firmware_from_heartbeat,
)

__all__ = [
    "Link",
    "Progress",
    "Timing",
    "UploadResult",
    "VehicleInfo",
    "clear_mission",
    "download",
    "download_mission",
    "parse_signing_key",
    "upload",
    "upload_mission",
]

log = logging.getLogger(__name__)

#: progress(stage, done, total): stage is "upload", "verify" or "download".
Progress = Callable[[str, int, int], None]

GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # MAV_COMP_ID_MISSIONPLANNER
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8


def parse_signing_key(key_hex: str) -> bytes:
    """A MAVLink 2 signing key from 64 hex digits (32 bytes)."""
    text = key_hex.strip().lower().removeprefix("0x")
    try:
        key = bytes.fromhex(text)
    except ValueError:
        raise LinkError("the signing key must be 64 hexadecimal digits (32 bytes)") from None
    if len(key) != 32:
        raise LinkError(f"the signing key must be 32 bytes (64 hex digits), got {len(key)} bytes")
    return key


@dataclass(frozen=True, slots=True, kw_only=True)
class Timing:
    """Transfer timeouts (s) and retries in a row; the defaults are the protocol's."""

    ack_timeout_s: float = 1.5
    item_timeout_s: float = 0.25
    retries: int = 5
    attempts: int = 3  # whole transfers tried when one times out (downloads resume)

    def __post_init__(self) -> None:
        if self.ack_timeout_s <= 0 or self.item_timeout_s <= 0 or self.retries < 0:
            raise LinkError("transfer timeouts must be > 0 and retries >= 0")
        if self.attempts < 1:
            raise LinkError("at least one transfer attempt is needed")


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleInfo:
    """The autopilot found on the link."""

    system_id: int
    component_id: int
    firmware: str  # "ardupilot" | "px4" | "generic"
    vehicle_type: int  # MAV_TYPE


@dataclass(frozen=True, slots=True, kw_only=True)
class UploadResult:
    """What `upload` did: items sent on the wire, the verified download, the time it took."""

    vehicle: VehicleInfo
    wire_items: int
    downloaded: Mission
    upload_s: float
    verify_s: float
    attempts: int


class Link:
    """One open MAVLink connection to a vehicle (close it, or use it as a context manager)."""

    def __init__(
        self,
        url: str,
        *,
        signing_key: bytes | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
    ) -> None:
        self.url = url
        endpoint = parse_connection(url)  # LinkError naming the string when it is malformed
        try:
            self.conn: Any = _open(endpoint, source_system, source_component)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open MAVLink connection {url!r}: {exc}") from exc
        except ImportError as exc:  # serial ports need pyserial
            raise LinkError(f"cannot open {url!r}: {exc.name} is not installed") from exc
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.vehicle: VehicleInfo | None = None
        self._last_heartbeat_s = 0.0

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.conn.close()
        except OSError:
            log.debug("closing %s failed", self.url, exc_info=True)

    @property
    def mav(self) -> Any:
        """The pymavlink MAVLink encoder of this connection (for building messages)."""
        return self.conn.mav

    def send(self, msg: Any) -> None:
        try:
            self.conn.mav.send(msg)
        except OSError as exc:
            raise LinkError(f"cannot send on {self.url}: {exc}") from exc

    def recv(self, timeout_s: float) -> Any | None:
        """The next valid message, or None after `timeout_s` (BAD_DATA is dropped)."""
        end = time.monotonic() + max(timeout_s, 0.0)
        while True:
            try:
                msg = self.conn.recv_match(blocking=True, timeout=max(end - time.monotonic(), 0.0))
            except OSError as exc:
                # a udpout socket reports ICMP "connection refused" here; nothing is listening
                if time.monotonic() >= end:
                    log.debug("recv on %s: %s", self.url, exc)
                    return None
                time.sleep(min(0.01, max(end - time.monotonic(), 0.0)))
                continue
            if msg is None:
                return None
            if msg.get_type() != "BAD_DATA":
                return msg
            if time.monotonic() >= end:
                return None

    def heartbeat(self, now_s: float | None = None) -> None:
        """Send our GCS heartbeat (at most once a second)."""
        now = time.monotonic() if now_s is None else now_s
        if now - self._last_heartbeat_s < 1.0:
            return
        self._last_heartbeat_s = now
        self.send(self.mav.heartbeat_encode(_MAV_TYPE_GCS, _MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def wait_vehicle(self, timeout_s: float = 10.0) -> VehicleInfo:
        """Wait for an autopilot's HEARTBEAT; LinkError when none arrives in `timeout_s`."""
        end = time.monotonic() + timeout_s
        while (left := end - time.monotonic()) > 0.0:
            self.heartbeat()
            msg = self.recv(min(left, 0.5))
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.type == _MAV_TYPE_GCS or msg.autopilot == _MAV_AUTOPILOT_INVALID:
                continue
            self.vehicle = VehicleInfo(
                system_id=msg.get_srcSystem(),
                component_id=msg.get_srcComponent(),
                firmware=firmware_from_heartbeat(msg),
                vehicle_type=int(msg.type),
            )
            log.info("vehicle %s on %s", self.vehicle, self.url)
            return self.vehicle
        raise LinkError(
            f"no vehicle heartbeat on {self.url} within {timeout_s:g} s: "
            "check the connection string, the cable/radio and that the vehicle is powered"
        )

    def run(
        self,
        transfer: UploadTransfer | DownloadTransfer | Any,
        *,
        cancel: threading.Event | None = None,
    ) -> None:
        """Drive `transfer` to its end; raises its error (TransferError) if it failed."""
        for msg in transfer.start(time.monotonic()):
            self.send(msg)
        while not transfer.done:
            now = time.monotonic()
            if cancel is not None and cancel.is_set():
                for msg in transfer.cancel(now):
                    self.send(msg)
                break
            self.heartbeat(now)
            msg = self.recv(max(min(transfer.deadline_s - now, 0.05), 0.001))
            now = time.monotonic()
            out = transfer.on_message(msg, now) if msg is not None else []
            out += transfer.on_tick(now)
            for reply in out:
                self.send(reply)
        if transfer.error is not None:
            raise transfer.error

    def config(self, mission_type: int = 0, *, timing: Timing | None = None) -> TransferConfig:
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        timing = timing or Timing()
        return TransferConfig(
            target_system=self.vehicle.system_id,
            target_component=self.vehicle.component_id,
            mission_type=mission_type,
            ack_timeout_s=timing.ack_timeout_s,
            item_timeout_s=timing.item_timeout_s,
            retries=timing.retries,
        )


def _open(endpoint: Connection, source_system: int, source_component: int) -> Any:
    kwargs: dict[str, Any] = {
        "source_system": source_system,
        "source_component": source_component,
        "dialect": "ardupilotmega",
        "autoreconnect": True,
        "input": endpoint.listens,
    }
    if endpoint.baud is not None:
        kwargs["baud"] = endpoint.baud
    conn = mavutil.mavlink_connection(endpoint.pymavlink, **kwargs)
    # mavutil picks the MAVLink 1 dialect unless an environment variable is set; speak 2.
    conn.mav = mavlink2.MAVLink(conn, srcSystem=source_system, srcComponent=source_component)
    conn.mav.robust_parsing = True
    conn.WIRE_PROTOCOL_VERSION = "2.0"
    conn.first_byte = False
    return conn


def _download_list(
    link: Link,
    mission_type: int,
    *,
    timing: Timing,
    progress: Callable[[int, int], None] | None,
    cancel: threading.Event | None,
) -> tuple[MissionItem, ...]:
    known: dict[int, MissionItem] = {}
    attempts = timing.attempts
    for attempt in range(1, attempts + 1):
        transfer = DownloadTransfer(
            link.config(mission_type, timing=timing), mav=link.mav, known=known
        )
        transfer.progress = progress
        try:
            link.run(transfer, cancel=cancel)
            return transfer.items
        except TransferTimeoutError:
            if attempt == attempts:
                raise
            known = dict(transfer.received)
            log.info("download attempt %d timed out; resuming with %d items", attempt, len(known))
    raise AssertionError("unreachable")


def download_mission(
    link: Link,
    *,
    timing: Timing | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
    fence_and_rally: bool = True,
) -> Mission:
    """Download mission (and fence, rally) lists over an open link."""
    vehicle = link.vehicle or link.wait_vehicle()
    timing = timing or Timing()

    def report(done: int, total: int) -> None:
        if progress is not None:
            progress("download", done, total)

    lists = [_download_list(link, 0, timing=timing, progress=report, cancel=cancel)]
    for mission_type in (1, 2) if fence_and_rally else ():
        try:
            lists.append(
                _download_list(link, mission_type, timing=timing, progress=None, cancel=cancel)
            )
        except TransferError as exc:  # many vehicles have no fence or rally support
            log.info("no %s list: %s", ("fence", "rally")[mission_type - 1], exc)
            lists.append(())
    while len(lists) < 3:
        lists.append(())
    if not lists[0]:
        if vehicle.firmware == "ardupilot":
            raise TransferError("the vehicle sent an empty mission list without its home item")
        return Mission(
            items=(), home_lat_deg=0.0, home_lon_deg=0.0, home_alt_m=0.0,
            firmware=vehicle.firmware, vehicle_type=vehicle.vehicle_type,
            fence=lists[1], rally=lists[2],
        )  # fmt: skip
    return mission_from_wire(
        lists[0],
        firmware=vehicle.firmware,
        fence=lists[1],
        rally=lists[2],
        vehicle_type=vehicle.vehicle_type,
    )


def clear_mission(link: Link, mission_type: int = 0, *, timing: Timing | None = None) -> None:
    """MISSION_CLEAR_ALL for one list (0 mission, 1 fence, 2 rally), retried until acknowledged."""
    link.vehicle or link.wait_vehicle()
    link.run(ClearTransfer(link.config(mission_type, timing=timing), mav=link.mav))


def _wire(mission: Mission, firmware: str) -> tuple[MissionItem, ...]:
    home = (mission.home_item(),) if firmware == "ardupilot" else ()
    return (*home, *mission.items)


def upload_mission(
    link: Link,
    mission: Mission,
    *,
    timing: Timing | None = None,
    verify: bool = True,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> UploadResult:
    """Upload `mission` (fence and rally when present) and verify it by downloading back.

    The wire layout follows the vehicle's firmware, not the file's: ArduPilot gets the home at
    seq 0. Raises TransferRejectedError / TransferTimeoutError / VerifyError.
    """
    vehicle = link.vehicle or link.wait_vehicle()
    timing = timing or Timing()
    lists = [(0, _wire(mission, vehicle.firmware))]
    lists += [(t, items) for t, items in ((1, mission.fence), (2, mission.rally)) if items]
    started = time.monotonic()
    attempt = 1
    for mission_type, items in lists:
        for attempt in range(1, timing.attempts + 1):
            transfer = UploadTransfer(items, link.config(mission_type, timing=timing), mav=link.mav)
            if progress is not None and mission_type == 0:
                transfer.progress = lambda done, total: progress("upload", done, total)
            try:
                link.run(transfer, cancel=cancel)
                break
            except TransferTimeoutError:
                if attempt == timing.attempts:
                    raise
                log.info("upload attempt %d timed out; starting again", attempt)
    uploaded = time.monotonic()
    if not verify:
        return UploadResult(
            vehicle=vehicle, wire_items=len(lists[0][1]), downloaded=mission,
            upload_s=uploaded - started, verify_s=0.0, attempts=attempt,
        )  # fmt: skip
    back = download_mission(
        link,
        timing=timing,
        progress=(lambda _s, d, t: progress("verify", d, t)) if progress else None,
        cancel=cancel,
        fence_and_rally=bool(mission.fence or mission.rally),
    )
    _verify(mission, back)
    return UploadResult(
        vehicle=vehicle, wire_items=len(lists[0][1]), downloaded=back,
        upload_s=uploaded - started, verify_s=time.monotonic() - uploaded, attempts=attempt,
    )  # fmt: skip


def _verify(sent: Mission, back: Mission) -> None:
    for name in ("items", "fence", "rally"):
        a, b = getattr(sent, name), getattr(back, name)
        if len(a) != len(b):
            raise VerifyError(
                f"the vehicle holds {len(b)} {name} after the upload, {len(a)} were sent"
            )
        for seq, (x, y) in enumerate(zip(a, b, strict=True)):
            if not x.matches(y):
                raise VerifyError(
                    f"{name} item {seq} differs on the vehicle: sent command {x.command} at "
                    f"{x.lat_deg:.7f},{x.lon_deg:.7f},{x.alt_m:.2f}; vehicle has command "
                    f"{y.command} at {y.lat_deg:.7f},{y.lon_deg:.7f},{y.alt_m:.2f}"
                )


def upload(
    url: str,
    mission: Mission,
    *,
    signing_key: bytes | None = None,
    timeout_s: float = 10.0,
    timing: Timing | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> UploadResult:
    """Open `url`, wait for the vehicle (`timeout_s`), upload `mission` and verify it."""
    with Link(url, signing_key=signing_key) as link:
        link.wait_vehicle(timeout_s)
        return upload_mission(link, mission, timing=timing, progress=progress, cancel=cancel)


def download(
    url: str,
    *,
    signing_key: bytes | None = None,
    timeout_s: float = 10.0,
    timing: Timing | None = None,
    progress: Progress | None = None,
    cancel: threading.Event | None = None,
) -> Mission:
    """Open `url`, wait for the vehicle (`timeout_s`) and download its mission."""
    with Link(url, signing_key=signing_key) as link:
        link.wait_vehicle(timeout_s)
        return download_mission(link, timing=timing, progress=progress, cancel=cancel)
