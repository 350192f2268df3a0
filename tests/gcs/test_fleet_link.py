"""Several vehicles on one link: our Link talks to one chosen system id; MAVSDK (an independent
MAVLink implementation) sees every vehicle of the multi-vehicle SITL as its own system."""

from __future__ import annotations

import threading
import time

import pytest
from sitl_helpers import HOME, free_udp_port, survey

from gcs.errors import LinkError
from gcs.mavlink.link import Link, download_mission, upload_mission
from gcs.mavlink.params import read_param
from gcs.mavlink.vehicle_commands import command_long
from gcs.mission.items import Mission
from sim.sitl.sitl import Sitl, build_fleet

PADS = [HOME, (HOME[0], HOME[1] + 1e-4)]


def _shifted(mission: Mission, dlon: float) -> Mission:
    from dataclasses import replace

    items = tuple(
        replace(i, lon_deg=i.lon_deg + dlon) if i.has_position else i for i in mission.items
    )
    return replace(mission, items=items, home_lon_deg=mission.home_lon_deg + dlon)


def test_one_socket_two_vehicles_each_link_talks_to_its_own() -> None:
    port = free_udp_port()
    fleet = build_fleet(PADS, model="kinematic")
    with (
        Sitl(fleet, f"udpin:127.0.0.1:{port}", speedup=2.0) as sitl,
        Link(f"udpout:127.0.0.1:{port}") as link,
    ):
        one, two = link.for_system(1), link.for_system(2)
        assert two.wait_vehicle(5.0).system_id == 2
        assert one.wait_vehicle(5.0).system_id == 1
        assert read_param(two, "SYSID_THISMAV").value == 2.0
        assert read_param(one, "SYSID_THISMAV").value == 1.0
        missions = {1: survey(12), 2: _shifted(survey(17), 1e-4)}
        errors: list[BaseException] = []

        def up(view: Link, mission: Mission) -> None:
            try:
                upload_mission(view, mission)  # verified by download, concurrently
            except BaseException as exc:  # reported by the test
                errors.append(exc)

        threads = [threading.Thread(target=up, args=(v, missions[v.system_id]))
                   for v in (one, two)]  # fmt: skip
        for t in threads:
            t.start()
        for t in threads:
            t.join(60.0)
        assert not errors, errors
        assert len(sitl.fleet[0].server.lists[0]) == 12 + 1  # home + items
        assert len(sitl.fleet[1].server.lists[0]) == 17 + 1
        back = download_mission(two, fence_and_rally=False)
        assert len(back.items) == 17
        assert back.items[2].lon_deg == pytest.approx(missions[2].items[2].lon_deg, abs=1e-6)
        # a command for vehicle 2 is acknowledged by vehicle 2 and arms it only
        assert command_long(two, 176, 1.0, 4.0) == 0
        assert command_long(two, 400, 1.0) == 0
        end = time.monotonic() + 3.0
        while time.monotonic() < end and not sitl.fleet[1].model.armed:
            two.recv(0.1)
        assert sitl.fleet[1].model.armed and not sitl.fleet[0].model.armed
        # every message a view returns comes from its vehicle
        got = [one.recv(0.2) for _ in range(30)]
        assert {m.get_srcSystem() for m in got if m is not None} == {1}


def test_link_for_a_system_nobody_has_says_which() -> None:
    port = free_udp_port()
    fleet = build_fleet(PADS, model="kinematic")
    with (
        Sitl(fleet, f"udpin:127.0.0.1:{port}"),
        Link(f"udpout:127.0.0.1:{port}") as link,
        pytest.raises(LinkError, match="vehicle 7"),
    ):
        link.for_system(7).wait_vehicle(1.5, identify=False)


def test_link_with_system_id_ignores_the_other_vehicles() -> None:
    port = free_udp_port()
    fleet = build_fleet(PADS, model="kinematic")
    with (
        Sitl(fleet, f"udpin:127.0.0.1:{port}"),
        Link(f"udpout:127.0.0.1:{port}", system_id=2) as link,
    ):
        assert link.wait_vehicle(5.0).system_id == 2
        got = [link.recv(0.2) for _ in range(20)]
        assert {m.get_srcSystem() for m in got if m is not None} == {2}


def test_mavsdk_sees_two_systems_and_flies_the_second() -> None:
    """MAVSDK discovers both vehicles on one UDP port; it uploads to and arms system 2 only."""
    pytest.importorskip("mavsdk")
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action.action import Action
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw

    port = free_udp_port()
    fleet = build_fleet(PADS, model="kinematic")
    with Sitl(fleet, f"udpout:127.0.0.1:{port}", speedup=2.0) as sitl:
        gcs = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        try:
            assert int(gcs.add_any_connection(f"udpin://127.0.0.1:{port}")) == 0
            end = time.monotonic() + 10.0
            while time.monotonic() < end and gcs.system_count() < 2:
                time.sleep(0.1)
            systems = {s.get_system_id(): s for s in gcs.get_systems()}
            assert set(systems) == {1, 2}
            assert all(s.has_autopilot() for s in systems.values())
            raw = MissionRaw(systems[2])
            plan_home = raw.download_mission()  # ArduPilot: the home item only
            assert len(plan_home) == 1
            Action(systems[2]).arm()
            end = time.monotonic() + 3.0
            while time.monotonic() < end and not sitl.fleet[1].model.armed:
                time.sleep(0.05)
            assert sitl.fleet[1].model.armed and not sitl.fleet[0].model.armed
        finally:
            gcs.destroy()


