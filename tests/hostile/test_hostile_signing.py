"""The signed link cannot be turned against its owner: forged timestamps, replays from another
address, strangers asking for telemetry, and the signing clock across a restart (real UDP)."""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.signing import (
    SigningTimestampStore,
    VerifiedSigningMAVLink,
    make_codec,
    signing_timestamp_now,
)
from sim.sitl.sitl import Sitl, build_autopilot

R = mavlink
KEY = bytes(range(32))
HOME = (45.0, 7.6)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _forged(msg: Any, timestamp: int) -> bytes:
    """`msg` as a well-framed signed MAVLink 2 packet at `timestamp`, signed with a wrong key."""
    return _signed(bytes(32), msg, timestamp)


def _signed(key: bytes, msg: Any, timestamp: int, sysid: int = 255) -> bytes:
    mav = mavlink.MAVLink(None, sysid, 190)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.timestamp = timestamp
    return bytes(msg.pack(mav))


def _heartbeat() -> Any:
    return mavlink.MAVLink_heartbeat_message(R.MAV_TYPE_GCS, R.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3)


def _parse(codec: Any, data: bytes) -> list[str]:
    return [m.get_type() for m in codec.parse_buffer(data) or []]


@pytest.mark.parametrize("codec_class", [VerifiedSigningMAVLink, mavlink.MAVLink])
def test_a_forged_far_future_timestamp_locks_nobody_out(codec_class: type) -> None:
    receiver = codec_class(None, 1, 1)
    receiver.robust_parsing = True
    receiver.signing.secret_key = KEY
    receiver.signing.timestamp = signing_timestamp_now()
    now = signing_timestamp_now()
    forged = _forged(_heartbeat(), 2**48 - 2)
    genuine = _signed(KEY, _heartbeat(), now + 10)
    assert _parse(receiver, forged) == ["BAD_DATA"]
    owner_heard = _parse(receiver, genuine) == ["HEARTBEAT"]
    # pymavlink alone keeps the forged timestamp and refuses the owner from then on
    assert owner_heard is (codec_class is VerifiedSigningMAVLink)


def test_replayed_and_stale_new_streams_are_refused() -> None:
    codec = make_codec(1, 1, key=KEY, sign_outgoing=False)
    now = signing_timestamp_now()
    packet = _signed(KEY, _heartbeat(), now)
    assert _parse(codec, packet) == ["HEARTBEAT"]
    assert _parse(codec, packet) == ["BAD_DATA"]  # the same packet again
    old_stream = _signed(KEY, _heartbeat(), now - 2 * 6_000_000, sysid=200)
    assert _parse(codec, old_stream) == ["BAD_DATA"]  # a new stream two minutes in the past
    wrong_key = _signed(bytes(32), _heartbeat(), now + 5)
    assert _parse(codec, wrong_key) == ["BAD_DATA"]


