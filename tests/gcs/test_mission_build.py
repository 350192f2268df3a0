"""build_mission: content, order, spray actions, refills and the three altitude frames."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.errors import MissionError
from gcs.mission.build import MissionLeg, build_mission
from gcs.mission.files import read_plan, write_plan
from gcs.mission.items import MavCmd, MavFrame, Mission
from planner.geo import GeoOrigin, enu_to_geodetic, geodetic_to_enu
from planner.terrain import Terrain

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=312.0)
HOME_AMSL = 312.0


def _terrain() -> Terrain:
    """A real Terrain: a 60 m x 60 m plane rising 0.2 m per metre to the east."""
    x = np.arange(-30.0, 30.01, 1.0)
    heights = np.tile(0.2 * x, (x.size, 1))
    return Terrain(origin=ORIGIN, x0_m=-30.0, y0_m=-30.0, cell_m=1.0, heights_m=heights)


def _legs(refill_index: int | None = None) -> list[MissionLeg]:
    raw = [
        ([[3.0, 4.0, 9.0], [6.0, 8.0, 9.0]], [10.0, 10.0, 6.0], "v1", 3.0, 0.10),
        ([], [15.0, -5.0, 7.0], "v2", 2.0, 0.05),
        ([[12.0, -12.0, 8.0]], [-10.0, -10.0, 4.0], "v3", 4.0, 0.20),
    ]
    return [
        MissionLeg(
            path_enu=np.array(p, dtype=float).reshape(-1, 3),
            target_enu=t,
            target_id=name,
            hover_s=hover,
            litres=litres,
            refill_after=k == refill_index,
            refill_path_enu=[[5.0, 0.0, 10.0]] if k == refill_index else np.zeros((0, 3)),
        )
        for k, (p, t, name, hover, litres) in enumerate(raw)
    ]


def _build(**kw) -> Mission:
    args = {
        "origin": ORIGIN,
        "home_ground_amsl_m": HOME_AMSL,
        "legs": _legs(),
        "takeoff_alt_m": 10.0,
        "speed_m_s": 4.0,
    }
    args.update(kw)
    return build_mission(**args)


def _enu(mission: Mission, k: int, home_enu=(0.0, 0.0, 0.0)) -> np.ndarray:
    """ENU of a relative-frame item: geodetic height = home ground's geodetic height + alt."""
    item = mission.items[k]
    home_h = enu_to_geodetic(ORIGIN, np.asarray(home_enu, dtype=float))[2]
    return geodetic_to_enu(ORIGIN, item.lat_deg, item.lon_deg, home_h + item.alt_m)


def test_content_and_order() -> None:
    m = _build()
    cmds = [i.command for i in m.items]
    assert cmds[:2] == [MavCmd.NAV_TAKEOFF, MavCmd.DO_CHANGE_SPEED]
    assert m.items[1].param2 == 4.0
    assert cmds[-1] == MavCmd.NAV_RETURN_TO_LAUNCH
    # per target: path waypoints, arrive, spray on, hold, spray off
    expected = [22, 178]
    for leg in _legs():
        expected += [16] * len(leg.path_enu) + [16, 216, 16, 216]
    expected += [20]
    assert cmds == expected
    holds = [i for i in m.items if i.command == 16 and i.param1 > 0]
    assert [h.param1 for h in holds] == [3.0, 2.0, 4.0]
    sprays = [i.param1 for i in m.items if i.command == MavCmd.DO_SPRAYER]
    assert sprays == [1.0, 0.0] * 3
    assert (m.home_lat_deg, m.home_lon_deg, m.home_alt_m) == (
        pytest.approx(44.6),
        pytest.approx(7.9),
        HOME_AMSL,
    )
    assert m.cruise_speed_m_s == 4.0 and m.firmware == "ardupilot"


def test_positions_are_the_enu_points() -> None:
    m = _build()
    # item 2 is the first path waypoint (3, 4, 9), item 4 the arrival over v1 (10, 10, 6)
    assert _enu(m, 2)[:2] == pytest.approx([3.0, 4.0], abs=1e-6)
    assert m.items[2].alt_m == pytest.approx(9.0)
    assert _enu(m, 4)[:2] == pytest.approx([10.0, 10.0], abs=1e-6)
    hold = m.items[6]
    assert (hold.lat_deg, hold.lon_deg, hold.alt_m) == (
        m.items[4].lat_deg,
        m.items[4].lon_deg,
        m.items[4].alt_m,
    )


