"""The SITL's sockets: several ground stations on one UDP port or one TCP listener.

ArduPilot streams telemetry on every MAVLink channel; on a UDP port it answers whoever spoke
(pymavlink's `udpin` remembers only the last sender, so a second ground station would steal the
link from the first). Here every peer keeps its own MAVLink parser (and signing state) and:

- `udpin:H:P` (also `udp:`): binds; every address that sent a valid datagram within
  `PEER_TIMEOUT_S` receives the broadcasts.
- `udpout:H:P`: sends to H:P always, and to any other address that spoke recently.
- `tcpin:H:P`: listens and accepts any number of clients; each connected client is a peer.
- `tcp:H:P`: connects to a ground station's TCP server, reconnecting once a second if lost.

`Transport.receive(timeout_s)` returns (message, peer) pairs; `send(buf, peer)` sends packed
bytes to one peer, `broadcast(buf)` to all current peers. Peers are opaque keys (an address
tuple for UDP, a connection number for TCP).
"""

from __future__ import annotations

import contextlib
import logging
import select
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

__all__ = ["PEER_TIMEOUT_S", "Transport", "open_transport"]

log = logging.getLogger(__name__)

PEER_TIMEOUT_S = 5.0
_MAX_DATAGRAM = 65535

Parser = Callable[[], Any]


@dataclass
class _Peer:
    parser: Any
    last_heard_s: float = 0.0
    sock: socket.socket | None = None  # TCP only
    pending: bytearray = field(default_factory=bytearray)  # TCP bytes not yet sent


