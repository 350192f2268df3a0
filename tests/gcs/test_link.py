"""The link and the SITL over real loopback sockets (UDP and TCP, free ports)."""

from __future__ import annotations

import contextlib
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from sitl_helpers import free_tcp_port, free_udp_port, running_sitl, survey

from gcs.cli import main
from gcs.errors import LinkError, TransferCancelledError, TransferRejectedError, VerifyError
from gcs.mavlink.link import (
    Link,
    clear_mission,
    download,
    download_mission,
    parse_signing_key,
    upload,
    upload_mission,
)
from gcs.mavlink.verify import verify_mission
from gcs.mission.files import read_plan, write_plan
from gcs.mission.items import Mission, MissionItem

KEY_HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def test_upload_verify_download_over_udp() -> None:
    port = free_udp_port()
    mission = survey(40)
    stages: dict[str, tuple[int, int]] = {}
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        result = upload(
            f"udpout:127.0.0.1:{port}", mission,
            progress=lambda s, d, t: stages.__setitem__(s, (d, t)),
        )  # fmt: skip
        assert result.vehicle.firmware == "ardupilot" and result.vehicle.system_id == 1
        assert result.wire_items == 41  # home at seq 0
        assert stages["upload"] == (41, 41) and stages["verify"] == (41, 41)
        assert len(sitl.ap.server.lists[0]) == 41
        back = download(f"udpout:127.0.0.1:{port}")
    verify_mission(mission, back, firmware="ardupilot")  # raises on any difference
    assert back.home_lat_deg == pytest.approx(45.0) and back.firmware == "ardupilot"


def test_sitl_sending_to_a_listening_gcs_and_tcp() -> None:
    port = free_udp_port()
    with running_sitl(f"udpout:127.0.0.1:{port}"):
        back = upload(f"udpin:127.0.0.1:{port}", survey(10)).downloaded
        assert len(back.items) == 10
    tport = free_tcp_port()
    with running_sitl(f"tcpin:127.0.0.1:{tport}"):
        time.sleep(0.2)
        assert len(upload(f"tcp:127.0.0.1:{tport}", survey(12)).downloaded.items) == 12


def test_rejected_upload_is_typed_and_says_the_vehicle_holds_a_partial_mission() -> None:
    """ArduPilot truncates to the new count and writes items as they arrive: an item it refuses
    leaves the first items new and the rest old, and the error says so."""
    port = free_udp_port()
    bad = Mission(
        items=(MissionItem.takeoff(10.0), MissionItem(command=31000, lat_deg=45.0, lon_deg=7.6)),
        home_lat_deg=45.0, home_lon_deg=7.6, home_alt_m=0.0,
    )  # fmt: skip
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        upload_mission(link, survey(8))
        with pytest.raises(TransferRejectedError) as info:
            upload_mission(link, bad)
        assert info.value.result_name == "MAV_MISSION_UNSUPPORTED"
        assert len(sitl.ap.server.lists[0]) == 3  # home, the new takeoff, an old item
        text = str(info.value)
        assert "a command is not supported" in text
        assert text.endswith(
            "the vehicle holds a partial mission (1 of 2 items match): do not fly it"
        )


def test_verify_catches_a_vehicle_that_changes_items() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        original = type(sitl.ap.server)._on_item

        def corrupt(server, msg, partner, mtype, now_s):  # type: ignore[no-untyped-def]
            if msg.seq == 3:
                msg.z += 1.0  # a vehicle that stores a different altitude
            return original(server, msg, partner, mtype, now_s)

        sitl.ap.server._handlers = {**sitl.ap.server._handlers, "MISSION_ITEM_INT": corrupt}
        with pytest.raises(VerifyError) as info:
            upload_mission(link, survey(8))
        text = str(info.value)
        assert "item 3 (NAV_WAYPOINT) altitude: sent 10.0 m, vehicle has 11.0 m" in text
        assert "partial mission (7 of 8 items match): do not fly it" in str(info.value)


