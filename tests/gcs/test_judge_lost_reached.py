"""The judge of a validation flight when a MISSION_ITEM_REACHED is lost (ArduCopter sends it
once; a fast simulation on a loaded machine lost two of 309 on loopback in the farm-scale
bench and failed a good flight): an item the vehicle moved past in AUTO is reached; one it
never moved past (an RTL before it, a stop) is not."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from gcs.mission.items import Mission, MissionItem
from gcs.validate.judge import Recorder, ValidationLimits, judge, nav_seqs, planned_enu
from planner.geo import GeoOrigin, enu_to_geodetic
from planner.terrain import Terrain

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)
TERRAIN = Terrain(origin=ORIGIN, x0_m=-50, y0_m=-50, cell_m=1.0, heights_m=np.zeros((101, 101)))
AUTO, RTL = 3, 6


def _mission(n: int) -> Mission:
    items = [MissionItem.takeoff(5.0)]
    for k in range(n):
        lat, lon, _ = enu_to_geodetic(ORIGIN, np.array([4.0 * (k + 1), 0.0, 0.0]))
        items.append(MissionItem.waypoint(float(lat), float(lon), 5.0))
    items.append(MissionItem.return_to_launch())
    return Mission(items=tuple(items), home_lat_deg=ORIGIN.lat_deg, home_lon_deg=ORIGIN.lon_deg,
                   home_alt_m=ORIGIN.alt_m)  # fmt: skip


def _fly(mission: Mission, *, lost: set[int], rtl_at: int | None = None) -> dict[str, object]:
    rec = Recorder(TERRAIN)
    link = mav.MAVLink(None, srcSystem=1, srcComponent=1)

    def feed(msg: object) -> None:
        msg.pack(link)  # type: ignore[attr-defined]
        rec.feed(msg)

    seqs = nav_seqs(mission)
    mode = AUTO
    t = 0.0
    for seq in range(1, len(mission.items) + 1):
        if rtl_at is not None and seq >= rtl_at:
            mode = RTL  # the vehicle leaves AUTO: its MISSION_CURRENT stays where it was
        feed(mav.MAVLink_heartbeat_message(2, 3, 128 | 1, mode, 4, 3))
        feed(mav.MAVLink_mission_current_message(seq if mode == AUTO else rtl_at - 1,
                                                     0, 0, 2))  # fmt: skip
        x = 4.0 * max(seq - 1, 0)
        for _ in range(4):
            t += 0.25
            lat, lon, alt = enu_to_geodetic(ORIGIN, np.array([x, 0.0, 5.0]))
            feed(mav.MAVLink_global_position_int_message(
                int(t * 1000), round(float(lat) * 1e7), round(float(lon) * 1e7),
                round(float(alt + ORIGIN.alt_m) * 1e3), 5000, 0, 0, 0, 0))  # fmt: skip
        if mode == AUTO and seq in seqs and seq not in lost:
            feed(mav.MAVLink_mission_item_reached_message(seq))
    flight = rec.flight(planned_enu(mission, TERRAIN))
    report, _ = judge(flight, mission, solid=None, terrain=TERRAIN, limits=ValidationLimits())
    return report


def test_an_item_moved_past_counts_as_reached_when_its_message_was_lost() -> None:
    mission = _mission(8)
    seqs = nav_seqs(mission)
    report = _fly(mission, lost={seqs[2], seqs[5]})
    assert report["waypoints_reached"] == report["waypoints_total"] == 8
    report = _fly(mission, lost={seqs[-1]})  # the last waypoint: the RTL after it is current
    assert report["waypoints_reached"] == 8


def test_items_never_moved_past_are_not_reached() -> None:
    mission = _mission(8)
    seqs = nav_seqs(mission)
    report = _fly(mission, lost=set(), rtl_at=seqs[4])  # RTL before the 4th waypoint
    assert report["waypoints_reached"] == 4  # waypoints 1-4; the RTL came on the 5th