def test_shared_link_hands_each_view_its_own_system_in_order_across_threads() -> None:
    """No vehicle: the socket is replaced by a stream of messages from systems 1, 2 and a
    GCS (255). Two threads reading views 1 and 2 get exactly their system's messages, in
    order; the other system's and the GCS's never reach them; a message of system 2 lost
    shows in system 2's link quality only."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink2

    packers = {s: mavlink2.MAVLink(None, s, 1) for s in (1, 2, 255)}
    stream = []
    for n in range(300):
        src = (1, 2, 255)[n % 3]
        raw = packers[src].system_time_encode(n, n).pack(packers[src])
        packers[src].seq = (packers[src].seq + 1) % 256  # as MAVLink.send counts
        if n == 4:  # a message of system 2 lost on the way: a gap in its sequence numbers
            continue
        stream.append(packers[src].parse_char(raw))  # a parsed message with its header
    feed = iter(stream)
    lock = threading.Lock()
    with Link(f"udpout:127.0.0.1:{free_udp_port()}") as link:

        def fake_raw(timeout_s: float):  # type: ignore[no-untyped-def]
            with lock:
                return next(feed, None)

        link._recv_raw = fake_raw  # type: ignore[method-assign]
        views = {s: link.for_system(s) for s in (1, 2)}
        for view in views.values():
            view._recv_raw = fake_raw  # type: ignore[method-assign]
        got: dict[int, list[tuple[int, int]]] = {1: [], 2: []}

        def read(s: int) -> None:
            while (msg := views[s].recv(0.3)) is not None:
                got[s].append((msg.get_srcSystem(), int(msg.time_boot_ms)))

        threads = [threading.Thread(target=read, args=(s,)) for s in (1, 2)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(10.0)
        assert views[1].link_quality_pct() == 100.0
        assert views[2].link_quality_pct() == pytest.approx(99.0)  # 99 of 100, per vehicle
    assert [src for src, _ in got[1]] == [1] * 100
    assert [n for _, n in got[1]] == list(range(0, 300, 3))
    assert [n for _, n in got[2]] == [n for n in range(1, 300, 3) if n != 4]


def test_gcs_sim_vehicle_homes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """`gcs sim` pads: --home repeated, --plan files' homes, or --vehicles K spaced eastwards."""
    from argparse import Namespace

    from gcs.commands.sim import vehicle_homes
    from gcs.errors import GcsError
    from gcs.mission.files import write_plan
    from planner.geo import GeoOrigin, geodetic_to_enu

    def ns(**kw):  # type: ignore[no-untyped-def]
        return Namespace(**{"home": [], "plan": [], "vehicles": None, "spacing": 5.0, **kw})

    assert vehicle_homes(ns(home=["45,7.6", "45.001,7.6"])) == [(45.0, 7.6), (45.001, 7.6)]
    plan = write_plan(_shifted(survey(6), 2e-4), tmp_path / "m-2.plan")
    assert vehicle_homes(ns(home=["45,7.6"], plan=[str(plan)])) == [
        (45.0, 7.6), (HOME[0], HOME[1] + 2e-4)
    ]  # fmt: skip
    three = vehicle_homes(ns(home=["45,7.6"], vehicles=3, spacing=6.0))
    origin = GeoOrigin(lat_deg=45.0, lon_deg=7.6, alt_m=0.0)
    east = [float(geodetic_to_enu(origin, lat, lon, 0.0)[0]) for lat, lon in three]
    assert east == pytest.approx([0.0, 6.0, 12.0], abs=0.01)
    with pytest.raises(GcsError, match="--vehicles 1 but 2 homes"):
        vehicle_homes(ns(home=["45,7.6", "45.001,7.6"], vehicles=1))
    with pytest.raises(GcsError, match="--home"):
        vehicle_homes(ns())


def test_gcs_sim_with_two_vehicles_answers_as_two_systems() -> None:
    """`gcs sim --vehicles 2` as a user runs it: one port, heartbeats from systems 1 and 2."""
    import subprocess
    import sys

    port = free_udp_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs.cli", "sim", "--home", "45.0,7.6", "--vehicles", "2",
         "--model", "kinematic", "--connect", f"udpin:127.0.0.1:{port}", "--duration", "20"],
        stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
    )  # fmt: skip
    try:
        with Link(f"udpout:127.0.0.1:{port}") as link:
            seen = {v.wait_vehicle(15.0, identify=False).system_id
                    for v in (link.for_system(1), link.for_system(2))}  # fmt: skip
        assert seen == {1, 2}
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=10)
    assert "SITL vehicle 2/2 at 45.0000000,7.6000634" in err and err.rstrip().endswith("ready")
