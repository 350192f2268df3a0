"""The SITL's parameter store and PARAM_* protocol, as GCS_Param.cpp / AP_Param run it (no I/O)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sim.sitl.params import (
    COPTER_PARAMS,
    INT8,
    INT16,
    INT32,
    REAL32,
    ParamError,
    ParamStore,
    config_params,
    convert,
)

MAV = mavlink.MAVLink(None, 255, 190)


def _set(name: str, value: float, kind: int = REAL32) -> Any:
    return MAV.param_set_encode(1, 1, name.encode(), value, kind)


def _read(name: str = "", index: int = -1) -> Any:
    return MAV.param_request_read_encode(1, 1, name.encode(), index)


def _drain(store: ParamStore, t0: float = 0.0) -> list[tuple[Any, object]]:
    out: list[tuple[Any, object]] = []
    t = t0
    while True:
        t += 0.01
        got = store.due(t)
        out += got
        if not store.sending and not got:
            return out


def test_table_is_an_ardupilot_like_set_with_real_types_and_defaults() -> None:
    store = ParamStore()
    assert 80 <= store.count <= 200
    names = store.names()
    assert len(set(names)) == len(names) and all(len(n) <= 16 for n in names)
    expected = {
        "SYSID_THISMAV": (1, INT16), "WPNAV_SPEED": (1000, REAL32), "WPNAV_RADIUS": (200, REAL32),
        "WPNAV_SPEED_UP": (250, REAL32), "WPNAV_SPEED_DN": (150, REAL32), "RTL_ALT": (1500, INT32),
        "LAND_SPEED": (50, INT16), "MIS_OPTIONS": (0, INT16), "FENCE_ENABLE": (0, INT8),
        "FENCE_TYPE": (7, INT8), "ANGLE_MAX": (3000, INT16), "SR0_EXTRA1": (10, INT16),
        "DISARM_DELAY": (10, INT8), "AHRS_EKF_TYPE": (3, INT8),
    }  # fmt: skip
    for name, (default, kind) in expected.items():
        assert store.get(name) == default, name
        assert store.spec(name).type == kind, name
    assert {s.type for s in COPTER_PARAMS} == {INT8, INT16, INT32, REAL32}


def test_set_converts_as_ap_param_set_float() -> None:
    assert convert(2.6, INT8) == 2.0  # +0.01 then truncation, not rounding
    assert convert(2.995, INT8) == 3.0  # the 0.01 nudge saves a float that lost a little
    assert convert(-2.995, INT16) == -3.0
    assert convert(1000.0, INT8) == 127.0 and convert(-1e6, INT16) == -32768.0
    assert convert(0.1, REAL32) == pytest.approx(0.1, abs=1e-8) and convert(0.1, REAL32) != 0.1
    store = ParamStore()
    assert store.set("MIS_OPTIONS", 4.4) == 4.0
    assert store.set("WPNAV_SPEED", 733.3) == pytest.approx(733.3, abs=1e-4)
    with pytest.raises(ParamError, match="no parameter"):
        store.set("NOT_A_PARAM", 1.0)
    with pytest.raises(ParamError, match="not a number"):
        store.set("WPNAV_SPEED", math.nan)
    with pytest.raises(ParamError, match="read-only"):
        store.set("MIS_TOTAL", 3.0)
    assert store.set_internal("MIS_TOTAL", 3.0) == 3.0


def test_change_callbacks_run_only_on_a_real_change() -> None:
    store = ParamStore()
    seen: list[tuple[str, float]] = []
    store.on_change("WPNAV_SPEED", lambda n, v: seen.append((n, v)))
    store.set("WPNAV_SPEED", 800.0)
    store.set("WPNAV_SPEED", 800.0)
    store.handle(_set("WPNAV_SPEED", 900.0), 0.0)
    assert seen == [("WPNAV_SPEED", 800.0), ("WPNAV_SPEED", 900.0)]
    with pytest.raises(ParamError):
        store.on_change("NOPE", lambda n, v: None)


def test_request_list_is_paced_complete_and_per_requester() -> None:
    store = ParamStore()
    store.requester = "gcs-a"
    banner = store.handle(MAV.param_request_list_encode(1, 1), 0.0)
    assert banner and banner[0].get_type() == "STATUSTEXT" and "ArduCopter V4.5" in banner[0].text
    first = store.due(0.0)
    assert 1 <= len(first) <= store.LIST_BURST  # queued, not one burst of all
    sent = first + _drain(store)
    values = [m for m, to in sent]
    assert {to for _, to in sent} == {"gcs-a"}
    assert [m.param_index for m in values] == list(range(store.count))
    assert all(m.param_count == store.count for m in values)
    by_name = {m.param_id: m for m in values}
    assert by_name["RTL_ALT"].param_type == INT32 and by_name["RTL_ALT"].param_value == 1500.0
    assert by_name["WPNAV_SPEED"].param_type == REAL32


def test_request_read_by_index_and_by_name() -> None:
    store = ParamStore()
    index = store.names().index("LAND_SPEED")
    [by_index] = store.handle(_read(index=index), 0.0)
    assert (by_index.param_id, by_index.param_index, by_index.param_value) == (
        "LAND_SPEED", index, 50.0
    )
    [by_name] = store.handle(_read("LAND_SPEED"), 0.0)
    assert by_name.param_index == 65535  # -1 on the wire: ArduPilot echoes the request's index
    assert store.handle(_read("NO_SUCH_PARAM"), 0.0) == []
    assert store.handle(_read(index=store.count), 0.0) == []


def test_param_set_echo_goes_to_everyone_with_the_stored_value() -> None:
    store = ParamStore()
    assert store.handle(_set("DISARM_DELAY", 7.7, INT8), 0.0) == []
    [(echo, to)] = store.due(0.0)
    assert to is None and echo.param_id == "DISARM_DELAY" and echo.param_value == 7.0
    assert echo.param_type == INT8 and echo.param_index == 65535
    assert store.get("DISARM_DELAY") == 7.0


def test_param_set_refusals_as_ardupilot() -> None:
    store = ParamStore()
    # unknown name, NaN, inf: no answer at all (GCS_MAVLINK::handle_param_set returns)
    for msg in (_set("NO_SUCH_PARAM", 1.0), _set("WPNAV_SPEED", math.nan),
                _set("WPNAV_SPEED", math.inf)):  # fmt: skip
        assert store.handle(msg, 0.0) == []
    assert store.due(0.0) == [] and store.get("WPNAV_SPEED") == 1000.0
    # read-only: a warning and the unchanged value
    text, value = store.handle(_set("MIS_TOTAL", 5.0, INT16), 0.0)
    assert text.get_type() == "STATUSTEXT" and text.text == "Param write denied (MIS_TOTAL)"
    assert value.param_id == "MIS_TOTAL" and value.param_value == 0.0


def test_config_params_map_the_autopilot_config() -> None:
    from sim.sitl.autopilot import AutopilotConfig

    values = config_params(AutopilotConfig(system_id=7, cruise_speed_m_s=6.5, rtl_alt_m=25.0))
    store = ParamStore(overrides=values)
    assert store.get("SYSID_THISMAV") == 7.0
    assert store.get("WPNAV_SPEED") == 650.0 and store.get("RTL_ALT") == 2500.0
    assert store.get("SERVO9_FUNCTION") == 22.0  # SprayerPump on the configured servo


def test_bound_read_only_parameters_follow_the_vehicle() -> None:
    store = ParamStore()
    items = [1, 2, 3]
    store.bind("MIS_TOTAL", lambda: float(len(items)))
    assert store.get("MIS_TOTAL") == 3.0
    items.append(4)
    [value] = store.handle(_read("MIS_TOTAL"), 0.0)
    assert value.param_value == 4.0
    with pytest.raises(ParamError, match="read-only"):
        store.bind("WPNAV_SPEED", lambda: 1.0)


def test_autopilot_mis_total_counts_the_stored_mission_with_home() -> None:
    from sim.sitl.sitl import build_autopilot

    ap = build_autopilot(home_lat_lon=(45.0, 7.6), model="kinematic")
    assert ap.params.get("MIS_TOTAL") == float(len(ap.server.lists[0]))
    assert ap.params.get("BATT_CAPACITY") > 1000  # from the airframe's battery energy