def test_signing_sitl_refuses_unsigned_and_accepts_signed() -> None:
    port = free_udp_port()
    key = parse_signing_key(KEY_HEX)
    with running_sitl(f"udpin:127.0.0.1:{port}", signing_key=key) as sitl:
        for signing_key in (None, parse_signing_key("ff" * 32)):  # unsigned, then a wrong key
            with Link(f"udpout:127.0.0.1:{port}", signing_key=signing_key) as link:
                answers = []
                for _ in range(10):
                    link.heartbeat(time.monotonic() + 10.0 * _)
                    link.send(link.mav.mission_count_encode(1, 1, 3, 0))
                    link.send(link.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
                    msg = link.recv(0.05)
                    if msg is not None and msg.get_type() in ("MISSION_REQUEST_INT", "COMMAND_ACK"):
                        answers.append(msg)
                assert answers == []
        assert sitl.rejected >= 20 and sitl.received == 0
        assert not sitl.ap.model.armed and not sitl.ap.server.uploading
        result = upload(f"udpout:127.0.0.1:{port}", survey(6), signing_key=key)
        assert len(result.downloaded.items) == 6
        assert sitl.received > 0
    with pytest.raises(LinkError, match="64 hex"):
        parse_signing_key("abc")


def test_sitl_survives_garbage_datagrams() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for payload in (b"", b"\xfd", b"\xfd\xff" + bytes(300), bytes(range(256)) * 4,
                            b"\xfe\x09\x00\xff\xbe\x00" + bytes(11)):  # fmt: skip
                s.sendto(payload, ("127.0.0.1", port))
        time.sleep(0.2)
        assert sitl._thread is not None and sitl._thread.is_alive()
        assert len(upload(f"udpout:127.0.0.1:{port}", survey(6)).downloaded.items) == 6


def test_cli_upload_download_and_nobody_answering(tmp_path, capsys) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    plan = tmp_path / "m.plan"
    write_plan(survey(20), plan)
    with running_sitl(f"udpin:127.0.0.1:{port}"):
        url = f"udpout:127.0.0.1:{port}"
        assert main(["upload", str(plan), "--connect", url, "--no-progress"]) == 0
        out = tmp_path / "back.plan"
        assert main(["download", "--connect", url, "-o", str(out), "--no-progress"]) == 0
    verify_mission(read_plan(plan), read_plan(out), firmware="ardupilot")
    dead = free_udp_port()
    started = time.monotonic()
    code = main(["upload", str(plan), "--connect", f"udpout:127.0.0.1:{dead}", "--timeout", "1"])
    assert code == 2 and time.monotonic() - started < 5.0
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("gcs upload: no vehicle heartbeat")


def test_speedup_keeps_timestamps_consistent() -> None:
    port = free_udp_port()
    with (
        running_sitl(f"udpin:127.0.0.1:{port}", speedup=20.0) as sitl,
        Link(f"udpout:127.0.0.1:{port}") as link,
    ):
        link.wait_vehicle(5.0)
        stamps: list[tuple[float, int]] = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            msg = link.recv(0.1)
            if msg is not None and msg.get_type() == "GLOBAL_POSITION_INT":
                stamps.append((time.monotonic(), msg.time_boot_ms))
        (w0, s0), (w1, s1) = stamps[0], stamps[-1]
        assert (s1 - s0) * 1e-3 / (w1 - w0) == pytest.approx(20.0, rel=0.25)
        assert [s for _, s in stamps] == sorted(s for _, s in stamps)
        gaps = np.diff([s for _, s in stamps])
        assert np.all(np.abs(gaps[1:] - 100) <= 5)  # 10 Hz in simulated time at any speed-up
        assert sitl.ap.t_s * 1e3 >= s1


def test_gcs_sim_command_is_a_standalone_vehicle(tmp_path) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sim", "--home", "45.0,7.6", "--connect",
         f"udpin:127.0.0.1:{port}", "--model", "kinematic", "--duration", "20"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        plan = tmp_path / "m.plan"
        write_plan(survey(15), plan)
        assert main(["upload", str(plan), "--connect", f"udpout:127.0.0.1:{port}",
                     "--timeout", "15", "--no-progress"]) == 0  # fmt: skip
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert proc.returncode == 0
    assert "SITL vehicle 1/1 at 45.0000000,7.6000000" in err


def test_empty_vehicle_downloads_as_an_empty_mission_and_cancel_stops_an_upload() -> None:
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl, Link(f"udpout:127.0.0.1:{port}") as link:
        link.wait_vehicle(5.0)
        upload_mission(link, survey(5))
        clear_mission(link)
        empty = download_mission(link)
        assert empty.items == () and empty.home_lat_deg == pytest.approx(45.0)
        cancel = threading.Event()
        cancel.set()
        with pytest.raises(TransferCancelledError):
            upload_mission(link, survey(50), cancel=cancel)
        time.sleep(0.1)
        # ArduPilot ignores a ground station's MISSION_ACK during an upload (it times out after
        # 8 s); nothing was written, as the cancel came before the first item
        assert sitl.ap.server.lists[0] == ()


def test_serial_link_through_a_pseudo_terminal() -> None:
    """`/dev/pts/N,57600`: pyserial on a pty whose other end is bridged to the SITL over UDP."""
    pytest.importorskip("serial")
    import os
    import select

    port = free_udp_port()
    master, slave = os.openpty()
    device = os.ttyname(slave)
    stop = threading.Event()

    def bridge() -> None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
            udp.connect(("127.0.0.1", port))
            while not stop.is_set():
                ready, _, _ = select.select([master, udp], [], [], 0.05)
                if master in ready:
                    udp.send(os.read(master, 4096))
                if udp in ready:
                    with contextlib.suppress(ConnectionRefusedError):
                        os.write(master, udp.recv(4096))

    thread = threading.Thread(target=bridge, daemon=True)
    with running_sitl(f"udpin:127.0.0.1:{port}"):
        thread.start()
        try:
            result = upload(f"{device},57600", survey(12), timeout_s=10.0)
        finally:
            stop.set()
            thread.join(2.0)
            os.close(master)
            os.close(slave)
    verify_mission(survey(12), result.downloaded, firmware="ardupilot")
