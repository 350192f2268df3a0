"""`gcs sim` as a user runs it: it compiles before it announces itself, and never heartbeats
before the ready line (a fresh install compiles the 6-DoF model for ~30 s)."""

from __future__ import annotations

import queue
import socket
import subprocess
import sys
import threading
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_helpers import free_udp_port


@pytest.mark.slow
def test_gcs_sim_is_silent_until_ready_then_answers() -> None:
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sim", "--home", "45.0,7.6", "--model", "6dof",
         "--connect", f"udpin:127.0.0.1:{port}", "--duration", "90"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    lines: queue.Queue[tuple[float, str]] = queue.Queue()

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            lines.put((time.monotonic(), line.rstrip()))

    threading.Thread(target=read, daemon=True).start()
    mav = mavlink.MAVLink(None, 255, 190)
    mav.robust_parsing = True
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.1)
    beat = mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    first_heartbeat_s: float | None = None
    ready_s: float | None = None
    printed: list[str] = []
    try:
        end = time.monotonic() + 80.0
        while time.monotonic() < end and first_heartbeat_s is None:
            sock.sendto(bytes(beat.pack(mav)), ("127.0.0.1", port))
            while not lines.empty():
                at, line = lines.get()
                printed.append(line)
                if ready_s is None and line.endswith(": ready"):
                    ready_s = at
            try:
                data = sock.recv(65535)
            except (TimeoutError, ConnectionRefusedError):
                continue
            for m in mav.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT" and first_heartbeat_s is None:
                    first_heartbeat_s = time.monotonic()
        time.sleep(0.2)
        while not lines.empty():
            at, line = lines.get()
            printed.append(line)
            if ready_s is None and line.endswith(": ready"):
                ready_s = at
        assert first_heartbeat_s is not None, printed
        assert ready_s is not None, printed
        assert printed[0].startswith("compiling flight model"), printed
        assert first_heartbeat_s >= ready_s - 0.5  # nothing before the ready line
        assert first_heartbeat_s - ready_s < 3.0  # and at once after it
        sock.sendto(bytes(mav.param_request_read_encode(1, 1, b"WPNAV_SPEED", -1).pack(mav)),
                    ("127.0.0.1", port))  # fmt: skip
        end = time.monotonic() + 5.0
        value = None
        while value is None and time.monotonic() < end:
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            for m in mav.parse_buffer(data) or []:
                if m.get_type() == "PARAM_VALUE" and m.param_id == "WPNAV_SPEED":
                    value = m.param_value
        assert value == 500.0
    finally:
        sock.close()
        proc.terminate()
        proc.wait(timeout=10)
