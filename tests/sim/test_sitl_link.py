"""The SITL on real loopback sockets: parameters, several ground stations, stream rates, telemetry
that DroneKit/MAVProxy/QGC wait for, no stale backlog after a stall."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.params import INT8, INT16, REAL32
from sim.sitl.sitl import Sitl, build_autopilot
from sim.sitl.version import FLIGHT_SW_VERSION

R = mavlink
HOME = (45.0, 7.6)


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Client:
    """A minimal ground station on its own socket (UDP to the SITL's port, or TCP)."""

    def __init__(self, port: int, *, tcp: bool = False, sysid: int = 255) -> None:
        self.tcp = tcp
        self.addr = ("127.0.0.1", port)
        if tcp:
            self.sock = socket.create_connection(self.addr, timeout=2.0)
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.mav = mavlink.MAVLink(None, sysid, 190)
        self.mav.robust_parsing = True
        self.seen: list[Any] = []

    def send(self, msg: Any) -> None:
        buf = bytes(msg.pack(self.mav))
        self.mav.seq = (self.mav.seq + 1) % 256
        if self.tcp:
            self.sock.sendall(buf)
        else:
            self.sock.sendto(buf, self.addr)

    def hello(self) -> None:
        self.send(self.mav.heartbeat_encode(R.MAV_TYPE_GCS, R.MAV_AUTOPILOT_INVALID, 0, 0, 0))

    def poll(self, seconds: float) -> list[Any]:
        end = time.monotonic() + seconds
        got: list[Any] = []
        while time.monotonic() < end:
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    got.append(m)
        self.seen += got
        return got

    def wait(self, kind: str, seconds: float = 3.0,
             match: Callable[[Any], bool] | None = None) -> Any | None:  # fmt: skip
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            for m in self.poll(0.05):
                if m.get_type() == kind and (match is None or match(m)):
                    return m
        return None

    def close(self) -> None:
        self.sock.close()


@contextmanager
def sitl_on(url: str) -> Iterator[Sitl]:
    sitl = Sitl(build_autopilot(home_lat_lon=HOME, model="kinematic"), url)
    sitl.start()
    try:
        yield sitl
    finally:
        sitl.stop()


def test_parameter_protocol_over_udp() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}") as sitl:
        gcs = Client(port)
        gcs.hello()
        gcs.send(gcs.mav.param_request_list_encode(1, 1))
        count = sitl.ap.params.count
        values: dict[int, Any] = {}
        end = time.monotonic() + 5.0
        while len(values) < count and time.monotonic() < end:
            for m in gcs.poll(0.05):
                if m.get_type() == "PARAM_VALUE":
                    assert m.param_count == count
                    values[m.param_index] = m
        assert sorted(values) == list(range(count))
        names = {m.param_id: m for m in values.values()}
        assert names["WPNAV_SPEED"].param_type == REAL32
        assert names["FENCE_ENABLE"].param_type == INT8
        # read by name
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"RTL_ALT", -1))
        reply = gcs.wait("PARAM_VALUE", match=lambda m: m.param_id == "RTL_ALT")
        assert reply is not None and reply.param_value == 1500.0
        # set an INT16 with a fraction: stored truncated after AP_Param's 0.01 nudge
        gcs.send(gcs.mav.param_set_encode(1, 1, b"LAND_SPEED", 75.6, INT16))
        echo = gcs.wait("PARAM_VALUE", match=lambda m: m.param_id == "LAND_SPEED")
        assert echo is not None and echo.param_value == 75.0 and echo.param_type == INT16
        assert sitl.ap.params.get("LAND_SPEED") == 75.0
        # an unknown name: no answer
        gcs.send(gcs.mav.param_set_encode(1, 1, b"NOT_A_PARAM", 1.0, REAL32))
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"NOT_A_PARAM", -1))
        assert gcs.wait("PARAM_VALUE", 0.7, lambda m: m.param_id == "NOT_A_PARAM") is None
        gcs.close()


