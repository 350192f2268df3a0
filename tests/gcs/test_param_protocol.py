"""The parameter client: state machines with scripted messages and fake time, then the CLI and
the upload check against the SITL's ArduCopter parameter set (sim/sitl/params.py)."""

from __future__ import annotations

import struct
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_helpers import HOME, free_udp_port, running_sitl

from gcs.cli import main
from gcs.errors import MissionParamsError, ParamError, ParamNotFoundError
from gcs.mavlink.link import Link
from gcs.mavlink.params import (
    Encoding,
    ParamConfig,
    ParamList,
    ParamRead,
    ParamWrite,
    check_mission_params,
    decode_value,
    encode_value,
    encoding_for,
    needs_continue_after_land,
    read_param,
    set_param,
)
from gcs.mission.items import Mission, MissionItem

GCS = mavlink.MAVLink(None, 255, 190)
VEHICLE = mavlink.MAVLink(None, 1, 1)
INT16, INT32, REAL32 = 4, 6, 9


def wire(msg: object, sender: mavlink.MAVLink) -> object:
    parser = mavlink.MAVLink(None)
    return parser.parse_char(bytearray(msg.pack(sender)))  # type: ignore[attr-defined]


def value_msg(name: str, value: float, ptype: int, count: int, index: int) -> object:
    encoded = VEHICLE.param_value_encode(name.encode(), value, ptype, count, index % 65536)
    return wire(encoded, VEHICLE)


