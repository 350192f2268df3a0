"""`gcs fly` against the `gcs sim` SITL over real UDP: pre-flight checks, a flight to the end,
refusals, a stop mid-mission. What was sprayed is checked from the SITL's own sprayer log
(Autopilot.spray_log), not only from what the ground station reports."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil
from sitl_helpers import HOME, free_udp_port, running_sitl

from gcs.cli import main
from gcs.mavlink.flight import FlightMonitor, FlightStatus, fly, plants_of, preflight
from gcs.mavlink.flight_report import flight_report, read_flight_report, write_flight_report
from gcs.mavlink.link import Link, upload
from gcs.mission.build import MissionLeg, build_mission
from gcs.mission.files import read_plan, write_plan
from gcs.mission.items import Mission
from planner.geo import GeoOrigin, geodetic_to_enu

ORIGIN = GeoOrigin(lat_deg=HOME[0], lon_deg=HOME[1], alt_m=0.0)
SPEEDUP = 20.0


def spray_mission(n: int = 4, *, shift_m: float = 0.0) -> Mission:
    legs = [
        MissionLeg(
            path_enu=[[10.0 * (k + 1) - 5.0, 8.0, 5.0]] if k % 2 else [],
            target_enu=[10.0 * (k + 1) + shift_m, 5.0 * (k % 2), 3.0],
            target_id=f"vine-{k + 1}", hover_s=2.0, litres=0.1,
        )
        for k in range(n)
    ]  # fmt: skip
    return build_mission(
        origin=ORIGIN, home_ground_amsl_m=0.0, legs=legs, takeoff_alt_m=5.0, speed_m_s=4.0
    )


def sprays_per_plant(spray_log: list[Any], mission: Mission) -> dict[str, int]:
    """Spray-on events of the SITL's log matched to the nearest plant (within 3 m)."""
    plants = plants_of(mission)
    counts = {p.target_id: 0 for p in plants}
    for event in spray_log:
        if not event.on:
            continue
        here = geodetic_to_enu(ORIGIN, event.lat_deg, event.lon_deg, 0.0)
        dist, name = min(
            (math.dist(here[:2], geodetic_to_enu(ORIGIN, p.lat_deg, p.lon_deg, 0.0)[:2]),
             p.target_id)
            for p in plants
        )  # fmt: skip
        assert dist < 3.0, f"a spray {dist:.1f} m from the nearest plant"
        assert event.pumping
        counts[name] += 1
    return counts


def test_plan_file_keeps_the_plant_of_each_spray_item(tmp_path: Path) -> None:
    mission = spray_mission()
    path = write_plan(mission, tmp_path / "m.plan")
    back = read_plan(path)
    assert [t.target_id for t in back.spray_targets] == ["vine-1", "vine-2", "vine-3", "vine-4"]
    assert [p.target_id for p in plants_of(back)] == ["vine-1", "vine-2", "vine-3", "vine-4"]
    doc = json.loads(path.read_text())
    tagged = [i for i in doc["mission"]["items"] if "sprayTarget" in i]
    assert [i["command"] for i in tagged] == [216] * 4 and tagged[0]["params"][0] == 1


def test_fly_the_mission_to_the_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    mission = spray_mission()
    plan = write_plan(mission, tmp_path / "m.plan")
    report = tmp_path / "flight.json"
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        rc = main(["fly", str(plan), "--connect", url, "--yes", "--report", str(report)])
        spray_log = list(sitl.ap.spray_log)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "pre-flight checks passed" in out and "mission completed: 4/4 plants sprayed" in out
    assert "sprayed 4/4" in out  # the status line
    doc = json.loads(report.read_text())
    assert doc["completed"] is True and doc["end"] == "complete"
    assert [s["id"] for s in doc["sprayed"]] == ["vine-1", "vine-2", "vine-3", "vine-4"]
    assert doc["unsprayed"] == [] and doc["stopped_at_item"] is None
    times = [s["t_s"] for s in doc["sprayed"]]
    assert times == sorted(times) and len(set(times)) == 4
    assert doc["items_reached"][-1] == len(mission.items)  # the RTL item (home at seq 0)
    assert 20.0 < doc["flight_time_s"] < 200.0
    assert doc["battery_used_pct"] > 0.0
    assert doc["landed_at"] is not None
    assert abs(doc["landed_at"]["lat_deg"] - HOME[0]) < 2e-5
    assert sprays_per_plant(spray_log, mission) == {f"vine-{k}": 1 for k in range(1, 5)}
    log = mavutil.mavlink_connection(doc["tlog"])
    kinds: set[str] = set()
    while (msg := log.recv_match()) is not None:
        kinds.add(msg.get_type())
    assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_ITEM_REACHED"} <= kinds