def test_two_udp_ground_stations_both_get_the_streams_and_their_own_answers() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}"):
        a, b = Client(port, sysid=255), Client(port, sysid=254)
        a.hello()
        b.hello()
        beats = {"a": 0, "b": 0}
        end = time.monotonic() + 2.5
        while time.monotonic() < end:
            a.hello()
            b.hello()
            beats["a"] += sum(m.get_type() == "HEARTBEAT" for m in a.poll(0.25))
            beats["b"] += sum(m.get_type() == "HEARTBEAT" for m in b.poll(0.25))
        assert beats["a"] >= 2 and beats["b"] >= 2
        # an answer goes to the ground station that asked, not to the other one
        a.send(a.mav.param_request_read_encode(1, 1, b"WPNAV_RADIUS", -1))
        assert a.wait("PARAM_VALUE", 2.0, lambda m: m.param_id == "WPNAV_RADIUS") is not None
        assert not any(m.get_type() == "PARAM_VALUE" for m in b.poll(0.5) + b.seen)
        # a PARAM_SET echo goes to both (the MAVLink parameter protocol: broadcast)
        b.send(b.mav.param_set_encode(1, 1, b"WPNAV_RADIUS", 300.0, REAL32))
        for gcs in (a, b):
            echo = gcs.wait("PARAM_VALUE", 2.0, lambda m: m.param_value == 300.0)
            assert echo is not None and echo.param_id == "WPNAV_RADIUS"
        a.close()
        b.close()


def test_a_second_tcp_client_is_served() -> None:
    port = _free_port(socket.SOCK_STREAM)
    with sitl_on(f"tcpin:127.0.0.1:{port}") as sitl:
        first = Client(port, tcp=True)
        second = Client(port, tcp=True)
        assert first.wait("HEARTBEAT") is not None
        assert second.wait("HEARTBEAT") is not None
        second.send(second.mav.param_request_read_encode(1, 1, b"SYSID_THISMAV", -1))
        reply = second.wait("PARAM_VALUE", match=lambda m: m.param_id == "SYSID_THISMAV")
        assert reply is not None and reply.param_value == 1.0
        first.close()  # one leaves: the other keeps its link
        time.sleep(0.2)
        second.poll(0.1)
        assert second.wait("HEARTBEAT", 2.5) is not None
        assert len(sitl.link.peers()) == 1
        second.close()


def test_stream_rates_follow_request_data_stream_and_sr0_parameters() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}") as sitl:
        gcs = Client(port)
        gcs.hello()
        gcs.poll(0.3)

        def rate(kind: str, seconds: float = 1.0) -> float:
            gcs.hello()
            gcs.poll(0.2)  # let a change take effect
            return sum(m.get_type() == kind for m in gcs.poll(seconds)) / seconds

        assert rate("ATTITUDE") >= 7.0  # SR0_EXTRA1 = 10 by default
        gcs.send(gcs.mav.request_data_stream_encode(1, 1, R.MAV_DATA_STREAM_EXTRA1, 2, 1))
        assert 1.0 <= rate("ATTITUDE") <= 3.5
        assert sitl.ap.params.get("SR0_EXTRA1") == 2.0
        gcs.send(gcs.mav.request_data_stream_encode(1, 1, R.MAV_DATA_STREAM_ALL, 0, 0))
        quiet = gcs.poll(1.2)
        assert not any(m.get_type() in ("ATTITUDE", "GLOBAL_POSITION_INT", "SYS_STATUS")
                       for m in quiet[3:])  # fmt: skip
        assert any(m.get_type() == "HEARTBEAT" for m in quiet)  # never switched off
        gcs.send(gcs.mav.param_set_encode(1, 1, b"SR0_POSITION", 5.0, INT16))
        assert 3.0 <= rate("GLOBAL_POSITION_INT") <= 7.0
        gcs.close()