class _Peer:
    def __init__(self, port: int) -> None:
        self.addr = ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.codec = make_codec(255, 190, key=KEY, sign_outgoing=True)

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def send(self, msg: Any) -> bytes:
        data = bytes(msg.pack(self.codec))
        self.codec.seq = (self.codec.seq + 1) % 256
        self.send_raw(data)
        return data

    def received(self, seconds: float) -> list[Any]:
        end, got = time.monotonic() + seconds, []
        reader = make_codec(255, 190, key=KEY, sign_outgoing=False)
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            got += [m for m in reader.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        return got

    def close(self) -> None:
        self.sock.close()


@pytest.fixture()
def signed_sitl(tmp_path: Path):
    port = _free_udp_port()
    autopilot = build_autopilot(home_lat_lon=HOME, model="kinematic")
    sitl = Sitl(autopilot, f"udpin:127.0.0.1:{port}", speedup=5.0, signing_key=KEY,
                signing_state=tmp_path / "signing.txt")  # fmt: skip
    sitl.start()
    try:
        yield sitl, port
    finally:
        sitl.stop()


def test_strangers_get_no_telemetry_and_forgeries_do_not_lock_the_owner_out(signed_sitl) -> None:
    sitl, port = signed_sitl
    stranger, owner = _Peer(port), _Peer(port)
    try:
        plain = mavlink.MAVLink(None, 255, 190)
        for _ in range(3):
            stranger.send_raw(b"\x00")
            stranger.send_raw(bytes(_heartbeat().pack(plain)))
        assert stranger.received(1.0) == []
        owner.send(_heartbeat())
        assert any(m.get_type() == "HEARTBEAT" for m in owner.received(1.0))
        # a forged packet on the owner's own stream, timestamp near 2^48
        stranger.send_raw(_forged(_heartbeat(), 2**48 - 2))
        request = owner.codec.param_request_read_encode(1, 1, b"WPNAV_SPEED", -1)
        owner.send(request)
        values = [m for m in owner.received(1.5) if m.get_type() == "PARAM_VALUE"]
        assert values and values[0].param_id == "WPNAV_SPEED"
        assert stranger.received(0.5) == []
    finally:
        stranger.close()
        owner.close()


def test_a_command_replayed_from_another_address_is_not_obeyed(signed_sitl) -> None:
    sitl, port = signed_sitl
    owner, thief = _Peer(port), _Peer(port)
    try:
        owner.send(_heartbeat())
        owner.received(0.5)
        guided = owner.codec.command_long_encode(1, 1, R.MAV_CMD_DO_SET_MODE, 0,
                                                 1, 4, 0, 0, 0, 0, 0)  # fmt: skip
        captured = owner.send(guided)
        time.sleep(0.5)
        assert sitl.ap.mode == 4
        owner.send(owner.codec.command_long_encode(1, 1, R.MAV_CMD_DO_SET_MODE, 0,
                                                   1, 0, 0, 0, 0, 0, 0))  # fmt: skip
        time.sleep(0.5)
        assert sitl.ap.mode == 0
        thief.send_raw(captured)  # the owner's signed GUIDED command, sent again
        acks = [m for m in thief.received(1.0) if m.get_type() == "COMMAND_ACK"]
        assert acks == [] and sitl.ap.mode == 0
    finally:
        owner.close()
        thief.close()


def test_the_signing_clock_survives_a_restart_and_never_goes_back(tmp_path: Path) -> None:
    state = tmp_path / "signing.txt"
    ahead = signing_timestamp_now() + 86_400 * 100_000  # a day ahead of the wall clock
    SigningTimestampStore(state).save(ahead)
    port = _free_udp_port()
    autopilot = build_autopilot(home_lat_lon=HOME, model="kinematic")
    with Sitl(autopilot, f"udpin:127.0.0.1:{port}", signing_key=KEY, signing_state=state) as sitl:
        peer = _Peer(port)
        peer.codec.signing.timestamp = ahead + 1000  # the vehicle refuses streams behind its clock
        peer.send(_heartbeat())
        raw: list[bytes] = []
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            try:
                raw.append(peer.sock.recv(65535))
            except TimeoutError:
                continue
        peer.close()
        assert raw
        stamps = [int.from_bytes(d[-12:-6], "little") for d in raw]
        assert min(stamps) >= ahead
        del sitl
    assert int(state.read_text()) >= ahead  # the store is plain text: one integer


def test_a_forged_vehicle_packet_does_not_blind_the_ground_station(signed_sitl) -> None:
    from gcs.mavlink.link import Link

    sitl, port = signed_sitl
    with Link(f"udpout:127.0.0.1:{port}", signing_key=KEY) as link:
        assert link.wait_vehicle(5.0).system_id == 1
        gcs_address = link.conn.port.getsockname()
        vehicle_heartbeat = mavlink.MAVLink_heartbeat_message(
            R.MAV_TYPE_QUADROTOR, R.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
        )
        forger = mavlink.MAVLink(None, 1, 1)  # claims to be the vehicle
        forger.signing.secret_key = bytes(32)
        forger.signing.sign_outgoing = True
        forger.signing.timestamp = 2**48 - 2
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.sendto(bytes(vehicle_heartbeat.pack(forger)), gcs_address)
        time.sleep(0.3)
        heard = []
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            link.heartbeat()
            msg = link.recv(0.2)
            if msg is not None and msg.get_type() == "HEARTBEAT":
                heard.append(msg)
        assert len(heard) >= 2  # the genuine vehicle is still heard after the forgery
