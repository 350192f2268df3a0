"""Several vehicles in one SITL: routing by target_system, one link, one clock, K system ids."""

from __future__ import annotations

import socket
import time
from types import SimpleNamespace

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from sim.sitl.routing import recipients
from sim.sitl.sitl import Sitl, build_autopilot, build_fleet

HOME = (45.0, 7.6)
GCS = mavlink2.MAVLink(None, 255, 190)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_routing_follows_target_system() -> None:
    sysids = [1, 2, 3]
    assert recipients(SimpleNamespace(), sysids) == [0, 1, 2]  # no target field: everyone
    assert recipients(SimpleNamespace(target_system=0), sysids) == [0, 1, 2]  # broadcast
    assert recipients(SimpleNamespace(target_system=2, target_component=1), sysids) == [1]
    assert recipients(SimpleNamespace(target_system=2, target_component=190), sysids) == [1]
    assert recipients(SimpleNamespace(target_system=7), sysids) == []  # nobody here


def test_routing_of_real_messages() -> None:
    mav = mavlink2.MAVLink(None, 255, 190)
    sysids = [1, 2]
    assert recipients(mav.heartbeat_encode(6, 8, 0, 0, 0), sysids) == [0, 1]
    assert recipients(mav.command_long_encode(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0), sysids) == [1]
    assert recipients(mav.param_request_list_encode(0, 0), sysids) == [0, 1]
    assert recipients(mav.mission_request_list_encode(1, 1, 0), sysids) == [0]


def test_fleet_needs_distinct_system_ids() -> None:
    a = build_autopilot(home_lat_lon=HOME, model="kinematic")
    b = build_autopilot(home_lat_lon=HOME, model="kinematic")
    with pytest.raises(ValueError, match="system id"):
        Sitl([a, b], f"udpin:127.0.0.1:{free_udp_port()}")


def _wait(conn, kind: str, timeout_s: float, **fields: int):  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        msg = conn.recv_match(type=kind, blocking=True, timeout=0.2)
        if msg is not None and all(getattr(msg, k) == v for k, v in fields.items()):
            return msg
    return None


def test_three_vehicles_on_one_udp_port_seen_by_pymavlink() -> None:
    """An independent peer (pymavlink's mavutil) sees three systems on one port; a command
    for system 2 arms system 2 only; a broadcast PARAM_REQUEST_READ is answered by each."""
    homes = [HOME, (HOME[0] + 1e-4, HOME[1]), (HOME[0] + 2e-4, HOME[1])]
    fleet = build_fleet(homes, model="kinematic")
    port = free_udp_port()
    with Sitl(fleet, f"udpin:127.0.0.1:{port}", speedup=5.0) as sitl:
        conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=250, dialect="ardupilotmega"
        )
        try:
            seen: dict[int, int] = {}
            end = time.monotonic() + 10.0
            while len(seen) < 3 and time.monotonic() < end:
                conn.mav.heartbeat_send(6, 8, 0, 0, 0)
                msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
                if msg is not None:
                    seen[msg.get_srcSystem()] = msg.get_srcComponent()
            assert seen == {1: 1, 2: 1, 3: 1}
            # SYSID_THISMAV per vehicle, asked of everyone at once
            conn.mav.param_request_read_send(0, 0, b"SYSID_THISMAV", -1)
            values: dict[int, float] = {}
            end = time.monotonic() + 5.0
            while len(values) < 3 and time.monotonic() < end:
                msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.3)
                if msg is not None and msg.param_id == "SYSID_THISMAV":
                    values[msg.get_srcSystem()] = msg.param_value
            assert values == {1: 1.0, 2: 2.0, 3: 3.0}
            # GUIDED then arm, addressed to system 2 only
            conn.mav.command_long_send(2, 1, 176, 0, 1, 4, 0, 0, 0, 0, 0)
            ack = _wait(conn, "COMMAND_ACK", 3.0, command=176)
            assert ack is not None and ack.get_srcSystem() == 2 and ack.result == 0
            conn.mav.command_long_send(2, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
            ack = _wait(conn, "COMMAND_ACK", 3.0, command=400)
            assert ack is not None and ack.get_srcSystem() == 2 and ack.result == 0
            armed: dict[int, bool] = {}
            end = time.monotonic() + 5.0
            while len(armed) < 3 and time.monotonic() < end:
                msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3)
                if msg is not None and msg.get_srcSystem() in (1, 2, 3):
                    armed[msg.get_srcSystem()] = bool(msg.base_mode & 128)
            assert armed == {1: False, 2: True, 3: False}
            assert [ap.model.armed for ap in sitl.fleet] == [False, True, False]
            # one world clock: every vehicle has flown the same simulated time
            times = [ap.t_s for ap in sitl.fleet]
            assert max(times) - min(times) < 1e-9 and times[0] > 0.5
            # each vehicle at its own pad: positions reported differ by ~11 m northwards
            pos: dict[int, float] = {}
            end = time.monotonic() + 5.0
            while len(pos) < 3 and time.monotonic() < end:
                msg = conn.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.3)
                if msg is not None:
                    pos[msg.get_srcSystem()] = msg.lat * 1e-7
            assert pos[2] - pos[1] == pytest.approx(1e-4, abs=1e-6)
            assert pos[3] - pos[1] == pytest.approx(2e-4, abs=1e-6)
        finally:
            conn.close()


def test_a_nav_delay_before_takeoff_on_the_ground_ends_in_the_disarm_delay() -> None:
    """Why gcs starts the drones of a fleet at their delays itself: a NAV_DELAY before the
    takeoff is accepted on the ground (AP_Mission::is_takeoff_next skips it), but the armed,
    landed copter then idles and Copter::auto_disarm_check disarms it after DISARM_DELAY
    (10 s) long before a 30 s delay ends. With DISARM_DELAY 0 the delayed takeoff happens."""
    from test_sitl import NAN, Harness

    def run(disarm_delay_s: float) -> Harness:
        h = Harness()
        if disarm_delay_s != 10.0:
            h.send(GCS.param_set_encode(1, 1, b"DISARM_DELAY", disarm_delay_s, 4))
        h.upload([(93, 2, 30.0, 0.0, NAN, NAN, NAN), (22, 3, 0.0, 0.0, NAN, NAN, 5.0),
                  (20, 2, 0.0, 0.0, NAN, NAN, NAN)])  # fmt: skip
        assert h.command(176, 1.0, 4.0) == 0  # GUIDED
        assert h.command(400, 1.0) == 0  # arm
        assert h.command(300, 0.0, 0.0) == 0  # MISSION_START: AUTO
        return h

    h = run(10.0)
    h.fly(25.0)
    assert not h.ap.model.armed and h.ap.model.landed
    assert any("disarm delay" in m.text for m in h.of_type("STATUSTEXT"))
    h = run(0.0)
    h.fly(29.0)
    assert h.ap.model.armed and h.ap.model.landed  # still waiting out the delay
    h.fly(8.0)
    assert not h.ap.model.landed and h.ap.model.pos_enu[2] > 2.0  # then it took off