def test_telemetry_real_clients_wait_for() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}"):
        gcs = Client(port)
        gcs.hello()
        gps = gcs.wait("GPS_RAW_INT")
        assert gps is not None and gps.fix_type == 3 and gps.satellites_visible >= 6
        assert 0 < gps.eph < 200 and 0 < gps.epv < 300
        ekf = gcs.wait("EKF_STATUS_REPORT")
        assert ekf is not None
        assert ekf.flags & R.EKF_POS_HORIZ_ABS and ekf.flags & R.EKF_PRED_POS_HORIZ_ABS
        assert not ekf.flags & R.EKF_CONST_POS_MODE
        status = gcs.wait("SYS_STATUS")
        assert status is not None
        for bit in (R.MAV_SYS_STATUS_AHRS, R.MAV_SYS_STATUS_GEOFENCE,
                    R.MAV_SYS_STATUS_PREARM_CHECK, R.MAV_SYS_STATUS_SENSOR_GPS):  # fmt: skip
            assert status.onboard_control_sensors_present & bit
        assert status.onboard_control_sensors_health & R.MAV_SYS_STATUS_PREARM_CHECK
        assert not status.onboard_control_sensors_enabled & R.MAV_SYS_STATUS_GEOFENCE
        battery = gcs.wait("BATTERY_STATUS")
        assert battery is not None and battery.battery_remaining == 100
        gcs.send(gcs.mav.command_long_encode(1, 1, 520, 0, 1, 0, 0, 0, 0, 0, 0))
        version = gcs.wait("AUTOPILOT_VERSION")
        assert version is not None and version.flight_sw_version == FLIGHT_SW_VERSION
        assert version.flight_sw_version >> 8 == 0x040507
        assert version.capabilities & R.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        assert version.capabilities & R.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        assert not version.capabilities & R.MAV_PROTOCOL_CAPABILITY_FTP
        assert bytes(version.flight_custom_version).decode().isalnum() and version.uid != 0
        gcs.close()


