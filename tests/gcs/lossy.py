"""A lossy UDP proxy on loopback: drops, duplicates and reorders datagrams, seeded.

    ground station --udpout--> [proxy listen port] --> vehicle (udpin port)
    ground station <---------- [proxy]             <-- vehicle replies

Each direction has its own drop / duplicate / reorder probabilities; a reordered datagram is
held back and sent after the next one. Randomness comes from one numpy Generator.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, slots=True, kw_only=True)
class Impairment:
    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0


class LossyProxy:
    """Forwards between a client (whoever sends to `port` first) and `target` (host, port)."""

    def __init__(
        self,
        target: tuple[str, int],
        *,
        uplink: Impairment,
        downlink: Impairment,
        seed: int = 0,
    ) -> None:
        self.target = target
        self.uplink, self.downlink = uplink, downlink
        self.rng = np.random.default_rng(seed)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.port = self.front.getsockname()[1]
        self.client: tuple[str, int] | None = None
        self.stats = {"up": 0, "down": 0, "dropped": 0, "duplicated": 0, "reordered": 0}
        self._held: dict[str, bytes | None] = {"up": None, "down": None}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="lossy-proxy", daemon=True)

    def __enter__(self) -> LossyProxy:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.front.close()
        self.back.close()

    def _forward(self, data: bytes, direction: str) -> None:
        imp = self.uplink if direction == "up" else self.downlink
        sock, dest = (self.back, self.target) if direction == "up" else (self.front, self.client)
        if dest is None:
            return
        self.stats[direction] += 1
        if self.rng.random() < imp.drop:
            self.stats["dropped"] += 1
            return
        copies = [data]
        if self.rng.random() < imp.duplicate:
            self.stats["duplicated"] += 1
            copies.append(data)
        held = self._held[direction]
        if held is None and self.rng.random() < imp.reorder:
            self.stats["reordered"] += 1
            self._held[direction] = copies.pop()
        elif held is not None:
            copies.append(held)  # the held-back datagram goes after this one
            self._held[direction] = None
        for copy in copies:
            with contextlib.suppress(OSError):
                sock.sendto(copy, dest)

    def _run(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self.front, self.back], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:
                    continue
                if sock is self.front:
                    self.client = addr
                    self._forward(data, "up")
                else:
                    self._forward(data, "down")
