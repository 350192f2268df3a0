"""`gcs upload` and `gcs download` against hostile vehicles on real UDP sockets: whatever the
vehicle does, the command ends within its deadline with exit 2 and one line on stderr."""

from __future__ import annotations

import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

R = mavlink
Behaviour = Callable[[Any, Callable[[Any], None]], None]


@contextmanager
def hostile_vehicle(behaviour: Behaviour, *, heartbeat: bool = True) -> Iterator[int]:
    """A UDP 'vehicle' on a free port: heartbeats (unless told not to) and `behaviour(msg, send)`
    for every message the ground station sends."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    mav = mavlink.MAVLink(None, 1, 1)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    peer: list[Any] = []
    stop = threading.Event()

    def send(msg: Any) -> None:
        if peer:
            sock.sendto(msg if isinstance(msg, bytes) else bytes(msg.pack(mav)), peer[0])

    def loop() -> None:
        last = 0.0
        while not stop.is_set():
            if heartbeat and time.monotonic() - last > 0.5:
                last = time.monotonic()
                send(mav.heartbeat_encode(R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                          0, 0, R.MAV_STATE_STANDBY))  # fmt: skip
            try:
                data, addr = sock.recvfrom(65535)
            except (TimeoutError, OSError):
                continue
            peer[:] = [addr]
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() != "BAD_DATA":
                    behaviour(msg, send)

    thread = threading.Thread(target=loop, daemon=True)
    thread.start()
    try:
        yield int(sock.getsockname()[1])
    finally:
        stop.set()
        thread.join(2.0)
        sock.close()


def _mission(tmp: Path, n_waypoints: int = 1) -> Path:
    lines = ["QGC WPL 110", "0\t1\t0\t16\t0\t0\t0\t0\t45.0\t7.6\t300\t1"]
    lines += [f"{k}\t0\t3\t16\t0\t0\t0\t0\t45.00{k:02d}\t7.6\t10\t1"
              for k in range(1, n_waypoints + 1)]  # fmt: skip
    path = tmp / "m.waypoints"
    path.write_text("\n".join(lines) + "\n")
    return path


def _gcs(*args: object, timeout_s: float) -> tuple[int, list[str], float]:
    started = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout_s)  # fmt: skip
    return proc.returncode, proc.stderr.strip().splitlines(), time.monotonic() - started


def _answer_requests_list(msg: Any, send: Callable[[Any], None]) -> None:
    """Answer AUTOPILOT_VERSION requests as unsupported and ignore the rest."""
    if msg.get_type() == "COMMAND_LONG":
        ack = mavlink.MAVLink_command_ack_message(
            msg.command, R.MAV_RESULT_UNSUPPORTED, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        send(ack)


def test_an_ack_result_nobody_knows_is_one_line(tmp_path: Path) -> None:
    def behaviour(msg: Any, send: Callable[[Any], None]) -> None:
        _answer_requests_list(msg, send)
        if msg.get_type() == "MISSION_COUNT":
            send(mavlink.MAVLink_mission_ack_message(255, 190, 200, 0))  # result 200: not a code

    with hostile_vehicle(behaviour) as port:
        url = f"udpout:127.0.0.1:{port}"
        status, lines, _ = _gcs(
            "upload", _mission(tmp_path), "--connect", url, "--no-progress", timeout_s=60
        )
    assert status == 2 and len(lines) == 1, lines
    assert "rejected" in lines[0] and "200" in lines[0]


def test_garbage_and_no_heartbeat_is_the_cable_hint(tmp_path: Path) -> None:
    def behaviour(msg: Any, send: Callable[[Any], None]) -> None:
        send(b"\xfd\x09\x00\x00\x07garbage that is no MAVLink frame \xfe\x00")

    with hostile_vehicle(behaviour, heartbeat=False) as port:
        status, lines, took = _gcs("upload", _mission(tmp_path), "--connect",
                                   f"udpout:127.0.0.1:{port}", "--timeout", "1",
                                   "--no-progress", timeout_s=60)  # fmt: skip
    assert status == 2 and len(lines) == 1 and "no vehicle heartbeat" in lines[0], lines
    assert took < 20


@pytest.mark.slow
def test_a_vehicle_that_rerequests_the_first_item_forever_is_cut_off(tmp_path: Path) -> None:
    def behaviour(msg: Any, send: Callable[[Any], None]) -> None:
        _answer_requests_list(msg, send)
        if msg.get_type() in ("MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM"):
            send(mavlink.MAVLink_mission_request_message(255, 190, 0, 0))  # always seq 0 again
        if msg.get_type() == "MISSION_REQUEST_LIST":
            send(mavlink.MAVLink_mission_count_message(255, 190, 0, 0))

    with hostile_vehicle(behaviour) as port:
        status, lines, took = _gcs("upload", _mission(tmp_path, 2), "--connect",
                                   f"udpout:127.0.0.1:{port}", "--no-progress",
                                   timeout_s=200)  # fmt: skip
    assert status == 2 and len(lines) == 1, lines
    assert "did not finish within" in lines[0]
    assert took < 3 * (10 + 1 * 3) + 60  # three attempts of 13 s, then the report download


def test_a_download_of_65535_dripped_items_is_cut_off_at_its_deadline() -> None:
    """In-process with a 5 s cap (the CLI's is 600 s): the deadline, not the count, ends it."""
    from gcs.errors import TransferTimeoutError
    from gcs.mavlink.link import Timing, download

    def behaviour(msg: Any, send: Callable[[Any], None]) -> None:
        _answer_requests_list(msg, send)
        if msg.get_type() == "MISSION_REQUEST_LIST":
            send(mavlink.MAVLink_mission_count_message(255, 190, 65535, msg.mission_type))
        if msg.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            time.sleep(0.2)  # drips: one item every 200 ms
            item = mavlink.MAVLink_mission_item_int_message(
                255, 190, msg.seq, 3, 16, 0, 1, 0, 0, 0, 0, 450000000, 76000000, 10.0, 0
            )
            send(item)

    timing = Timing(deadline_base_s=2.0, deadline_per_item_s=0.01, deadline_max_s=5.0)
    with hostile_vehicle(behaviour) as port:
        started = time.monotonic()
        with pytest.raises(TransferTimeoutError, match="did not finish within 5 s") as info:
            download(f"udpout:127.0.0.1:{port}", timing=timing)
        took = time.monotonic() - started
    assert "65535" in str(info.value) and "\n" not in str(info.value)
    assert took < 5.0 + 3.0 + 2.0  # the deadline, the AUTOPILOT_VERSION wait, a margin
