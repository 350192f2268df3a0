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
