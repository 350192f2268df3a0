"""QGC .plan and WPL 110 files: real samples, round trips, bad input, atomic writes, MAVSDK."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.errors import MissionFileError
from gcs.mission.files import (
    plan_to_json,
    read_mission,
    read_plan,
    read_plan_text,
    read_wpl,
    read_wpl_text,
    wpl_to_text,
    write_mission,
    write_plan,
    write_wpl,
)
from gcs.mission.items import NEEDS_POSITION, MavCmd, MavFrame, Mission, MissionItem, spray_items

DATA = Path(__file__).resolve().parents[1] / "data"
SHARED = Path(__file__).resolve().parents[2].parent / "shared" / "data"
PLANS = sorted(DATA.glob("*.plan"))
WPL_QGC = DATA / "qgc_MissionPlanner.waypoints.txt"
ARDUPILOT_WPL = [
    "ardupilot_CANGPSCopterMission_copter_mission.txt",
    "ardupilot_TerrainDBPreArm_terrain_wp.txt",
    "ardupilot_copter_terrain_mission.txt",
]
FIELDS = (
    "command",
    "frame",
    "param1",
    "param2",
    "param3",
    "param4",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "autocontinue",
)


def same_item(a: MissionItem, b: MissionItem) -> bool:
    """Exact equality with NaN == NaN."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        if isinstance(x, float) and math.isnan(x) and math.isnan(y):
            continue
        if x != y:
            return False
    return True


def same_mission(a: Mission, b: Mission) -> bool:
    groups = ((a.items, b.items), (a.fence, b.fence), (a.rally, b.rally))
    if any(len(x) != len(y) for x, y in groups):
        return False
    if not all(same_item(i, j) for x, y in groups for i, j in zip(x, y, strict=True)):
        return False
    meta = (
        "home_lat_deg",
        "home_lon_deg",
        "home_alt_m",
        "firmware",
        "vehicle_type",
        "cruise_speed_m_s",
        "hover_speed_m_s",
    )
    return all(getattr(a, k) == getattr(b, k) for k in meta)


def spray_mission(firmware: str = "ardupilot") -> Mission:
    """A small mission like the planner's: frames 3, 0 and 10, DO items, NaN params, a fence."""
    items = (
        MissionItem.takeoff(12.0, lat_deg=44.6, lon_deg=7.9),
        MissionItem.change_speed(4.0),
        MissionItem.waypoint(44.60012, 7.90031, 9.5),
        *spray_items("sprayer", True),
        MissionItem.waypoint(44.60012, 7.90031, 9.5, hold_s=4.0),
        *spray_items("sprayer", False),
        MissionItem.waypoint(44.6002, 7.9001, 310.25, frame=MavFrame.GLOBAL),
        MissionItem.waypoint(44.6003, 7.9002, 6.0, frame=MavFrame.GLOBAL_TERRAIN_ALT),
        *spray_items("servo", True),
        MissionItem.loiter_time(15.0, 44.6001, 7.9, 8.0),
        MissionItem.land(44.6, 7.9, 0.0),
        MissionItem.return_to_launch(),
    )
    vertices = ((44.59, 7.89), (44.59, 7.91), (44.61, 7.91), (44.61, 7.89))
    polygon = [
        MissionItem(
            command=MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION,
            frame=MavFrame.GLOBAL,
            param1=4.0,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=0.0,
        )
        for lat, lon in vertices
    ]
    circle = MissionItem(
        command=MavCmd.NAV_FENCE_CIRCLE_EXCLUSION,
        frame=MavFrame.GLOBAL,
        param1=7.5,
        lat_deg=44.6005,
        lon_deg=7.9005,
        alt_m=0.0,
    )
    fence = (*polygon, circle)
    rally = (
        MissionItem(command=MavCmd.NAV_RALLY_POINT, lat_deg=44.6007, lon_deg=7.9003, alt_m=15.0),
    )
    return Mission(
        items=items,
        home_lat_deg=44.6,
        home_lon_deg=7.9,
        home_alt_m=300.75,
        firmware=firmware,
        cruise_speed_m_s=4.0,
        hover_speed_m_s=3.0,
        fence=fence,
        rally=rally,
    )