def test_fly_refuses_when_the_vehicle_holds_another_mission(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = write_plan(spray_mission(shift_m=2.0), tmp_path / "m.plan")
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, spray_mission())
        rc = main(["fly", str(plan), "--connect", url, "--yes"])
        armed = sitl.ap.model.armed
    captured = capsys.readouterr()
    assert rc == 2 and not armed
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "pre-flight checks failed" in lines[0] and "not this file's" in lines[0]


def test_fly_without_a_vehicle_says_so_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = write_plan(spray_mission(), tmp_path / "m.plan")
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    rc = main(["fly", str(plan), "--connect", url, "--yes", "--timeout", "1"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "no vehicle heartbeat" in lines[0]


def test_a_refill_mission_needs_mis_options(tmp_path: Path) -> None:
    """A plan that lands to refill is refused before arming when MIS_OPTIONS lacks bit 2."""
    legs = [
        MissionLeg(
            path_enu=[], target_enu=[10.0, 0.0, 3.0], target_id="a", hover_s=1.0, refill_after=True
        ),
        MissionLeg(path_enu=[], target_enu=[20.0, 0.0, 3.0], target_id="b", hover_s=1.0),
    ]
    mission = build_mission(origin=ORIGIN, home_ground_amsl_m=0.0, legs=legs,
                            takeoff_alt_m=5.0, speed_m_s=4.0)  # fmt: skip
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission, set_params=True)
        sitl.ap.params.set_internal("MIS_OPTIONS", 0.0)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            with pytest.raises(Exception, match="MIS_OPTIONS"):
                preflight(link, mission)


def stop_after(plants: int) -> Any:
    """A hook that asks for RTL once `plants` plants are sprayed."""
    asked: list[str] = []

    def hook(status: FlightStatus) -> str | None:
        if status.sprayed >= plants and not asked:
            asked.append("rtl")
            return "rtl"
        return None

    return hook


def test_a_stop_mid_mission_is_reported(tmp_path: Path) -> None:
    mission = spray_mission()
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            monitor = preflight(link, mission)
            assert isinstance(monitor, FlightMonitor)
            outcome = fly(link, monitor, hook=stop_after(2), status_every_s=0.02)
        spray_log = list(sitl.ap.spray_log)
        mode = sitl.ap.mode
    assert not outcome.completed and outcome.end == "landed" and outcome.actions == ("rtl",)
    assert mode == 6  # RTL, landed and disarmed at home
    assert [r.target_id for r in outcome.sprayed] == ["vine-1", "vine-2"]
    counts = sprays_per_plant(spray_log, mission)
    assert counts == {"vine-1": 1, "vine-2": 1, "vine-3": 0, "vine-4": 0}
    report = flight_report(outcome, mission_path=tmp_path / "m.plan", tlog_path=None,
                           seq_offset=1)  # fmt: skip
    assert report["unsprayed"] == ["vine-3", "vine-4"]
    # the RTL came after plant 2's hover, before plant 3's spray: the mission stood at an item
    # between them (1-based .plan numbering)
    plant2, plant3 = plants_of(mission)[1:3]
    assert plant2.hold_seq <= report["stopped_at_item"] <= plant3.on_index + 1
    path = write_flight_report(report, tmp_path / "flight.json")
    assert read_flight_report(path)["field_sprayed"] == ["vine-1", "vine-2"]


def test_resume_sprays_every_plant_exactly_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Stop after 2 of 5 plants (RTL), `gcs fly --resume`: the SITL's own sprayer log shows
    each plant sprayed once across both flights, and the second report says the field is done."""
    mission = spray_mission(5)
    plan = write_plan(mission, tmp_path / "m.plan")
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            outcome = fly(link, preflight(link, mission), hook=stop_after(2),
                          status_every_s=0.02)  # fmt: skip
        assert [r.target_id for r in outcome.sprayed] == ["vine-1", "vine-2"]
        first = write_flight_report(
            flight_report(outcome, mission_path=plan, tlog_path=None, seq_offset=1),
            tmp_path / "flight.json",
        )
        after_first = len(sitl.ap.spray_log)
        rc = main(["fly", "--resume", str(first), "--connect", url, "--yes"])
        spray_log = list(sitl.ap.spray_log)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert "resuming at vine-3: 3 plants left" in out
    assert after_first == 4  # two plants, on and off each
    assert sprays_per_plant(spray_log, mission) == {f"vine-{k}": 1 for k in range(1, 6)}
    second = json.loads((tmp_path / "flight-resumed.json").read_text())
    assert second["completed"] is True
    assert [s["id"] for s in second["sprayed"]] == ["vine-3", "vine-4", "vine-5"]
    assert second["field_sprayed"] == [f"vine-{k}" for k in range(1, 6)]
    assert second["resumed_from"] == str(first)
    resumed = read_plan(tmp_path / "flight-resumed.plan")
    assert [t.target_id for t in resumed.spray_targets] == ["vine-3", "vine-4", "vine-5"]
    assert resumed.items[0].command == 22  # a fresh take-off


def test_ctrl_c_pause_then_continue_completes(tmp_path: Path) -> None:
    """Ctrl-C during the flight (a KeyboardInterrupt in the loop) asks; "pause" holds the
    vehicle in BRAKE, "continue" goes back to AUTO and the mission finishes from where it was."""
    mission = spray_mission(3)
    port = free_udp_port()
    modes: list[str] = []
    braked: list[int] = []  # plants sprayed at each status seen in BRAKE
    state: dict[str, float] = {}

    def hook(status: FlightStatus) -> str | None:
        modes.append(status.mode)
        if status.mode == "BRAKE":
            braked.append(status.sprayed)
        if status.sprayed >= 1 and "paused" not in state:
            state["paused"] = status.flight_time_s
            raise KeyboardInterrupt
        held_s = status.flight_time_s - state.get("paused", math.inf)
        if status.mode == "BRAKE" and "went_on" not in state and held_s > 5.0:
            state["went_on"] = status.flight_time_s
            return "continue"
        return None

    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            outcome = fly(link, preflight(link, mission), hook=hook,
                          on_interrupt=lambda _status: "pause", status_every_s=0.05)  # fmt: skip
        spray_log = list(sitl.ap.spray_log)
    assert outcome.actions == ("pause", "continue")
    assert "BRAKE" in modes and modes[-1] == "AUTO"
    assert len(braked) >= 3 and set(braked) == {1}  # held: no plant sprayed while paused
    assert outcome.completed and outcome.end == "complete"
    assert sprays_per_plant(spray_log, mission) == {"vine-1": 1, "vine-2": 1, "vine-3": 1}


def test_monitor_counts_a_plant_whose_reached_message_was_lost() -> None:
    """MISSION_ITEM_REACHED is sent once; MISSION_CURRENT moving past the hover in AUTO also
    means the plant was sprayed (and only once)."""
    mission = spray_mission(2)
    monitor = FlightMonitor(mission, firmware="ardupilot")
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    plants = plants_of(mission)

    def feed(msg: Any) -> None:
        msg.pack(mav)
        monitor.feed(msg, 0.0)

    feed(mav.heartbeat_encode(2, 3, 128 | 1, 3, 4))  # armed, AUTO
    feed(mav.mission_current_encode(plants[0].hold_seq))
    assert monitor.status(0.0).sprayed == 0
    feed(mav.mission_current_encode(plants[0].hold_seq + 1))
    feed(mav.mission_item_reached_encode(plants[0].hold_seq))
    assert [r.target_id for r in monitor.sprayed] == ["vine-1"]
    status = monitor.status(0.0)
    assert (status.sprayed, status.plants_total, status.litres_to_spray_l) == (1, 2, 0.1)
    assert "sprayed 1/2" in status.line() and "AUTO" in status.line()


def test_a_sprayer_that_would_not_pump_while_hovering_is_refused() -> None:
    """ArduPilot's default SPRAY_SPEED_MIN (100 cm/s) keeps AC_Sprayer's pump off in a hover:
    the plants would get nothing, so fly refuses before arming and says what to set."""
    mission = spray_mission(2)
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        sitl.ap.params.set_internal("SPRAY_SPEED_MIN", 100.0)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            with pytest.raises(Exception, match="SPRAY_SPEED_MIN is 100 cm/s") as refused:
                preflight(link, mission)
        assert not sitl.ap.model.armed
    assert "set SPRAY_SPEED_MIN 0" in str(refused.value)


def test_a_hover_cut_short_is_reported_partly_sprayed() -> None:
    """RTL during plant 2's hover: the pump had started (the SITL's log has its spray-on), the
    hover did not finish, so plant 2 is not sprayed but partly sprayed in the report."""
    mission = spray_mission(3)
    plants = plants_of(mission)
    port = free_udp_port()
    asked: list[int] = []

    def hook(status: FlightStatus) -> str | None:
        if status.item == plants[1].hold_seq and not asked:  # hovering over plant 2
            asked.append(status.item)
            return "rtl"
        return None

    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=10.0) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        with Link(url) as link:
            link.wait_vehicle(10.0)
            outcome = fly(link, preflight(link, mission), hook=hook, status_every_s=0.02)
        spray_log = list(sitl.ap.spray_log)
    assert asked and not outcome.completed
    assert [r.target_id for r in outcome.sprayed] == ["vine-1"]
    assert outcome.partly_sprayed == ("vine-2",)
    assert sprays_per_plant(spray_log, mission) == {"vine-1": 1, "vine-2": 1, "vine-3": 0}


def test_a_silent_vehicle_ends_the_flight_as_link_lost() -> None:
    mission = spray_mission(2)
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)

        def hook(status: FlightStatus) -> str | None:
            if status.armed and status.height_m is not None and status.height_m > 2.0:
                sitl.stop()  # the radio goes quiet
            return None

        with Link(url) as link:
            link.wait_vehicle(10.0)
            outcome = fly(link, preflight(link, mission), hook=hook, status_every_s=0.05,
                          link_lost_s=1.0)  # fmt: skip
    assert outcome.end == "link_lost" and not outcome.completed
    assert outcome.stopped_at_item is not None


def test_without_yes_and_without_a_terminal_nothing_is_armed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    mission = spray_mission(2)
    plan = write_plan(mission, tmp_path / "m.plan")
    monkeypatch.setattr("sys.stdin.isatty", lambda: False)
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        rc = main(["fly", str(plan), "--connect", url])
        armed = sitl.ap.model.armed
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and not armed and len(err) == 1 and "give --yes" in err[0]


def test_ctrl_c_question(monkeypatch: pytest.MonkeyPatch) -> None:
    """The Ctrl-C question: r/p/c, anything else asks again, end of input means RTL."""
    from gcs.commands import fly as fly_command

    class QuietLink:
        beats = 0

        def heartbeat(self) -> None:
            QuietLink.beats += 1

    class NoScreen:
        def pause(self) -> None: ...
        def resume(self) -> None: ...

    status = FlightMonitor(spray_mission(2), firmware="ardupilot").status(0.0)
    answers = iter(["what", "p"])
    monkeypatch.setattr("builtins.input", lambda _prompt: next(answers))
    assert fly_command._ask(QuietLink(), NoScreen(), status) == "pause"  # type: ignore[arg-type]

    def eof(_prompt: str) -> str:
        raise EOFError

    monkeypatch.setattr("builtins.input", eof)
    assert fly_command._ask(QuietLink(), NoScreen(), status) == "rtl"  # type: ignore[arg-type]
    for text, action in (("c", "continue"), ("R", "rtl"), ("", None)):
        monkeypatch.setattr("builtins.input", lambda _prompt, t=text: t)
        assert fly_command._ask(QuietLink(), NoScreen(), status) == action  # type: ignore[arg-type]


def test_sprayer_disabled_the_vehicle_sprays_nothing_whatever_the_gcs_believes() -> None:
    """SPRAY_ENABLE 0: pre-flight refuses; flown anyway (the checks bypassed), the mission
    completes and the ground station counts the plants, but the SITL's own sprayer log shows
    the pump never ran (AC_Sprayer::run ignores DO_SPRAYER while disabled)."""
    mission = spray_mission(2)
    port = free_udp_port()
    with running_sitl(f"udpin:127.0.0.1:{port}", speedup=SPEEDUP) as sitl:
        url = f"udpout:127.0.0.1:{port}"
        upload(url, mission)
        sitl.ap.params.set_internal("SPRAY_ENABLE", 0.0)
        with Link(url) as link:
            vehicle = link.wait_vehicle(10.0)
            with pytest.raises(Exception, match="SPRAY_ENABLE is 0"):
                preflight(link, mission)
            monitor = FlightMonitor(mission, firmware=vehicle.firmware)
            outcome = fly(link, monitor, status_every_s=0.05)
        spray_log = list(sitl.ap.spray_log)
    assert outcome.completed and len(outcome.sprayed) == 2  # what the ground station believes
    assert spray_log and not any(e.on or e.pumping for e in spray_log)  # what the vehicle did
