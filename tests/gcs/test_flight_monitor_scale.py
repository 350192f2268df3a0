"""FlightMonitor at farm scale: a mission of 1500 plants is followed at the same cost per
telemetry message as one of 150 (each MISSION_CURRENT used to walk every plant and, for each
plant behind the current item, every record sprayed so far: ~1 ms a message at 1000 plants,
more than a vehicle sends at 4 Hz with `gcs sim --speedup 50`), and with the same result."""

from __future__ import annotations

import sys
from typing import Any

from pymavlink import mavutil
from test_fly import spray_mission

from gcs.mavlink.flight import FlightMonitor


def _messages(monitor: FlightMonitor) -> list[Any]:
    """Armed in AUTO, every item current twice, a position after each, the hovers reached
    except every third (a lost MISSION_ITEM_REACHED: MISSION_CURRENT moving on counts)."""
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = [mav.heartbeat_encode(2, 3, 128 | 1, 3, 4)]
    holds = [p.hold_seq for p in monitor.plants]
    lost = set(holds[::3])
    for seq in range(1, len(monitor.mission.items) + 1):
        for _ in range(2):
            out.append(mav.mission_current_encode(seq))
            out.append(mav.global_position_int_encode(seq * 500, 450000000, 76000000, 0,
                                                      5000, 0, 0, 0, 0))  # fmt: skip
        if seq in holds and seq not in lost:
            out.append(mav.mission_item_reached_encode(seq))
    for msg in out:
        msg.pack(mav)
    return out


_WINDOW = 120  # messages whose work is counted, at the end of the flight


def _follow(n_plants: int) -> tuple[int, FlightMonitor]:
    """Feed a whole flight; return the bytecode instructions the monitor ran for the last
    _WINDOW messages (and their status lines): a count, not a time, so a loaded machine cannot
    make it flaky."""
    monitor = FlightMonitor(spray_mission(n_plants), firmware="ardupilot")
    messages = _messages(monitor)
    counted = [0]

    def tracer(frame: Any, event: str, arg: Any) -> Any:
        frame.f_trace_opcodes = True
        if event == "opcode":
            counted[0] += 1
        return tracer

    for k, msg in enumerate(messages):
        traced = k >= len(messages) - _WINDOW
        if traced:
            sys.settrace(tracer)
        try:
            monitor.feed(msg, 0.0)
            if k % 8 == 0:
                monitor.status(0.0)  # the status line, once a second
        finally:
            sys.settrace(None)
    return counted[0], monitor


def test_work_per_message_does_not_grow_with_the_plants() -> None:
    small, _ = _follow(150)
    big, monitor = _follow(1500)
    # O(1) per message: the same work (x1.2 for what a bigger dict or number costs); walking
    # every plant on each MISSION_CURRENT was x10 and more
    assert big < 1.2 * small, (small, big)
    assert len(monitor.sprayed) == 1500 == len({r.seq for r in monitor.sprayed})
    assert [r.target_id for r in monitor.sprayed] == [p.target_id for p in monitor.plants]
    status = monitor.status(0.0)
    assert (status.sprayed, status.plants_total, status.litres_to_spray_l) == (1500, 1500, 0.0)


def test_litres_to_go_follow_the_plants_sprayed() -> None:
    monitor = FlightMonitor(spray_mission(40), firmware="ardupilot")
    mav = mavutil.mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def feed(msg: Any) -> None:
        msg.pack(mav)
        monitor.feed(msg, 0.0)

    feed(mav.heartbeat_encode(2, 3, 128 | 1, 3, 4))
    plants = monitor.plants
    feed(mav.mission_current_encode(plants[10].hold_seq + 1))  # 11 passed in AUTO
    feed(mav.mission_item_reached_encode(plants[10].hold_seq))  # once more: counted once
    feed(mav.mission_item_reached_encode(plants[20].hold_seq))  # ahead: reached, sprayed
    feed(mav.mission_current_encode(plants[3].hold_seq))  # back (a new start): nothing undone
    status = monitor.status(0.0)
    assert status.sprayed == 12
    assert status.litres_to_spray_l == round(0.1 * 28, 3)
    assert monitor.reached == [plants[10].hold_seq, plants[20].hold_seq]