# -- the real samples -------------------------------------------------------------------------
@pytest.mark.parametrize("path", PLANS, ids=lambda p: p.name)
def test_every_plan_sample_reads_and_round_trips(path: Path, tmp_path: Path) -> None:
    mission = read_plan(path)
    raw = json.loads(path.read_text())
    simple = [i for i in raw["mission"]["items"] if i["type"] == "SimpleItem"]
    assert len(mission.items) >= len(simple) > 0
    assert mission.home_lat_deg == raw["mission"]["plannedHomePosition"][0]
    out = write_plan(mission, tmp_path / "copy.plan")
    assert same_mission(read_plan(out), mission)


def test_terrain_test_plan_content() -> None:
    mission = read_plan(DATA / "qgc_TerrainTest-ArduCopter.plan")
    assert mission.firmware == "ardupilot"
    assert [i.command for i in mission.items] == [22, 16, 178, 16, 201, 16, 19, 16, 82, 16, 21]
    assert {i.frame for i in mission.items} == {0, 2, 3, 10}
    assert math.isnan(mission.items[0].param4)  # null -> NaN
    assert math.isnan(mission.items[5].alt_m)  # AltitudeMode 3, never computed
    assert mission.items[6].param1 == 30.0 and mission.items[6].param3 == 50.0
    assert (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m) == (
        47.6305111,
        -122.0863806,
        9.26,
    )
    assert mission.cruise_speed_m_s == 15.0 and mission.hover_speed_m_s == 5.0


def test_legacy_items_read() -> None:
    mission = read_plan(DATA / "qgc_SectionTest.plan")
    assert [i.command for i in mission.items] == [22, 16, 16, 205, 16]
    first = mission.items[0]
    assert (first.lat_deg, first.lon_deg, first.alt_m) == (47.63311996, -122.090763, 20.0)
    assert math.isnan(first.param4)
    assert mission.items[3].frame == 2 and mission.items[3].alt_m == 2.0


def test_survey_complex_item_is_flattened() -> None:
    mission = read_plan(DATA / "mavsdk_qgroundcontrol_sample_with_survey.plan")
    assert mission.items[0].command == 530
    inner = [i.command for i in mission.items[1:]]
    assert len(inner) == 12
    assert inner.count(16) == 8 and inner.count(206) == 4


def test_qgc_wpl_sample() -> None:
    assert b"\r\n" in WPL_QGC.read_bytes()  # CRLF, as Mission Planner writes it
    mission = read_wpl(WPL_QGC)
    assert (mission.home_lat_deg, mission.home_lon_deg) == (40.122269, -105.170967)
    assert mission.home_alt_m == pytest.approx(1543.079956)
    assert [i.command for i in mission.items] == [
        22, 16, 16, 16, 16, 16, 177, 18, 16, 178, 189, 16, 16, 21,
    ]  # fmt: skip
    assert mission.items[7].param3 == 150.0  # loiter turns radius


@pytest.mark.parametrize("name", ARDUPILOT_WPL)
def test_ardupilot_wpl_samples(name: str, tmp_path: Path) -> None:
    path = SHARED / "wpl" / name
    if not path.is_file():
        pytest.skip("../shared/data/wpl (GPL samples) is not present")
    assert b"\r\n" in path.read_bytes()
    mission = read_wpl(path)
    rows = [r for r in path.read_text().splitlines()[1:] if r.strip()]
    assert len(mission.items) == len(rows) - 1
    assert all(len(r.split("\t")) == 12 for r in rows)
    assert float(rows[0].split("\t")[8]) == mission.home_lat_deg
    back = read_wpl(write_wpl(mission, tmp_path / "copy.waypoints"))
    assert back.matches(mission)
    assert back.home_alt_m == mission.home_alt_m


def test_shared_samples_all_read() -> None:
    if not SHARED.is_dir():
        pytest.skip("../shared/data is not present")
    files = sorted((SHARED / "plan").glob("*.plan")) + sorted((SHARED / "wpl").glob("*.txt"))
    assert len(files) == 10
    for path in files:
        assert len(read_mission(path).items) > 0


