"""MAVLink connection strings: the one parser and validator behind every command that opens a link.

`parse_connection(url)` accepts the pymavlink forms the ground station supports (`udpin:H:P`,
`udpout:H:P`, `udp:H:P`, `tcp:H:P`, `tcpin:H:P`, and a serial device with an optional baud rate,
`/dev/ttyUSB0,57600` or `COM3,57600`) and checks them before anything is opened: a known
scheme, a host that resolves, a port in 1..65535, a positive integer baud rate. Problems raise
LinkError naming the string and what is wrong.
"""

from __future__ import annotations

import os
import re
import socket
from dataclasses import dataclass

from gcs.errors import LinkError

__all__ = ["NETWORK_SCHEMES", "Connection", "parse_connection"]

#: schemes of network links; `udp:` is pymavlink's legacy spelling of `udpin:`.
NETWORK_SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
_LISTENING = ("udpin", "udp", "tcpin")
_WINDOWS_PORT = re.compile(r"^COM\d+$", re.IGNORECASE)
_EXAMPLES = "udpin:0.0.0.0:14550, udpout:127.0.0.1:14550, tcp:HOST:5760 or /dev/ttyUSB0,57600"


@dataclass(frozen=True, slots=True, kw_only=True)
class Connection:
    """A checked connection string: a network endpoint or a serial device."""

    url: str  # as given (surrounding blanks removed)
    scheme: str  # one of NETWORK_SCHEMES, or "serial"
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int | None = None  # serial only; None: pymavlink's default

    @property
    def listens(self) -> bool:
        """True when this end binds and waits (udpin, udp, tcpin)."""
        return self.scheme in _LISTENING

    @property
    def pymavlink(self) -> str:
        """The device string for `mavutil.mavlink_connection` (without the baud rate; `udp:`
        spelled `udpin:`, so every opener gives it the same direction)."""
        if self.scheme == "serial":
            return self.device
        scheme = "udpin" if self.scheme == "udp" else self.scheme
        return f"{scheme}:{self.host}:{self.port}"


def _fail(url: str, problem: str) -> LinkError:
    return LinkError(f"connection {url!r}: {problem}")


def _is_serial(text: str) -> bool:
    device = text.rsplit(",", 1)[0] if "," in text else text
    return device.startswith(("/", "./", "../")) or bool(_WINDOWS_PORT.match(device))


def _parse_serial(url: str, *, check: bool) -> Connection:
    device, comma, baud_text = url.rpartition(",") if "," in url else (url, "", "")
    device = device.strip()
    baud: int | None = None
    if comma:
        baud_text = baud_text.strip()
        if not baud_text.isdigit() or int(baud_text) <= 0:
            raise _fail(url, f"the baud rate {baud_text!r} is not a positive integer")
        baud = int(baud_text)
    if check and device.startswith(("/", ".")) and not os.path.exists(device):
        raise _fail(url, f"no such serial device {device}")
    return Connection(url=url, scheme="serial", device=device, baud=baud)


def parse_connection(url: str, *, resolve: bool = True) -> Connection:
    """Check `url` and split it; `resolve=False` skips the DNS look-up and the device check.

    Raises LinkError naming the string and the problem (unknown scheme, missing or bad host,
    port outside 1..65535, unresolvable host, bad baud rate, missing serial device).
    """
    text = str(url).strip()
    if not text:
        raise LinkError(f"no connection string given: use e.g. {_EXAMPLES}")
    if _is_serial(text):
        return _parse_serial(text, check=resolve)
    scheme, colon, rest = text.partition(":")
    scheme = scheme.lower()
    if not colon or scheme not in NETWORK_SCHEMES:
        raise _fail(text, f"unknown connection type {text.partition(':')[0]!r}: use {_EXAMPLES}")
    host, colon, port_text = rest.rpartition(":")
    host, port_text = host.strip(), port_text.strip()
    if not colon:
        raise _fail(text, f"expected {scheme}:HOST:PORT, e.g. {scheme}:127.0.0.1:14550")
    if not host:
        raise _fail(text, f"the host is missing: expected {scheme}:HOST:PORT")
    if ":" in host:
        raise _fail(text, f"expected {scheme}:HOST:PORT with an IPv4 address or a host name")
    if not port_text.isdigit():
        raise _fail(text, f"the port {port_text!r} is not a number")
    port = int(port_text)
    if not 1 <= port <= 65535:
        raise _fail(text, f"the port {port} is out of range (1..65535)")
    if resolve:
        kind = socket.SOCK_STREAM if scheme.startswith("tcp") else socket.SOCK_DGRAM
        try:
            socket.getaddrinfo(host, port, socket.AF_INET, kind)
        except (OSError, UnicodeError):
            raise _fail(text, f"cannot resolve host {host!r}") from None
    return Connection(url=text, scheme=scheme, host=host, port=port)