def test_altitude_frames() -> None:
    terrain = _terrain()
    rel = _build()
    amsl = _build(alt_frame="amsl")
    ter = _build(alt_frame="terrain", terrain_height_at=terrain.height_at)
    for mission, frame in ((rel, 3), (amsl, 0), (ter, 10)):
        positioned = [i for i in mission.items if i.has_position]
        assert {i.frame for i in positioned} == {frame}
    for a, b, c in zip(rel.items, amsl.items, ter.items, strict=True):
        if not a.has_position:
            continue
        assert b.alt_m == pytest.approx(a.alt_m + HOME_AMSL)
        east = geodetic_to_enu(ORIGIN, a.lat_deg, a.lon_deg, ORIGIN.alt_m + a.alt_m)[0]
        assert c.alt_m == pytest.approx(a.alt_m - 0.2 * east, abs=1e-4)  # curvature < 0.1 mm
    assert ter.items[2].alt_m == pytest.approx(9.0 - 0.2 * 3.0, abs=1e-6)  # up - ground up


def test_altitudes_follow_the_curvature_of_the_earth() -> None:
    far = MissionLeg(path_enu=np.zeros((0, 3)), target_enu=[2000.0, 0.0, 5.0], target_id="far",
                     hover_s=1.0)  # fmt: skip
    m = _build(legs=[far])
    # the tangent plane is d^2 / 2R = 0.31 m above the ellipsoid 2 km away
    assert m.items[2].alt_m == pytest.approx(5.0 + 2000.0**2 / (2 * 6.371e6), abs=3e-3)


def test_terrain_frame_needs_terrain_everywhere() -> None:
    with pytest.raises(MissionError, match="terrain"):
        _build(alt_frame="terrain")
    small = Terrain(origin=ORIGIN, x0_m=-5.0, y0_m=-5.0, cell_m=1.0, heights_m=np.zeros((11, 11)))
    with pytest.raises(MissionError, match="no terrain height"):
        _build(alt_frame="terrain", terrain_height_at=small.height_at)


def test_home_off_origin() -> None:
    m = _build(home_enu=(5.0, -3.0, 1.5))
    takeoff = m.items[0]
    assert takeoff.alt_m == pytest.approx(10.0)
    assert _enu(m, 0, (5.0, -3.0, 1.5)) == pytest.approx([5.0, -3.0, 11.5], abs=1e-6)
    assert m.items[2].alt_m == pytest.approx(9.0 - 1.5)  # relative to home's ground
    amsl = _build(home_enu=(5.0, -3.0, 1.5), alt_frame="amsl")
    assert amsl.items[2].alt_m == pytest.approx(9.0 - 1.5 + HOME_AMSL)
    assert amsl.home_alt_m == HOME_AMSL


@pytest.mark.parametrize(
    ("action", "command", "on", "off"),
    [("sprayer", 216, (1.0, 0.0), (0.0, 0.0)), ("servo", 183, (9.0, 1900.0), (9.0, 1100.0)),
     ("relay", 181, (0.0, 1.0), (0.0, 0.0))],
)  # fmt: skip
def test_spray_actions(action: str, command: int, on, off) -> None:
    m = _build(spray_action=action)
    switches = [i for i in m.items if i.command == command]
    assert len(switches) == 6
    assert [(s.param1, s.param2) for s in switches] == [on, off] * 3


def test_refill_land_and_loiter() -> None:
    land = _build(legs=_legs(refill_index=0), refill_enu=(0.0, 0.0, 10.0))
    cmds = [i.command for i in land.items]
    k = cmds.index(MavCmd.NAV_LAND)
    # after v1's spray off: refill path waypoint, waypoint over refill, land, takeoff, speed
    assert cmds[k - 3 : k + 3] == [216, 16, 16, 21, 22, 178]
    assert _enu(land, k - 2)[:2] == pytest.approx([5.0, 0.0], abs=1e-6)
    assert land.items[k].alt_m == 0.0
    assert cmds.count(MavCmd.NAV_TAKEOFF) == 2
    loiter = _build(legs=_legs(refill_index=1), refill="loiter", refill_time_s=45.0)
    cmds = [i.command for i in loiter.items]
    assert MavCmd.NAV_LAND not in cmds
    (item,) = [i for i in loiter.items if i.command == MavCmd.NAV_LOITER_TIME]
    assert item.param1 == 45.0 and item.alt_m == pytest.approx(10.0)