# -- round trips ------------------------------------------------------------------------------
@pytest.mark.parametrize("firmware", ["ardupilot", "px4", "generic"])
def test_plan_round_trip_identity(firmware: str, tmp_path: Path) -> None:
    mission = spray_mission(firmware)
    path = write_plan(mission, tmp_path / "m.plan")
    doc = json.loads(path.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert doc["mission"]["version"] == 2
    assert doc["mission"]["firmwareType"] == {"ardupilot": 3, "px4": 12, "generic": 0}[firmware]
    assert doc["geoFence"]["version"] == 2 and len(doc["geoFence"]["polygons"]) == 1
    assert doc["geoFence"]["circles"][0]["inclusion"] is False
    assert doc["rallyPoints"] == {"points": [[44.6007, 7.9003, 15.0]], "version": 2}
    first = doc["mission"]["items"][0]
    assert first["params"][3] is None  # NaN yaw -> null
    assert first["AltitudeMode"] == 1 and first["Altitude"] == 12.0
    modes = [i.get("AltitudeMode") for i in doc["mission"]["items"]]
    assert 2 in modes and 4 in modes
    assert "AltitudeMode" not in doc["mission"]["items"][1]  # DO_CHANGE_SPEED, frame 2
    assert same_mission(read_plan(path), mission)


def test_wpl_round_trip(tmp_path: Path) -> None:
    mission = spray_mission()
    mission = Mission(
        items=mission.items,
        home_lat_deg=mission.home_lat_deg,
        home_lon_deg=mission.home_lon_deg,
        home_alt_m=mission.home_alt_m,
    )
    path = write_wpl(mission, tmp_path / "m.waypoints")
    raw = path.read_bytes()
    assert raw.startswith(b"QGC WPL 110\r\n")
    rows = raw.decode().split("\r\n")[1:-1]
    assert len(rows) == len(mission.items) + 1
    assert all(len(r.split("\t")) == 12 for r in rows)
    back = read_wpl(path)
    assert back.matches(mission)
    for a, b in zip(back.items, mission.items, strict=True):
        if b.has_position:
            assert same_item(a, b)


def test_write_mission_by_suffix_and_read_by_content(tmp_path: Path) -> None:
    mission = spray_mission()
    plan = write_mission(mission, tmp_path / "a.plan")
    wpl = write_mission(mission, tmp_path / "a.waypoints")
    assert read_mission(plan).matches(mission)
    assert read_mission(wpl).items[2].matches(mission.items[2])
    with pytest.raises(MissionFileError, match="unknown mission file type"):
        write_mission(mission, tmp_path / "a.kmz")


_coord = st.floats(-89.9, 89.9, allow_nan=False)
_val = st.one_of(st.just(math.nan), st.floats(-1e7, 1e7, allow_nan=False, allow_infinity=False))
_items = st.lists(
    st.builds(
        MissionItem,
        command=st.integers(0, 65535),
        frame=st.sampled_from([0, 2, 3, 10]),
        param1=_val,
        param2=_val,
        param3=_val,
        param4=_val,
        lat_deg=st.one_of(st.just(math.nan), _coord),
        lon_deg=st.one_of(st.just(math.nan), st.floats(-180, 180)),
        alt_m=_val,
        autocontinue=st.booleans(),
    ).filter(lambda item: item.has_position or item.command not in NEEDS_POSITION),
    max_size=25,
)  # a waypoint without a position is refused by Mission (it would fly to 0,0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    items=_items,
    home=st.tuples(_coord, st.floats(-180, 180), st.floats(-400, 9000)),
    firmware=st.sampled_from(["ardupilot", "px4", "generic"]),
    speeds=st.tuples(st.floats(0, 50), st.floats(0, 50)),
)
def test_plan_round_trip_property(items, home, firmware, speeds) -> None:
    mission = Mission(
        items=tuple(items),
        home_lat_deg=home[0],
        home_lon_deg=home[1],
        home_alt_m=home[2],
        firmware=firmware,
        cruise_speed_m_s=speeds[0],
        hover_speed_m_s=speeds[1],
    )
    assert same_mission(read_plan_text(plan_to_json(mission)), mission)
    back = read_wpl_text(wpl_to_text(mission), firmware=firmware)
    assert back.matches(mission)
    assert (back.home_lat_deg, back.home_lon_deg, back.home_alt_m) == home