def parse_url(url: str) -> tuple[str, str, int]:
    """('udpin' | 'udpout' | 'tcpin' | 'tcp', host, port) of a pymavlink-style URL."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    scheme = {"udp": "udpin"}.get(scheme, scheme)
    if scheme not in ("udpin", "udpout", "tcpin", "tcp") or not host or not port.isdigit():
        raise ValueError(f"unsupported SITL connection {url!r}: udpin:, udpout:, tcpin:, tcp:")
    return scheme, host, int(port)


class Transport:
    """One of the four kinds of link above (see the module docstring)."""

    def __init__(self, url: str, new_parser: Parser) -> None:
        self.kind, host, port = parse_url(url)
        self.address = (host, port)
        self._new_parser = new_parser
        self._peers: dict[object, _Peer] = {}
        self._next_tcp = 0
        self._retry_at_s = 0.0
        self.sock: socket.socket | None = None
        if self.kind in ("udpin", "udpout"):
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            if self.kind == "udpin":
                self.sock.bind(self.address)
            else:
                self.sock.bind(("0.0.0.0", 0))
                self._peers[self.address] = _Peer(new_parser(), time.monotonic())
            self.sock.setblocking(False)
        elif self.kind == "tcpin":
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self.sock.bind(self.address)
            self.sock.listen(8)
            self.sock.setblocking(False)
        else:
            self._connect()

    # -- peers --------------------------------------------------------------------------------
    def peers(self, now_s: float | None = None) -> list[object]:
        """The peers a broadcast reaches now."""
        now = time.monotonic() if now_s is None else now_s
        if self.kind == "udpin":
            return [k for k, p in self._peers.items() if now - p.last_heard_s <= PEER_TIMEOUT_S]
        if self.kind == "udpout":
            return [k for k, p in self._peers.items()
                    if k == self.address or now - p.last_heard_s <= PEER_TIMEOUT_S]  # fmt: skip
        return list(self._peers)

    def _connect(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.settimeout(1.0)
        try:
            sock.connect(self.address)
        except OSError as exc:
            sock.close()
            self._retry_at_s = time.monotonic() + 1.0
            log.debug("tcp connect to %s:%d failed: %s", *self.address, exc)
            return
        sock.setblocking(False)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._add_tcp(sock)

    def _add_tcp(self, sock: socket.socket) -> None:
        self._next_tcp += 1
        self._peers[self._next_tcp] = _Peer(self._new_parser(), time.monotonic(), sock)
        log.info("ground station connected over TCP (%d connected)", len(self._peers))

    def _drop(self, key: object) -> None:
        peer = self._peers.pop(key, None)
        if peer is not None and peer.sock is not None:
            with contextlib.suppress(OSError):
                peer.sock.close()
            log.info("ground station disconnected (%d connected)", len(self._peers))

    # -- receiving ----------------------------------------------------------------------------
    def _readable(self) -> list[socket.socket]:
        socks = [p.sock for p in self._peers.values() if p.sock is not None]
        if self.sock is not None:
            socks.append(self.sock)
        return socks

    def receive(self, timeout_s: float) -> list[tuple[Any, object]]:
        """Every message waiting (waiting up to `timeout_s` for the first), with its peer."""
        if self.kind == "tcp" and not self._peers and time.monotonic() >= self._retry_at_s:
            self._connect()
        socks = self._readable()
        if not socks:
            time.sleep(max(timeout_s, 0.0))
            return []
        try:
            ready, _, _ = select.select(socks, [], [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            return []
        out: list[tuple[Any, object]] = []
        for sock in ready:
            if sock is self.sock and self.kind == "tcpin":
                self._accept()
            elif sock is self.sock:
                self._receive_udp(out)
            else:
                self._receive_tcp(sock, out)
        return out

    def _accept(self) -> None:
        assert self.sock is not None
        with contextlib.suppress(BlockingIOError, OSError):
            while True:
                conn, _ = self.sock.accept()
                conn.setblocking(False)
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                self._add_tcp(conn)

    def _receive_udp(self, out: list[tuple[Any, object]]) -> None:
        assert self.sock is not None
        while True:
            try:
                data, addr = self.sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:  # e.g. ICMP port unreachable from a gone peer
                log.debug("udp receive: %s", exc)
                return
            peer = self._peers.get(addr)
            fresh = peer is None
            if peer is None:
                peer = _Peer(self._new_parser())
            msgs = _parse(peer.parser, data)
            if any(m.get_type() != "BAD_DATA" for m in msgs):
                peer.last_heard_s = time.monotonic()
                if fresh:
                    self._peers[addr] = peer
                    log.info("ground station at %s:%d", *addr)
            elif fresh and len(self._peers) < 64:
                self._peers[addr] = peer  # keep its parser (a message split over datagrams)
            out += [(m, addr) for m in msgs]

    def _receive_tcp(self, sock: socket.socket, out: list[tuple[Any, object]]) -> None:
        key = next((k for k, p in self._peers.items() if p.sock is sock), None)
        if key is None:
            return
        try:
            data = sock.recv(_MAX_DATAGRAM)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._drop(key)
            return
        peer = self._peers[key]
        peer.last_heard_s = time.monotonic()
        out += [(m, key) for m in _parse(peer.parser, data)]

    # -- sending ------------------------------------------------------------------------------
    def send(self, buf: bytes, peer: object) -> None:
        if peer not in self._peers:
            return
        if self.kind in ("udpin", "udpout"):
            assert self.sock is not None
            try:
                self.sock.sendto(buf, peer)  # type: ignore[call-overload]
            except OSError as exc:
                log.debug("udp send to %s: %s", peer, exc)
            return
        state = self._peers[peer]
        assert state.sock is not None
        state.pending += buf
        try:
            sent = state.sock.send(state.pending)
            del state.pending[:sent]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self._drop(peer)
            return
        if len(state.pending) > 1_000_000:  # a client that stopped reading: drop it
            log.warning("TCP ground station not reading: disconnected")
            self._drop(peer)

    def broadcast(self, buf: bytes, peers: list[object]) -> None:
        for peer in peers:
            self.send(buf, peer)

    def close(self) -> None:
        for key in list(self._peers):
            self._drop(key)
        if self.sock is not None:
            with contextlib.suppress(OSError):
                self.sock.close()


def _parse(parser: Any, data: bytes) -> list[Any]:
    try:
        msgs = parser.parse_buffer(data)
    except Exception as exc:  # a hostile datagram must not stop the vehicle
        log.debug("unparsable data: %s", exc)
        return [mavlink2.MAVLink_bad_data(bytearray(data), str(exc))]
    return list(msgs or [])


def open_transport(url: str, new_parser: Parser) -> Transport:
    return Transport(url, new_parser)