def test_encodings_c_cast_and_bytewise() -> None:
    assert encode_value(4.0, INT16, Encoding.C_CAST) == 4.0
    raw = encode_value(1.0, INT32, Encoding.BYTEWISE)  # PX4: the int's bytes as a float
    assert struct.pack("<f", raw) == struct.pack("<i", 1)
    assert decode_value(raw, INT32, Encoding.BYTEWISE) == 1.0
    neg = encode_value(-2.0, INT16, Encoding.BYTEWISE)
    assert decode_value(neg, INT16, Encoding.BYTEWISE) == -2.0
    assert decode_value(0.1, REAL32, Encoding.C_CAST) == pytest.approx(0.1)
    with pytest.raises(ParamError, match="not an integer"):
        encode_value(4.5, INT16, Encoding.C_CAST)
    with pytest.raises(ParamError, match="outside"):
        encode_value(40000.0, INT16, Encoding.C_CAST)
    c_cast = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    bytewise = int(mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
    assert encoding_for(c_cast, "px4") is Encoding.C_CAST
    assert encoding_for(bytewise, "ardupilot") is Encoding.BYTEWISE
    assert encoding_for(0, "px4") is Encoding.BYTEWISE
    assert encoding_for(0, "ardupilot") is Encoding.C_CAST


def test_read_retries_then_reports_no_such_parameter() -> None:
    read = ParamRead("NOPE", ParamConfig(), mav=GCS)
    (req,) = read.start(0.0)
    assert req.get_type() == "PARAM_REQUEST_READ" and req.param_index == -1
    sent = 1
    t = 0.0
    while not read.done:
        t += 0.5
        sent += len(read.on_tick(t))
    assert sent == 4  # 1 + 3 retries, one a second
    assert isinstance(read.error, ParamNotFoundError) and "NOPE" in str(read.error)


def test_read_ignores_other_names_and_systems() -> None:
    read = ParamRead("MIS_OPTIONS", ParamConfig(), mav=GCS)
    read.start(0.0)
    read.on_message(value_msg("RTL_ALT", 1500.0, INT32, 10, -1), 0.1)
    other = mavlink.MAVLink(None, 7, 1)
    read.on_message(
        wire(other.param_value_encode(b"MIS_OPTIONS", 4.0, INT16, 10, 65535), other), 0.1
    )
    assert not read.done
    read.on_message(value_msg("MIS_OPTIONS", 0.0, INT16, 10, -1), 0.2)
    assert read.result is not None and read.result.value == 0.0 and read.result.type_name == "INT16"


def test_write_confirmed_by_the_stored_value_and_refusal_reported() -> None:
    write = ParamWrite("MIS_OPTIONS", 4.0, INT16, ParamConfig(), mav=GCS)
    (msg,) = write.start(0.0)
    assert msg.get_type() == "PARAM_SET" and msg.param_value == 4.0 and msg.param_type == INT16
    write.on_message(value_msg("MIS_OPTIONS", 4.0, INT16, 10, -1), 0.1)
    assert write.done and write.error is None and write.result is not None
    refused = ParamWrite("STAT_RUNTIME", 5.0, INT32, ParamConfig(), mav=GCS)
    refused.start(0.0)
    t = 0.0
    while not refused.done:
        t += 0.5
        refused.on_message(value_msg("STAT_RUNTIME", 3.0, INT32, 10, -1), t)
        refused.on_tick(t)
    assert isinstance(refused.error, ParamError)
    assert "kept STAT_RUNTIME = 3 (asked for 5)" in str(refused.error)


def test_list_requests_missing_indices_by_index() -> None:
    plist = ParamList(ParamConfig(), mav=GCS)
    (req,) = plist.start(0.0)
    assert req.get_type() == "PARAM_REQUEST_LIST"
    for i in range(10):
        if i not in (3, 7):  # lost on the radio
            plist.on_message(value_msg(f"P{i}", float(i), REAL32, 10, i), 0.01 * i)
    assert not plist.done
    assert plist.on_tick(0.3) == []  # still inside the gap
    out = plist.on_tick(0.7)
    assert [(m.get_type(), m.param_index) for m in out] == [
        ("PARAM_REQUEST_READ", 3),
        ("PARAM_REQUEST_READ", 7),
    ]
    plist.on_message(value_msg("P3", 3.0, REAL32, 10, 3), 0.8)
    plist.on_message(value_msg("SOMEONE_SET", 1.0, REAL32, 10, -1), 0.8)  # not a list entry
    plist.on_message(value_msg("P7", 7.0, REAL32, 10, 7), 0.9)
    assert plist.done and plist.error is None
    assert [p.name for p in plist.result] == [f"P{i}" for i in range(10)]


def test_list_is_bounded_for_a_vehicle_that_never_finishes() -> None:
    plist = ParamList(ParamConfig(list_max_s=20.0), mav=GCS)
    plist.start(0.0)
    t = 0.0
    while not plist.done:  # one parameter, again and again, of a claimed 5000
        t += 0.1
        plist.on_message(value_msg("P0", 0.0, REAL32, 5000, 0), t)
        plist.on_tick(t)
    assert t == pytest.approx(20.0, abs=0.11)
    assert isinstance(plist.error, ParamError) and "1 of 5000" in str(plist.error)


def refill_mission() -> Mission:
    lat, lon = HOME
    items = (
        MissionItem.takeoff(10.0),
        MissionItem.waypoint(lat + 1e-4, lon, 10.0),
        MissionItem.land(lat, lon, 0.0),
        MissionItem.takeoff(10.0),
        MissionItem.waypoint(lat, lon + 1e-4, 10.0),
        MissionItem.return_to_launch(),
    )
    return Mission(items=items, home_lat_deg=lat, home_lon_deg=lon, home_alt_m=0.0)


def test_needs_continue_after_land() -> None:
    assert needs_continue_after_land(refill_mission().items)
    mission = refill_mission()
    no_takeoff = replace(mission, items=tuple(i for i in mission.items if i.command != 22))
    with pytest.raises(MissionParamsError, match="item 2 \\(NAV_LAND\\) is followed by"):
        check_mission_params(None, no_takeoff, firmware="ardupilot")  # type: ignore[arg-type]
    final_land = refill_mission().items[:3]
    assert not needs_continue_after_land(final_land)
    assert not needs_continue_after_land((*final_land, MissionItem.sprayer(False)))


def test_param_cli_and_the_refill_check_against_the_sitl(capsys) -> None:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    url = f"udpout:127.0.0.1:{port}"
    with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
        assert main(["param", "get", "mis_options", "--connect", url]) == 0
        assert capsys.readouterr().out.split() == ["MIS_OPTIONS", "0", "INT16"]
        assert main(["param", "set", "WPNAV_SPEED", "750", "--connect", url]) == 0
        assert "WPNAV_SPEED" in capsys.readouterr().out
        assert sitl.ap.params.get("WPNAV_SPEED") == 750.0
        assert main(["param", "show", "WPNAV_SPEED*", "--connect", url]) == 0
        names = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
        assert names == ["WPNAV_SPEED", "WPNAV_SPEED_DN", "WPNAV_SPEED_UP"]
        assert main(["param", "set", "MIS_OPTIONS", "0.5", "--connect", url]) == 2
        assert "not an integer" in capsys.readouterr().err
        with Link(url) as link:
            link.wait_vehicle(5.0)
            with pytest.raises(MissionParamsError) as info:
                check_mission_params(link, refill_mission(), firmware="ardupilot")
            assert str(info.value) == (
                "the mission lands to refill and continues: ArduCopter needs MIS_OPTIONS bit 2 "
                "(ContinueAfterLand); rerun with --set-params to set it"
            )
            set_param(link, "MIS_OPTIONS", 1.0)  # another bit already set: kept
            notes = check_mission_params(
                link, refill_mission(), firmware="ardupilot", set_params=True
            )
            assert notes and "MIS_OPTIONS 1 -> 5" in notes[0]
            assert read_param(link, "MIS_OPTIONS").value == 5.0
            assert check_mission_params(link, refill_mission(), firmware="ardupilot") == ()
            assert check_mission_params(link, refill_mission(), firmware="px4") == ()