# -- atomic writes ----------------------------------------------------------------------------
def test_failed_write_leaves_old_file_and_no_temp(tmp_path: Path) -> None:
    good = spray_mission()
    path = write_plan(good, tmp_path / "m.plan")
    before = path.read_bytes()
    broken = Mission(
        items=good.items,
        home_lat_deg=44.6,
        home_lon_deg=7.9,
        home_alt_m=300.0,
        fence=good.fence[:2],  # an incomplete 4-vertex polygon
    )
    with pytest.raises(MissionFileError, match="polygon"):
        write_plan(broken, path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]
    with pytest.raises(MissionFileError, match="polygon"):
        write_plan(broken, tmp_path / "new.plan")
    assert not (tmp_path / "new.plan").exists()


def test_write_into_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(MissionFileError, match="does not exist"):
        write_plan(spray_mission(), tmp_path / "nope" / "m.plan")


def test_written_file_permissions(tmp_path: Path) -> None:
    path = write_plan(spray_mission(), tmp_path / "m.plan")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


# -- bad input --------------------------------------------------------------------------------
def _plan_doc() -> dict:
    return json.loads((DATA / "qgc_simple_square.plan").read_text())


def _write(tmp_path: Path, name: str, content: str | bytes) -> Path:
    path = tmp_path / name
    if isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    return path


def _bad_plan(tmp_path: Path, edit) -> Path:
    doc = _plan_doc()
    edit(doc)
    return _write(tmp_path, "bad.plan", json.dumps(doc))


def _expect(path: Path, problem: str, reader=read_plan) -> None:
    with pytest.raises(MissionFileError) as info:
        reader(path)
    assert info.value.path == str(path)
    assert problem in info.value.problem
    assert str(path) in str(info.value)


def test_missing_file(tmp_path: Path) -> None:
    _expect(tmp_path / "absent.plan", "no such file")
    _expect(tmp_path / "absent.txt", "no such file", read_wpl)
    _expect(tmp_path, "folder", read_mission)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their mode")
def test_unreadable_file(tmp_path: Path) -> None:
    path = shutil.copy(DATA / "qgc_simple_square.plan", tmp_path / "locked.plan")
    Path(path).chmod(0)
    _expect(Path(path), "cannot read")


@pytest.mark.skipif(not Path("/proc/self/mem").exists(), reason="needs Linux /proc")
def test_file_that_fails_to_read() -> None:
    _expect(Path("/proc/self/mem"), "cannot read")  # open() works, read() fails with EIO


def test_geofence_version_1_polygon(tmp_path: Path) -> None:
    doc = json.loads((DATA / "qgc_SectionTest.plan").read_text())
    assert read_plan(DATA / "qgc_SectionTest.plan").fence == ()
    doc["geoFence"]["polygon"] = [[47.63, -122.09], [47.63, -122.08], [47.64, -122.08]]
    mission = read_plan(_write(tmp_path, "v1.plan", json.dumps(doc)))
    assert [f.command for f in mission.fence] == [MavCmd.NAV_FENCE_POLYGON_VERTEX_INCLUSION] * 3
    assert {f.param1 for f in mission.fence} == {3.0}


def test_binary_file(tmp_path: Path) -> None:
    _expect(_write(tmp_path, "bin.plan", b"\x89PNG\r\n\x1a\n\xff\xfe"), "not a text file")


def test_plan_not_json(tmp_path: Path) -> None:
    _expect(_write(tmp_path, "x.plan", '{"fileType": "Plan", '), "not JSON")
    _expect(_write(tmp_path, "y.plan", "[1, 2]"), "JSON object")


def test_plan_wrong_file_type(tmp_path: Path) -> None:
    _expect(_bad_plan(tmp_path, lambda d: d.update(fileType="GeoFence")), "fileType")


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda d: d.update(version=2), "plan version"),
        (lambda d: d["mission"].update(version=1), "mission version"),
        (lambda d: d.pop("mission"), "no 'mission'"),
    ],
)
def test_plan_wrong_version(tmp_path: Path, edit, problem: str) -> None:
    _expect(_bad_plan(tmp_path, edit), problem)


def test_plan_items_not_a_list(tmp_path: Path) -> None:
    _expect(_bad_plan(tmp_path, lambda d: d["mission"].update(items={"a": 1})), "not a list")


