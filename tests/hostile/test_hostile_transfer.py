"""Any vehicle behaviour ends a transfer in success or a typed error within its deadline
(Hypothesis drives the state machines with fake time and a hostile vehicle's messages)."""

from __future__ import annotations

import os
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import TransferError
from gcs.mavlink.transfer import ClearTransfer, DownloadTransfer, TransferConfig, UploadTransfer
from gcs.mission.items import MissionItem

GCS = mavlink.MAVLink(None, 255, 190)
#: HOSTILE_EXAMPLES=5000 for a longer search than the default suite's
_EXAMPLES = int(os.environ.get("HOSTILE_EXAMPLES", "300"))
U16 = st.integers(min_value=0, max_value=65535)
U8 = st.integers(min_value=0, max_value=255)
MISSION_TYPE = st.sampled_from([0, 0, 0, 1, 2, 255])
SOURCE = st.sampled_from([(1, 1), (1, 1), (1, 1), (2, 1), (1, 190)])


def _item(seq: int, mission_type: int) -> Any:
    return MissionItem.waypoint(45.0, 7.6, 10.0).to_mavlink(
        GCS, seq=seq, target_system=255, target_component=190, mission_type=mission_type
    )


#: one message a hostile (or merely strange) vehicle may send, built from drawn numbers
vehicle_message = st.one_of(
    st.builds(lambda s, t: GCS.mission_request_int_encode(255, 190, s, t), U16, MISSION_TYPE),
    st.builds(lambda s, t: GCS.mission_request_encode(255, 190, s, t), U16, MISSION_TYPE),
    st.builds(lambda r, t: GCS.mission_ack_encode(255, 190, r, t), U8, MISSION_TYPE),
    st.builds(lambda n, t: GCS.mission_count_encode(255, 190, n, t), U16, MISSION_TYPE),
    st.builds(_item, U16, MISSION_TYPE),
    st.builds(lambda s: GCS.mission_current_encode(s, 0, 0, 0), U16),
    st.just(GCS.heartbeat_encode(2, 3, 0, 0, 4)),
)
#: the vehicle's script: (seconds of silence before, message or None for silence only, source)
script = st.lists(
    st.tuples(st.floats(min_value=0.0, max_value=3.0), st.one_of(st.none(), vehicle_message),
              SOURCE),
    max_size=60,
)  # fmt: skip


def _from(msg: Any, source: tuple[int, int]) -> Any:
    sender = mavlink.MAVLink(None, *source)
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_char(bytearray(msg.pack(sender)))


Step = tuple[float, Any, tuple[int, int]]


def _drive(transfer: Any, steps: list[Step], budget_s: float) -> float:
    """Feed the script, ticking every 50 ms as gcs.mavlink.link does, then keep ticking in silence;
    return the time the transfer ended."""
    now = 0.0
    transfer.start(now)
    for wait_s, msg, source in steps:
        until = now + wait_s
        while not transfer.done and now < until:
            now = min(now + 0.05, until)
            transfer.on_tick(now)
        if transfer.done:
            break
        if msg is not None:
            transfer.on_message(_from(msg, source), now)
    while not transfer.done and now < budget_s + 60.0:
        now += 0.05
        transfer.on_tick(now)
    return now


def _check(transfer: Any, ended_s: float, budget_s: float) -> None:
    assert transfer.done, "the transfer never ended"
    assert ended_s <= budget_s + 0.1, (ended_s, budget_s)
    assert transfer.error is None or isinstance(transfer.error, TransferError)
    if transfer.error is not None:
        assert str(transfer.error) and "\n" not in str(transfer.error)


CONFIG = TransferConfig(target_system=1, target_component=1)


@settings(max_examples=_EXAMPLES, deadline=None)
@given(n=st.integers(min_value=1, max_value=40), steps=script)
def test_an_upload_ends_within_its_deadline_whatever_the_vehicle_does(n, steps) -> None:
    items = [MissionItem.waypoint(45.0 + k * 1e-5, 7.6, 10.0) for k in range(n)]
    up = UploadTransfer(items, CONFIG, mav=GCS)
    budget = CONFIG.budget_s(n)
    _check(up, _drive(up, steps, budget), budget)


@settings(max_examples=_EXAMPLES, deadline=None)
@given(steps=script)
def test_a_download_ends_within_its_deadline_whatever_the_vehicle_does(steps) -> None:
    down = DownloadTransfer(CONFIG, mav=GCS)
    budget = CONFIG.budget_s(65535)  # the most any claimed count can earn
    ended = _drive(down, steps, budget)
    _check(down, ended, budget)
    if down.succeeded:
        assert len(down.items) == (down.count or 0)


@settings(max_examples=_EXAMPLES // 3, deadline=None)
@given(steps=script)
def test_a_clear_ends_whatever_the_vehicle_does(steps) -> None:
    clear = ClearTransfer(CONFIG, mav=GCS)
    budget = CONFIG.budget_s(0)
    _check(clear, _drive(clear, steps, budget), budget)