def test_px4_with_servo() -> None:
    m = _build(firmware="px4", spray_action="servo")
    assert m.firmware == "px4"
    assert MavCmd.DO_SPRAYER not in [i.command for i in m.items]


def test_return_path_before_rtl() -> None:
    m = _build(return_path_enu=[[2.0, 2.0, 12.0]])
    assert m.items[-1].command == MavCmd.NAV_RETURN_TO_LAUNCH
    assert m.items[-2].command == MavCmd.NAV_WAYPOINT
    assert m.items[-2].alt_m == pytest.approx(12.0)


@pytest.mark.parametrize(
    "kw",
    [
        {"legs": []},
        {"takeoff_alt_m": 0.0},
        {"speed_m_s": -1.0},
        {"alt_frame": "agl"},
        {"firmware": "betaflight"},
        {"refill": "swap"},
        {"home_ground_amsl_m": math.nan},
        {"home_enu": (0.0, 0.0)},
        {"spray_action": "hose"},
        {"firmware": "px4"},  # with the default DO_SPRAYER, which PX4 does not run
    ],
)
def test_bad_arguments(kw) -> None:
    with pytest.raises(MissionError):
        _build(**kw)


@pytest.mark.parametrize(
    "kw",
    [
        {"path_enu": np.zeros((2, 2))},
        {"path_enu": [[0.0, 0.0, math.nan]]},
        {"target_enu": [1.0, 2.0]},
        {"hover_s": -1.0},
        {"litres": math.nan},
    ],
)
def test_bad_legs(kw) -> None:
    args = {"path_enu": np.zeros((0, 3)), "target_enu": [1.0, 2.0, 3.0], "target_id": "x",
            "hover_s": 1.0}  # fmt: skip
    args.update(kw)
    with pytest.raises(MissionError):
        MissionLeg(**args)


def test_leg_arrays_are_read_only() -> None:
    leg = _legs()[0]
    with pytest.raises(ValueError):
        leg.path_enu[0, 0] = 1.0


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.lists(st.tuples(*[st.floats(-25, 25)] * 2, st.floats(2, 30)), max_size=4),
            st.tuples(*[st.floats(-25, 25)] * 2, st.floats(2, 30)),
            st.floats(0, 20),
        ),
        min_size=1,
        max_size=6,
    ),
    st.sampled_from(["relative", "amsl", "terrain"]),
)
def test_built_missions_survive_the_plan_file(tmp_path_factory, legs_raw, frame) -> None:
    legs = [
        MissionLeg(
            path_enu=np.array(p, dtype=float).reshape(-1, 3),
            target_enu=t,
            target_id=f"t{k}",
            hover_s=h,
        )
        for k, (p, t, h) in enumerate(legs_raw)
    ]
    mission = _build(legs=legs, alt_frame=frame, terrain_height_at=_terrain().height_at)
    n_wp = sum(len(leg.path_enu) + 2 for leg in legs)
    assert sum(1 for i in mission.items if i.command == MavCmd.NAV_WAYPOINT) == n_wp
    items = mission.items
    holds = [b for a, b in itertools.pairwise(items) if a.command == MavCmd.DO_SPRAYER and a.param1]
    assert [h.param1 for h in holds] == pytest.approx([leg.hover_s for leg in legs])
    path = write_plan(mission, tmp_path_factory.mktemp("p") / "m.plan")
    back = read_plan(path)
    assert back.matches(mission)
    assert all(i.frame in (MavFrame.MISSION, _frame_id(frame)) for i in back.items)


def _frame_id(name: str) -> int:
    return {"relative": 3, "amsl": 0, "terrain": 10}[name]


@pytest.mark.parametrize(
    ("spray_action", "alt_frame", "says"),
    [("sprayer", "relative", "DO_SPRAYER"), ("relay", "relative", "DO_SET_RELAY"),
     ("servo", "terrain", "terrain-frame")],
)  # fmt: skip
def test_px4_missions_refuse_what_px4_does_not_run(spray_action, alt_frame, says) -> None:
    with pytest.raises(MissionError, match=says):
        build_mission(
            origin=GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=300.0), home_ground_amsl_m=300.0,
            legs=[], takeoff_alt_m=5.0, speed_m_s=5.0, firmware="px4",
            spray_action=spray_action, alt_frame=alt_frame,
            terrain_height_at=lambda lat, lon: 300.0,
        )  # fmt: skip