@pytest.mark.parametrize(
    ("edit", "problem"),
    [
        (lambda d: d["mission"]["items"][2].pop("command"), "item 3 has no 'command'"),
        (lambda d: d["mission"]["items"][1].pop("frame"), "item 2 (command 16) has no 'frame'"),
        (lambda d: d["mission"]["items"][0].update(command="takeoff"), "not an integer"),
        (lambda d: d["mission"]["items"][0].update(command=math.nan), "not an integer"),
        (lambda d: d["mission"]["items"][0].update(frame=math.inf), "not an integer"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(0, math.inf), "infinite"),
        (lambda d: d["mission"]["items"][0]["params"].pop(), "7 values"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, "x"), "params[4]"),
        (lambda d: d["mission"]["items"][0]["params"].__setitem__(4, 95.0), "latitude"),
        (lambda d: d["mission"]["items"].__setitem__(0, 5), "item 1 is not a JSON object"),
        (lambda d: d["mission"].pop("plannedHomePosition"), "plannedHomePosition"),
        (lambda d: d["geoFence"].update(polygons=[{"polygon": [[1, 2]]}]), "3 vertices"),
        (lambda d: d["rallyPoints"].update(points=[[1, 2]]), "rally point 1"),
    ],
)
def test_plan_bad_items(tmp_path: Path, edit, problem: str) -> None:
    _expect(_bad_plan(tmp_path, edit), problem)


def test_complex_item_without_items(tmp_path: Path) -> None:
    def edit(d: dict) -> None:
        d["mission"]["items"].append({"type": "ComplexItem", "complexItemType": "survey"})

    _expect(_bad_plan(tmp_path, edit), "complex item 'survey'")


def test_wpl_without_header(tmp_path: Path) -> None:
    body = WPL_QGC.read_text().split("\n", 1)[1]
    _expect(_write(tmp_path, "no_header.txt", body), "header", read_wpl)
    _expect(_write(tmp_path, "empty.txt", ""), "header", read_wpl)
    _expect(_write(tmp_path, "v100.txt", "QGC WPL 100\n"), "version", read_wpl)


def test_wpl_wrong_column_count(tmp_path: Path) -> None:
    lines = WPL_QGC.read_text().splitlines()
    lines[3] = "\t".join(lines[3].split("\t")[:11])
    _expect(_write(tmp_path, "short.txt", "\n".join(lines)), "line 4 has 11 columns", read_wpl)


def test_wpl_other_errors(tmp_path: Path) -> None:
    lines = WPL_QGC.read_text().splitlines()
    lines[2] = lines[2].replace("22", "takeoff", 1)
    _expect(_write(tmp_path, "nan.txt", "\n".join(lines)), "line 3", read_wpl)
    _expect(_write(tmp_path, "nohome.txt", "QGC WPL 110\r\n"), "home", read_wpl)


def test_wpl_crlf_and_spaces_tolerated(tmp_path: Path) -> None:
    text = WPL_QGC.read_text()
    crlf = read_wpl(_write(tmp_path, "crlf.txt", text.replace("\n", "\r\n").encode()))
    spaced = read_wpl(_write(tmp_path, "sp.txt", text.replace("\t", "  ")))
    trailing = read_wpl(_write(tmp_path, "tr.txt", text.replace("\n", "\t\n")))
    assert trailing.matches(read_wpl(WPL_QGC))
    base = read_wpl(WPL_QGC)
    assert crlf.matches(base) and spaced.matches(base)


# -- MAVSDK's own importer --------------------------------------------------------------------
def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@pytest.fixture(scope="module", params=["ardupilot", "px4"])
def mavsdk_mission_raw(request: pytest.FixtureRequest) -> Iterator[tuple[object, str]]:
    """(MAVSDK's MissionRaw plugin, firmware) for a vehicle a pymavlink heartbeat announces."""
    firmware: str = request.param
    autopilot = {"ardupilot": 3, "px4": 12}[firmware]
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw.mission_raw import MissionRaw
    from pymavlink import mavutil

    port = _free_udp_port()
    instance = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    assert instance.add_any_connection(f"udpin://127.0.0.1:{port}") == 0
    stop = threading.Event()
    link = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1
    )

    def beat() -> None:
        while not stop.is_set():
            link.mav.heartbeat_send(2, autopilot, 0, 0, 4)  # quadrotor
            time.sleep(0.1)

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    try:
        system = instance.first_autopilot(10.0)
        if system is None:
            pytest.fail("MAVSDK saw no autopilot on the loopback link")
        plugin = MissionRaw(system)
        yield plugin, firmware
        plugin.destroy()
    finally:
        stop.set()
        thread.join(timeout=2)
        link.close()
        instance.destroy()


