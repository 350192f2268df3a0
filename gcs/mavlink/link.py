"""The MAVLink link: the only place in gcs/ that opens pymavlink connections and sockets.

`Link(url)` opens a pymavlink connection string (`udpin:H:P`, `udpout:H:P`, `tcp:H:P`,
`tcpin:H:P`, `/dev/ttyUSB0,57600`; checked first by gcs.mavlink.connection.parse_connection),
optionally with MAVLink 2 signing (a 32-byte key as 64 hex digits), `wait_vehicle()` waits
for an autopilot HEARTBEAT (sending our own GCS heartbeat, so a `udpin` vehicle learns where
we are) and `run(transfer)` drives a gcs.mavlink.transfer state machine
until it ends. `upload(url, mission)` uploads and then verifies by downloading back;
`download(url)` returns the vehicle's Mission.

At connect `wait_vehicle` asks for AUTOPILOT_VERSION (MAV_CMD_REQUEST_MESSAGE 148, then also the
older MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES 520; about 1 s each, two rounds) and keeps the
capabilities and firmware version in VehicleInfo. The mission transfers answer with
MISSION_ITEM_INT when the vehicle has MAV_PROTOCOL_CAPABILITY_MISSION_INT. A vehicle that never
answers is assumed to have MISSION_INT when its heartbeat came over MAVLink 2 from ArduPilot or
PX4 (both have had it for years; QGroundControl assumes nothing then and falls back to the
float32 MISSION_ITEM, which moves positions by up to ~0.4 m); otherwise it gets legacy items.

Errors say what was seen: no heartbeat at all (check the cable/radio), a heartbeat in
MAV_STATE_BOOT ("vehicle found but still booting"), signed traffic while we have no key ("give
--signing-key") or traffic signed with another key. A failed upload downloads what the vehicle
now holds (bounded) and says it: a partial mission (ArduPilot writes items as they arrive,
MissionItemProtocol::handle_mission_item), its old mission, or none. Verification compares what
the firmware stores (gcs.mavlink.verify).
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from gcs.errors import (
    LinkError,
    TransferCancelledError,
    TransferError,
    TransferRejectedError,
    TransferTimeoutError,
    TransferUnconfirmedError,
    VehicleBusyError,
    VerifyError,
)
from gcs.mavlink.connection import Connection, parse_connection
from gcs.mavlink.no_space import capacity_from_text, no_space_message
from gcs.mavlink.params import ParamConfig, check_mission_params, encoding_for
from gcs.mavlink.transfer import (
    ClearTransfer,
    DownloadTransfer,
    TransferConfig,
    UploadTransfer,
    firmware_from_heartbeat,
)
from gcs.mavlink.verify import count_matching, storage_notes, verify_mission
from gcs.mission.items import Mission, MissionItem, mission_from_wire
from sim.sitl.signing import VerifiedSigningMAVLink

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
_MAV_STATE_BOOT = 1
_CAP_MISSION_INT = int(mavlink2.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
_IFLAG_SIGNED = int(mavlink2.MAVLINK_IFLAG_SIGNED)
_SIGNING_HINT = "the vehicle requires MAVLink 2 signing: give --signing-key"
_WRONG_KEY_HINT = (
    "the vehicle's messages are signed with another key than ours: check --signing-key"
)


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
    deadline_base_s: float = 10.0  # overall deadline of one transfer: base + per item, capped
    deadline_per_item_s: float = 1.5  # ArduPilot re-requests a lost item after 1 s
    deadline_max_s: float = 600.0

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
    capabilities: int = 0  # MAV_PROTOCOL_CAPABILITY bits from AUTOPILOT_VERSION
    flight_sw_version: int = 0  # AUTOPILOT_VERSION.flight_sw_version (0: unknown)
    version_known: bool = False  # AUTOPILOT_VERSION arrived
    mavlink2: bool = True  # the heartbeat came as a MAVLink 2 frame

    @property
    def mission_int(self) -> bool:
        """Whether to send MISSION_ITEM_INT: advertised, or assumed (see the module notes)."""
        if self.version_known:
            return bool(self.capabilities & _CAP_MISSION_INT)
        return self.mavlink2 and self.firmware in ("ardupilot", "px4")

    @property
    def version_text(self) -> str:
        """ "4.5.7" from flight_sw_version (major, minor, patch bytes), "" when unknown."""
        v = self.flight_sw_version
        if not v:
            return ""
        return f"{(v >> 24) & 0xFF}.{(v >> 16) & 0xFF}.{(v >> 8) & 0xFF}"


@dataclass(frozen=True, slots=True, kw_only=True)
class UploadResult:
    """What `upload` did: items sent on the wire, the verified download, the time it took."""

    vehicle: VehicleInfo
    wire_items: int
    downloaded: Mission
    upload_s: float
    verify_s: float
    attempts: int
    params_set: tuple[str, ...] = ()  # one line per vehicle parameter changed for the mission
    stored_differently: tuple[str, ...] = ()  # what the firmware rounds (verify.storage_notes)


class Link:
    """One open MAVLink connection to a vehicle (close it, or use it as a context manager)."""

    def __init__(
        self,
        url: str,
        *,
        signing_key: bytes | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        system_id: int | None = None,
    ) -> None:
        if system_id is not None and not 1 <= system_id <= 255:
            raise LinkError(f"a vehicle's system id is 1..255, got {system_id}")
        self.url = url
        self.system_id = system_id  # talk to this vehicle only (None: the first one heard)
        self._shared: _Shared | None = None  # set once views share the connection
        self._owner = True
        endpoint = parse_connection(url)  # LinkError naming the string when it is malformed
        try:
            self.conn: Any = _open(endpoint, source_system, source_component)
        except (OSError, ValueError) as exc:
            raise LinkError(f"cannot open MAVLink connection {url!r}: {exc}") from exc
        except ImportError as exc:  # serial ports need pyserial
            raise LinkError(f"cannot open {url!r}: {exc.name} is not installed") from exc
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.signing = signing_key is not None
        self.vehicle: VehicleInfo | None = None
        self.last_heartbeat_s = 0.0
        self.signed_seen = False  # a received message carried a MAVLink 2 signature
        self.bad_signature_seen = False  # a message was dropped for a signature we cannot check

    def __enter__(self) -> Link:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def for_system(self, system_id: int) -> Link:
        """A Link to vehicle `system_id` over this same connection (one socket, several
        vehicles, as behind a MAVLink router): it receives that vehicle's messages only,
        addresses its requests to it, and is closed with this Link."""
        if not 1 <= system_id <= 255:
            raise LinkError(f"a vehicle's system id is 1..255, got {system_id}")
        if self._shared is None:
            self._shared = _Shared()
        view = object.__new__(Link)
        view.url = f"{self.url} (system {system_id})"
        view.conn = self.conn
        view.signing = self.signing
        view.vehicle = None
        view.system_id = system_id
        view._shared = self._shared
        view._owner = False
        view.last_heartbeat_s = 0.0
        view.signed_seen = False
        view.bad_signature_seen = False
        self._shared.subscribe(system_id)
        return view

    def link_quality_pct(self) -> float | None:
        """Messages received / (received + lost) from our vehicle, in % (None: nothing yet);
        on a link of its own, pymavlink's count for the whole connection."""
        if self._shared is not None and self.system_id is not None:
            with self._shared.cond:
                got, lost = self._shared.counts.get(self.system_id, (0, 0))
        else:
            got = int(getattr(self.conn, "mav_count", 0))
            lost = int(getattr(self.conn, "mav_loss", 0))
        return None if got == 0 else 100.0 * got / (got + lost)

    def drain(self) -> int:
        """Forget the messages queued for this Link (a shared one); returns how many."""
        if self._shared is None:
            return 0
        return self._shared.drain(self.system_id)

    def close(self) -> None:
        if not self._owner:
            return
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
            if self._shared is None:
                self.conn.mav.send(msg)
            else:
                with self._shared.send_lock:  # one packer (sequence numbers) for every view
                    self.conn.mav.send(msg)
        except OSError as exc:
            raise LinkError(f"cannot send on {self.url}: {exc}") from exc

    def recv(self, timeout_s: float) -> Any | None:
        """The next valid message from our vehicle (`system_id`; any system while it is None),
        or None after `timeout_s` (BAD_DATA and other systems' messages are dropped)."""
        if self._shared is not None:
            return self._shared.recv(self, timeout_s)
        end = time.monotonic() + max(timeout_s, 0.0)
        while True:
            msg = self._recv_raw(max(end - time.monotonic(), 0.0))
            if msg is None:
                return None
            if self.system_id is None or msg.get_srcSystem() == self.system_id:
                return msg
            if time.monotonic() >= end:
                return None

    def _recv_raw(self, timeout_s: float) -> Any | None:
        """The next valid message of any system on the connection, or None after `timeout_s`."""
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
                header = getattr(msg, "_header", None)
                if header is not None and int(header.incompat_flags) & _IFLAG_SIGNED:
                    self.signed_seen = True
                return msg
            if "signature" in str(getattr(msg, "reason", "")).lower():
                self.bad_signature_seen = True
            if time.monotonic() >= end:
                return None

    def heartbeat(self, now_s: float | None = None) -> None:
        """Send our GCS heartbeat (at most once a second)."""
        now = time.monotonic() if now_s is None else now_s
        holder: Any = self if self._shared is None else self._shared
        if now - holder.last_heartbeat_s < 1.0:
            return
        holder.last_heartbeat_s = now
        self.send(self.mav.heartbeat_encode(_MAV_TYPE_GCS, _MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def wait_vehicle(
        self,
        timeout_s: float = 10.0,
        *,
        identify: bool = True,
        cancel: threading.Event | None = None,
    ) -> VehicleInfo:
        """Wait for an autopilot's HEARTBEAT that is not MAV_STATE_BOOT, then (with `identify`)
        ask for AUTOPILOT_VERSION. LinkError when none arrives in `timeout_s`, saying whether a
        booting vehicle, signed traffic or nothing at all was seen; TransferCancelledError as
        soon as `cancel` is set (it is looked at every 0.2 s)."""
        end = time.monotonic() + timeout_s
        booting = False
        while (left := end - time.monotonic()) > 0.0:
            if cancel is not None and cancel.is_set():
                raise TransferCancelledError(f"cancelled while waiting for a vehicle on {self.url}")
            self.heartbeat()
            msg = self.recv(min(left, 0.2))
            if msg is None or msg.get_type() != "HEARTBEAT":
                continue
            if msg.type == _MAV_TYPE_GCS or msg.autopilot == _MAV_AUTOPILOT_INVALID:
                continue
            if self.system_id is not None and msg.get_srcSystem() != self.system_id:
                continue
            if int(msg.system_status) == _MAV_STATE_BOOT:
                if not booting:
                    log.info("vehicle %d is booting; waiting", msg.get_srcSystem())
                booting = True
                continue
            header = getattr(msg, "_header", None)
            self.vehicle = VehicleInfo(
                system_id=msg.get_srcSystem(),
                component_id=msg.get_srcComponent(),
                firmware=firmware_from_heartbeat(msg),
                vehicle_type=int(msg.type),
                mavlink2=header is None or bytes(getattr(msg, "_msgbuf", b"\xfd")[:1]) == b"\xfd",
            )
            if self._shared is None:
                self.system_id = self.vehicle.system_id  # from now on, that vehicle only
            if identify:
                self.vehicle = self._identify(self.vehicle)
            log.info("vehicle %s on %s", self.vehicle, self.url)
            return self.vehicle
        if booting:
            raise LinkError(
                f"vehicle found but still booting on {self.url} (heartbeat MAV_STATE_BOOT for "
                f"{timeout_s:g} s): wait until it is ready, or give a longer --timeout"
            )
        if self.bad_signature_seen:
            raise LinkError(f"{_WRONG_KEY_HINT} (on {self.url}, nothing valid in {timeout_s:g} s)")
        if self.system_id is not None:
            raise LinkError(
                f"no heartbeat from vehicle {self.system_id} on {self.url} within "
                f"{timeout_s:g} s: check its SYSID_THISMAV, the connection and that it is powered"
            )
        raise LinkError(
            f"no vehicle heartbeat on {self.url} within {timeout_s:g} s: "
            "check the connection string, the cable/radio and that the vehicle is powered"
        )

    def _identify(self, vehicle: VehicleInfo, *, wait_s: float = 1.0) -> VehicleInfo:
        """AUTOPILOT_VERSION: REQUEST_MESSAGE(148) then also REQUEST_AUTOPILOT_CAPABILITIES."""
        target = (vehicle.system_id, vehicle.component_id)
        for round_ in range(2):
            self.send(self.mav.command_long_encode(*target, 512, 0, 148, 0, 0, 0, 0, 0, 0))
            if round_:
                self.send(self.mav.command_long_encode(*target, 520, 0, 1, 0, 0, 0, 0, 0, 0))
            end = time.monotonic() + wait_s
            while (left := end - time.monotonic()) > 0.0:
                self.heartbeat()
                msg = self.recv(min(left, 0.2))
                if msg is None or msg.get_srcSystem() != vehicle.system_id:
                    continue
                if msg.get_type() == "COMMAND_ACK" and int(msg.command) == 512 and not round_:
                    if int(msg.result) != int(mavlink2.MAV_RESULT_ACCEPTED):
                        break  # REQUEST_MESSAGE unsupported: ask the older way at once
                    continue
                if msg.get_type() != "AUTOPILOT_VERSION":
                    continue
                return replace(
                    vehicle,
                    capabilities=int(msg.capabilities),
                    flight_sw_version=int(msg.flight_sw_version),
                    version_known=True,
                )
        if self.silence_hint():
            raise LinkError(f"{self.silence_hint()} (heartbeats arrive, requests get no answer)")
        log.info("no AUTOPILOT_VERSION from vehicle %d; capabilities assumed", vehicle.system_id)
        return vehicle

    def silence_hint(self) -> str:
        """Why a vehicle whose heartbeat arrives may not answer: signing ("" if nothing seen)."""
        if self.signed_seen and not self.signing:
            return _SIGNING_HINT
        if self.bad_signature_seen:
            return _WRONG_KEY_HINT
        return ""

    def param_config(self) -> ParamConfig:
        """Addressing and value encoding of parameter requests to this vehicle."""
        if self.vehicle is None:
            raise LinkError("no vehicle yet: call wait_vehicle() first")
        return ParamConfig(
            target_system=self.vehicle.system_id,
            target_component=self.vehicle.component_id,
            encoding=encoding_for(self.vehicle.capabilities, self.vehicle.firmware),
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
            mission_int=self.vehicle.mission_int,
            deadline_base_s=timing.deadline_base_s,
            deadline_per_item_s=timing.deadline_per_item_s,
            deadline_max_s=timing.deadline_max_s,
        )


_QUEUE_MAX = 4096  # messages kept for a vehicle nobody reads at the moment (oldest dropped)


class _Shared:
    """One connection under several Links (one per vehicle, `Link.for_system`): one of them
    reads the socket at a time and queues every message for the Link of its source system
    (and for a Link of no system, which sees everything); the others wait for their queue."""

    def __init__(self) -> None:
        self.cond = threading.Condition()
        self.send_lock = threading.Lock()
        self.reading = False
        self.queues: dict[int | None, deque[Any]] = {}
        self.last_heartbeat_s = 0.0
        self._last_seq: dict[tuple[int, int], int] = {}
        self.counts: dict[int, list[int]] = {}  # system id -> [received, lost]

    def subscribe(self, system_id: int | None) -> None:
        with self.cond:
            self.queues.setdefault(system_id, deque(maxlen=_QUEUE_MAX))

    def drain(self, system_id: int | None) -> int:
        with self.cond:
            queue = self.queues.get(system_id)
            if queue is None:
                return 0
            n = len(queue)
            queue.clear()
            return n

    def _count(self, msg: Any, src: int) -> None:
        """Messages received and lost (MAVLink sequence gaps) per system, as pymavlink counts
        them for the whole connection."""
        seq = getattr(msg, "get_seq", lambda: None)()
        counts = self.counts.setdefault(src, [0, 0])
        counts[0] += 1
        if seq is None:
            return
        key = (src, int(msg.get_srcComponent()))
        last = self._last_seq.get(key)
        if last is not None:
            counts[1] += (int(seq) - last - 1) % 256
        self._last_seq[key] = int(seq)

    def _dispatch(self, msg: Any) -> None:
        src = msg.get_srcSystem()
        self._count(msg, src)
        for key, queue in self.queues.items():
            if key is None or key == src:
                queue.append(msg)

    def recv(self, link: Link, timeout_s: float) -> Any | None:
        key = link.system_id
        self.subscribe(key)
        queue = self.queues[key]
        end = time.monotonic() + max(timeout_s, 0.0)
        while True:
            with self.cond:
                if queue:
                    return queue.popleft()
                left = end - time.monotonic()
                if self.reading:  # another Link reads the socket: wait for what it queues
                    if left <= 0.0:
                        return None
                    self.cond.wait(min(left, 0.05))
                    continue
                self.reading = True
            msg = None
            try:
                msg = link._recv_raw(min(max(left, 0.0), 0.05))
            finally:
                with self.cond:
                    self.reading = False
                    if msg is not None:
                        self._dispatch(msg)
                    self.cond.notify_all()
            if left <= 0.0:
                with self.cond:
                    return queue.popleft() if queue else None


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
    # mavutil picks the MAVLink 1 dialect unless an environment variable is set; speak 2, with
    # signatures checked before their timestamps count (a forged packet cannot lock us out)
    conn.mav = VerifiedSigningMAVLink(conn, srcSystem=source_system, srcComponent=source_component)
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
            if attempt == attempts or transfer.deadline_passed:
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
    set_params: bool = False,
    check_params: bool = True,
) -> UploadResult:
    """Upload `mission` (fence and rally when present) and verify it by downloading back.

    The wire layout follows the vehicle's firmware, not the file's: ArduPilot gets the home at
    seq 0. With `check_params` the parameters the mission needs are checked first (a refill
    mission on ArduCopter needs MIS_OPTIONS ContinueAfterLand; `set_params` sets it). Raises
    MissionParamsError / TransferRejectedError / TransferTimeoutError / VerifyError; a failed
    transfer's message ends with what the vehicle now holds.
    """
    mission.check_flyable()
    vehicle = link.vehicle or link.wait_vehicle()
    timing = timing or Timing()
    notes: tuple[str, ...] = ()
    if check_params:
        notes = check_mission_params(
            link, mission, firmware=vehicle.firmware, set_params=set_params
        )
    rounded = storage_notes(mission.items, firmware=vehicle.firmware)
    for line in rounded:  # in the result too (gcs upload prints them as notes)
        log.info("%s", line)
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
            except TransferTimeoutError as exc:
                if attempt < timing.attempts and not transfer.deadline_passed:
                    log.info("upload attempt %d timed out; starting again", attempt)
                    continue
                raise _explained(link, exc, mission, mission_type, timing) from None
            except TransferUnconfirmedError as exc:
                if not verify:
                    raise _explained(link, exc, mission, mission_type, timing) from None
                log.info("%s: the verification download decides", exc)
                break
            except (TransferCancelledError, VehicleBusyError):
                raise  # the operator's choice / another ground station's upload: not ours
            except TransferRejectedError as exc:
                if exc.result == _NO_SPACE and mission_type == 0:
                    raise _no_space(link, exc, mission, len(items), timing) from None
                raise _explained(link, exc, mission, mission_type, timing) from None
            except TransferError as exc:
                raise _explained(link, exc, mission, mission_type, timing) from None
    uploaded = time.monotonic()
    if not verify:
        return UploadResult(
            vehicle=vehicle, wire_items=len(lists[0][1]), downloaded=mission,
            upload_s=uploaded - started, verify_s=0.0, attempts=attempt, params_set=notes,
            stored_differently=rounded,
        )  # fmt: skip
    back = download_mission(
        link,
        timing=timing,
        progress=(lambda _s, d, t: progress("verify", d, t)) if progress else None,
        cancel=cancel,
        fence_and_rally=bool(mission.fence or mission.rally),
    )
    try:
        verify_mission(mission, back, firmware=vehicle.firmware, legacy=not vehicle.mission_int)
    except VerifyError as exc:
        held = _holding(mission.items, back.items, vehicle.firmware, legacy=not vehicle.mission_int)
        exc.args = (f"{exc}; {held}",)
        raise
    return UploadResult(
        vehicle=vehicle, wire_items=len(lists[0][1]), downloaded=back,
        upload_s=uploaded - started, verify_s=time.monotonic() - uploaded, attempts=attempt,
        params_set=notes, stored_differently=rounded,
    )  # fmt: skip


_LIST_NAMES = {0: "mission", 1: "fence", 2: "rally points"}


def _holding(
    sent: tuple[MissionItem, ...],
    back: tuple[MissionItem, ...],
    firmware: str,
    mission_type: int = 0,
    *,
    legacy: bool = False,
) -> str:
    """What the vehicle holds compared with what was sent, in one clause."""
    name = _LIST_NAMES[mission_type]
    first = 1 if firmware == "ardupilot" and mission_type == 0 else 0
    k = count_matching(
        sent, back, firmware=firmware, mission_type=mission_type, first_seq=first, legacy=legacy
    )
    n, m = len(sent), len(back)
    if m == 0:
        return f"the vehicle holds no {name}"
    if k == n == m:
        return f"the vehicle holds the whole new {name} nevertheless (verified by download)"
    if k > 0 and firmware != "px4":  # PX4 switches lists only once every item arrived
        return f"the vehicle holds a partial {name} ({k} of {n} items match): do not fly it"
    cut = ", perhaps cut to the new item count" if firmware == "ardupilot" and m == n else ""
    return f"the vehicle kept its old {name} ({m} items{cut})"


def _explained(
    link: Link, error: TransferError, mission: Mission, mission_type: int, timing: Timing
) -> TransferError:
    """`error` with what the vehicle now holds (a bounded download) and any signing hint."""
    hint = link.silence_hint()
    vehicle = link.vehicle
    assert vehicle is not None
    held = _vehicle_holds(link, mission, mission_type, timing)
    text = "; ".join(part for part in (str(error), hint, held) if part)
    error.args = (text,)
    return error


_NO_SPACE = 4  # MAV_MISSION_NO_SPACE


def _no_space(
    link: Link, error: TransferRejectedError, mission: Mission, wire_items: int, timing: Timing
) -> TransferRejectedError:
    """NO_SPACE in one line (gcs.mavlink.no_space): the capacity ArduPilot states in the
    STATUSTEXT after its refusal (listened for half a second), what it kept, what to do."""
    vehicle = link.vehicle
    assert vehicle is not None
    capacity = None
    end = time.monotonic() + 0.5
    while capacity is None and (left := end - time.monotonic()) > 0.0:
        msg = link.recv(left)
        if msg is None:
            break
        if msg.get_type() == "STATUSTEXT":
            capacity = capacity_from_text(str(msg.text))
    held: int | None
    try:
        quick = replace(timing, attempts=1, deadline_max_s=min(timing.deadline_max_s, 60.0))
        items = _download_list(link, 0, timing=quick, progress=None, cancel=None)
        held = max(len(items) - (1 if vehicle.firmware == "ardupilot" else 0), 0)
    except TransferError:
        held = None
    error.args = (
        no_space_message(wire_items=wire_items, file_items=len(mission.items), capacity=capacity,
                         held_items=held, firmware=vehicle.firmware),
    )  # fmt: skip
    return error


def _vehicle_holds(link: Link, mission: Mission, mission_type: int, timing: Timing) -> str:
    """Download the list that failed (waiting out a vehicle still receiving, which answers
    DENIED: ArduPilot for up to 8 s) and say what it holds."""
    vehicle = link.vehicle
    assert vehicle is not None
    quick = replace(timing, attempts=1, deadline_max_s=min(timing.deadline_max_s, 60.0))
    end = time.monotonic() + 12.0
    while True:
        try:
            items = _download_list(link, mission_type, timing=quick, progress=None, cancel=None)
            break
        except VehicleBusyError:
            if time.monotonic() >= end:
                return "what the vehicle holds is unknown: it is still receiving a mission"
            time.sleep(0.5)
        except TransferError as exc:
            return f"what the vehicle holds is unknown (download failed: {exc})"
    sent = {0: mission.items, 1: mission.fence, 2: mission.rally}[mission_type]
    if mission_type == 0 and vehicle.firmware == "ardupilot":
        items = items[1:]  # seq 0 is home
    return _holding(
        sent, tuple(items), vehicle.firmware, mission_type, legacy=not vehicle.mission_int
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
    set_params: bool = False,
    check_params: bool = True,
) -> UploadResult:
    """Open `url`, wait for the vehicle (`timeout_s`), upload `mission` and verify it."""
    with Link(url, signing_key=signing_key) as link:
        link.wait_vehicle(timeout_s, cancel=cancel)
        return upload_mission(
            link, mission, timing=timing, progress=progress, cancel=cancel,
            set_params=set_params, check_params=check_params,
        )  # fmt: skip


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
        link.wait_vehicle(timeout_s, cancel=cancel)
        return download_mission(link, timing=timing, progress=progress, cancel=cancel)