def test_flying_draws_current_and_fence_enable_shows_in_sys_status() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}") as sitl:
        gcs = Client(port)
        gcs.hello()
        gcs.send(gcs.mav.param_set_encode(1, 1, b"FENCE_ENABLE", 1.0, INT8))
        gcs.send(gcs.mav.set_mode_encode(1, 1, 4))
        gcs.poll(0.3)
        gcs.send(gcs.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        gcs.send(gcs.mav.command_long_encode(1, 1, 22, 0, 0, 0, 0, 0, 0, 0, 10.0))
        assert sitl.ap.params.get("FENCE_ENABLE") == 1.0
        end = time.monotonic() + 6.0
        status = None
        while time.monotonic() < end:
            gcs.hello()
            status = gcs.wait("SYS_STATUS", 1.0)
            if status is not None and status.current_battery > 100:
                break
        assert status is not None and status.current_battery > 100  # > 1 A while flying
        assert status.onboard_control_sensors_enabled & R.MAV_SYS_STATUS_GEOFENCE
        battery = gcs.wait("BATTERY_STATUS", 2.0)
        assert battery is not None and battery.current_battery > 100
        gcs.close()


def test_a_stalled_loop_does_not_replay_a_backlog() -> None:
    port = _free_port(socket.SOCK_DGRAM)
    with sitl_on(f"udpin:127.0.0.1:{port}") as sitl:
        gcs = Client(port)
        gcs.hello()
        assert gcs.wait("GLOBAL_POSITION_INT") is not None
        advance = sitl.ap.model.advance
        stalled = {"done": False}

        def slow_once(dt: float) -> None:
            if not stalled["done"]:
                stalled["done"] = True
                time.sleep(3.0)  # a compile or a swap inside the loop
            advance(dt)

        sitl.ap.model.advance = slow_once  # type: ignore[method-assign]
        gcs.poll(1.5)  # inside the stall
        gcs.hello()
        after = gcs.poll(2.0)  # the end of the stall and 0.5 s after it
        n = sum(m.get_type() == "GLOBAL_POSITION_INT" for m in after)
        # 10 Hz: ~5 after the stall; replaying the 3 s backlog would add ~30 more
        assert n <= 12, f"{n} GLOBAL_POSITION_INT in 2 s: a replayed backlog"
        assert sitl.skipped_s > 2.0


@pytest.mark.parametrize("booting", [True, False])
def test_heartbeat_says_boot_until_ready(booting: bool) -> None:
    ap = build_autopilot(home_lat_lon=HOME, model="kinematic")
    ap.telemetry.booting = booting
    beat = ap.telemetry.heartbeat()
    expected = R.MAV_STATE_BOOT if booting else R.MAV_STATE_STANDBY
    assert beat.system_status == expected
    assert beat.autopilot == R.MAV_AUTOPILOT_ARDUPILOTMEGA and beat.type == R.MAV_TYPE_QUADROTOR


def test_a_udp_peer_that_went_quiet_is_dropped_after_five_seconds() -> None:
    from sim.sitl.link import PEER_TIMEOUT_S, Transport

    port = _free_port(socket.SOCK_DGRAM)
    link = Transport(f"udpin:127.0.0.1:{port}", lambda: _parser())
    gcs = Client(port)
    try:
        gcs.hello()
        got = link.receive(1.0)
        assert [m.get_type() for m, _ in got] == ["HEARTBEAT"]
        peer = got[0][1]
        now = time.monotonic()
        assert link.peers(now) == [peer]
        assert link.peers(now + PEER_TIMEOUT_S + 0.5) == []
        # garbage alone does not make a peer
        other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        other.sendto(b"\x00garbage\xff" * 4, ("127.0.0.1", port))
        link.receive(0.5)
        assert link.peers(now) == [peer]
        other.close()
    finally:
        gcs.close()
        link.close()


def _parser() -> Any:
    mav = mavlink.MAVLink(None, 1, 1)
    mav.robust_parsing = True
    return mav


def test_udpout_sends_to_its_destination_and_to_anyone_who_speaks() -> None:
    listener = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    listener.bind(("127.0.0.1", 0))
    listener.settimeout(2.0)
    port = listener.getsockname()[1]
    mav = _parser()
    with sitl_on(f"udpout:127.0.0.1:{port}"):
        data, sitl_addr = listener.recvfrom(65535)  # the destination gets it unasked
        assert any(m.get_type() == "HEARTBEAT" for m in mav.parse_buffer(data) or [])
        other = Client(sitl_addr[1])  # a second ground station writes to the SITL's port
        other.hello()
        assert other.wait("HEARTBEAT", 2.5) is not None
        other.close()
    listener.close()


def test_tcp_client_mode_connects_to_a_ground_station_server() -> None:
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(3.0)
    port = server.getsockname()[1]
    mav = _parser()
    with sitl_on(f"tcp:127.0.0.1:{port}"):
        conn, _ = server.accept()
        conn.settimeout(2.0)
        kinds: set[str] = set()
        end = time.monotonic() + 2.0
        while "HEARTBEAT" not in kinds and time.monotonic() < end:
            kinds |= {m.get_type() for m in mav.parse_buffer(conn.recv(65535)) or []}
        assert "HEARTBEAT" in kinds
        conn.close()
    server.close()


def test_prearm_health_bit_follows_the_pre_arm_checks_not_the_mode() -> None:
    ap = build_autopilot(home_lat_lon=HOME, model="kinematic")
    prearm = R.MAV_SYS_STATUS_PREARM_CHECK
    assert ap.telemetry.sensor_flags()[2] & prearm
    ap.mode = 6  # RTL: not armable, but that is the arming check, not a pre-arm failure
    assert ap.telemetry.sensor_flags()[2] & prearm
    ap.failure = "crash"
    _, _, health = ap.telemetry.sensor_flags()
    assert not health & prearm and not health & R.MAV_SYS_STATUS_AHRS