def _compare_with_mavsdk(imported: list, ours: tuple[MissionItem, ...]) -> None:
    assert len(imported) == len(ours)
    for raw, item in zip(imported, ours, strict=True):
        assert (raw.command, raw.frame, bool(raw.autocontinue)) == (
            item.command,
            item.frame,
            item.autocontinue,
        )
        for got, want in zip(
            (raw.param1, raw.param2, raw.param3, raw.param4, raw.z),
            (*item.params, item.alt_m),
            strict=True,
        ):
            if math.isnan(want):
                assert math.isnan(got)
            else:
                assert got == pytest.approx(want, rel=1e-6, abs=1e-6)
        if item.has_position:
            assert (raw.x, raw.y) == (round(item.lat_deg * 1e7), round(item.lon_deg * 1e7))
        else:
            assert (raw.x, raw.y) == (0, 0)


def _import(mavsdk_mission_raw, mission: Mission, path: Path) -> tuple[list, object]:
    """Write `mission`, import it with MAVSDK; compare with our wire items for that vehicle.

    MAVSDK puts the planned home at seq 0 when the connected vehicle is ArduPilot (whatever
    the plan's firmwareType says), as ArduPilot stores it, and not for PX4: exactly what
    `Mission.wire_items()` does for the vehicle's firmware.
    """
    plugin, firmware = mavsdk_mission_raw
    write_plan(mission, path)
    data = plugin.import_qgroundcontrol_mission(str(path))
    imported = list(data.mission_items)
    assert [r.seq for r in imported] == list(range(len(imported)))
    wire = dataclasses.replace(mission, firmware=firmware).wire_items()
    if firmware == "ardupilot":  # MAVSDK labels the home GLOBAL_INT (5); we, like ArduPilot, 0
        assert (imported[0].command, imported[0].frame, wire[0].frame) == (16, 5, 0)
        imported[0].frame = 0
    _compare_with_mavsdk(imported, wire)
    return imported, data


@pytest.mark.parametrize("plan_firmware", ["ardupilot", "px4"])
def test_mavsdk_importer_agrees(mavsdk_mission_raw, plan_firmware: str, tmp_path: Path) -> None:
    mission = spray_mission(plan_firmware)
    imported, data = _import(mavsdk_mission_raw, mission, tmp_path / "ours.plan")
    if mavsdk_mission_raw[1] == "ardupilot":
        assert (imported[0].x, imported[0].y) == (446000000, 79000000)
        assert imported[0].z == pytest.approx(mission.home_alt_m)
    assert len(data.rally_items) == 1  # type: ignore[attr-defined]
    assert (data.rally_items[0].x, data.rally_items[0].y) == (446007000, 79003000)  # type: ignore[attr-defined]
    fence = list(data.geofence_items)  # type: ignore[attr-defined]
    assert [f.command for f in fence] == [5001] * 4 + [5004]
    assert fence[-1].param1 == pytest.approx(7.5)


def test_mavsdk_importer_agrees_on_samples(mavsdk_mission_raw, tmp_path: Path) -> None:
    for sample in PLANS:
        _import(mavsdk_mission_raw, read_plan(sample), tmp_path / sample.name)


def test_write_over_a_folder(tmp_path: Path) -> None:
    (tmp_path / "m.plan").mkdir()
    with pytest.raises(MissionFileError, match="is a folder"):
        write_plan(spray_mission(), tmp_path / "m.plan")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.plan"]


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("not json at all", "neither a QGC .plan"),
        ('{"fileType": "Mission", "version": 1}', "fileType"),
        ('{"fileType": "Plan", "version": 7}', "plan version"),
        ('{"fileType": "Plan", "version": 1, "mission": {"version": 2, "items": 3}}', "list"),
    ],
)
def test_cli_reports_bad_plan_in_one_line(tmp_path: Path, capsys, content, problem) -> None:
    from gcs.cli import main

    path = _write(tmp_path, "bad.plan", content)
    status = main(["upload", str(path), "--connect", "udpout:127.0.0.1:9", "--timeout", "0.1"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and str(path) in err and problem in err
    assert "Traceback" not in err
