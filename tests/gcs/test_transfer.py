"""The transfer state machines with fake time: scripted vehicles, loss, repeats, reordering."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.errors import (
    TransferCancelledError,
    TransferError,
    TransferRejectedError,
    TransferTimeoutError,
    TransferUnconfirmedError,
    VehicleBusyError,
)
from gcs.mavlink.transfer import (
    MISSION_RESULT_TEXT,
    ClearTransfer,
    DownloadTransfer,
    TransferConfig,
    UploadTransfer,
    firmware_from_heartbeat,
)
from gcs.mavlink.verify import item_differences
from gcs.mission.items import MissionItem
from sim.sitl.mission_server import MissionServer

GCS = mavlink.MAVLink(None, 255, 190)
VEHICLE = mavlink.MAVLink(None, 1, 1)
CONFIG = TransferConfig(target_system=1, target_component=1)


def wire(msg: object, sender: mavlink.MAVLink) -> object:
    """Pack and parse a message, as the radio would: sets src system/component."""
    buf = msg.pack(sender)  # type: ignore[attr-defined]
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    return parser.parse_char(bytearray(buf))


def items(n: int) -> list[MissionItem]:
    out = [MissionItem.takeoff(10.0)]
    for i in range(1, n):
        out.append(MissionItem.waypoint(45.0 + i * 1e-5, 7.6 + i * 2e-5, 10.0 + i % 7, hold_s=1.0))
    return out


def same(
    sent: list[MissionItem], got: tuple[MissionItem, ...], firmware: str = "ardupilot"
) -> bool:
    """Every item of `got` is what `firmware` stores for the item sent (verification by meaning)."""
    if len(sent) != len(got):
        return False
    pairs = enumerate(zip(sent, got, strict=True))
    return not any(item_differences(a, b, firmware=firmware, seq=i) for i, (a, b) in pairs)


def from_vehicle(make: str, *args: object) -> object:
    return wire(getattr(VEHICLE, f"{make}_encode")(*args), VEHICLE)


class Clock:
    def __init__(self) -> None:
        self.now_s = 0.0


def run_pair(
    transfer: UploadTransfer | DownloadTransfer,
    server: MissionServer,
    *,
    loss: float = 0.0,
    dup: float = 0.0,
    seed: int = 0,
    max_time_s: float = 600.0,
) -> float:
    """Run a transfer against the vehicle-side server over a lossy in-memory channel."""
    rng = np.random.default_rng(seed)
    clock = Clock()
    to_vehicle = [wire(m, GCS) for m in transfer.start(clock.now_s)]
    to_gcs: list[object] = []
    step_s = 0.01
    while not transfer.done and clock.now_s < max_time_s:

        def channel(msgs: list[object]) -> list[object]:
            out = [m for m in msgs if rng.random() >= loss]
            out += [m for m in out if rng.random() < dup]
            rng.shuffle(out)
            return out

        delivered_v, to_vehicle = channel(to_vehicle), []
        for msg in delivered_v:
            to_gcs += [wire(m, VEHICLE) for m in server.handle(msg, clock.now_s)]
        to_gcs += [wire(m, VEHICLE) for m in server.tick(clock.now_s)]
        delivered_g, to_gcs = channel(to_gcs), []
        for msg in delivered_g:
            to_vehicle += [wire(m, GCS) for m in transfer.on_message(msg, clock.now_s)]
        to_vehicle += [wire(m, GCS) for m in transfer.on_tick(clock.now_s)]
        clock.now_s += step_s
    return clock.now_s


def test_upload_then_download_round_trip() -> None:
    server = MissionServer(mav=VEHICLE)
    sent = items(20)
    progress: list[tuple[int, int]] = []
    up = UploadTransfer(sent, CONFIG, mav=GCS)
    up.progress = lambda d, t: progress.append((d, t))
    run_pair(up, server)
    assert up.succeeded, up.error
    assert progress[-1] == (20, 20)
    assert len(server.lists[0]) == 20
    down = DownloadTransfer(CONFIG, mav=GCS)
    run_pair(down, server)
    assert down.succeeded, down.error
    got = down.items
    assert len(got) == 20
    assert same(sent[1:], got[1:])


@pytest.mark.parametrize("seed", range(6))
def test_lossy_duplicating_reordering_channel_never_corrupts(seed: int) -> None:
    server = MissionServer(mav=VEHICLE, retries=40)
    sent = items(60)
    up = UploadTransfer(sent, TransferConfig(retries=40), mav=GCS)
    run_pair(up, server, loss=0.2, dup=0.2, seed=seed)
    # the final ACCEPTED may be lost: ArduPilot then answers our repeated last item with
    # MISSION_ERROR, and only the download below can tell (as gcs.mavlink.link's verification does)
    assert up.succeeded or isinstance(up.error, TransferUnconfirmedError), up.error
    down = DownloadTransfer(TransferConfig(retries=40), mav=GCS)
    run_pair(down, server, loss=0.2, dup=0.2, seed=seed + 100)
    assert down.succeeded, down.error
    assert same(sent[1:], down.items[1:])


def test_upload_resends_count_until_the_first_request_then_times_out() -> None:
    up = UploadTransfer(items(3), CONFIG, mav=GCS)
    out = up.start(0.0)
    assert [m.get_type() for m in out] == ["MISSION_COUNT"]
    assert out[0].count == 3
    assert up.on_tick(1.0) == []  # before the 1500 ms timeout
    resent = 0
    t = 0.0
    while not up.done:
        t += 1.5
        resent += sum(m.get_type() == "MISSION_COUNT" for m in up.on_tick(t))
    assert resent == 5
    assert isinstance(up.error, TransferTimeoutError)
    assert "MISSION_COUNT" in str(up.error)


def test_upload_answers_requests_in_any_order_and_legacy_requests() -> None:
    sent = items(4)
    up = UploadTransfer(sent, CONFIG, mav=GCS)
    up.start(0.0)
    for seq in (0, 1, 0, 3, 2):
        (reply,) = up.on_message(from_vehicle("mission_request_int", 255, 190, seq, 0), 0.1)
        assert reply.get_type() == "MISSION_ITEM_INT" and reply.seq == seq
        assert MissionItem.from_mavlink(reply).matches(sent[seq])
    # a vehicle with MISSION_INT asking with the legacy request (ArduPilot) gets the INT item
    (answer,) = up.on_message(from_vehicle("mission_request", 255, 190, 2, 0), 0.2)
    assert answer.get_type() == "MISSION_ITEM_INT" and answer.seq == 2
    assert answer.x == round(sent[2].lat_deg * 1e7) and answer.y == round(sent[2].lon_deg * 1e7)
    up.on_message(from_vehicle("mission_ack", 255, 190, 0, 0), 0.3)
    assert up.succeeded


def test_upload_to_a_vehicle_without_mission_int_answers_legacy_with_legacy() -> None:
    sent = items(3)
    up = UploadTransfer(sent, TransferConfig(mission_int=False), mav=GCS)
    up.start(0.0)
    (legacy,) = up.on_message(from_vehicle("mission_request", 255, 190, 2, 0), 0.2)
    assert legacy.get_type() == "MISSION_ITEM" and legacy.seq == 2
    assert math.isclose(legacy.x, sent[2].lat_deg, abs_tol=1e-5)
    (modern,) = up.on_message(from_vehicle("mission_request_int", 255, 190, 1, 0), 0.2)
    assert modern.get_type() == "MISSION_ITEM_INT"
    # the retransmission after a timeout answers as the vehicle last asked: legacy
    up.on_message(from_vehicle("mission_request", 255, 190, 2, 0), 0.3)
    (again,) = up.on_tick(2.0)
    assert again.get_type() == "MISSION_ITEM" and again.seq == 2
    down = DownloadTransfer(TransferConfig(mission_int=False), mav=GCS)
    down.start(0.0)
    (req,) = down.on_message(from_vehicle("mission_count", 255, 190, 1, 0), 0.0)
    assert req.get_type() == "MISSION_REQUEST" and req.seq == 0
    item = from_vehicle("mission_item", 255, 190, 0, 3, 16, 0, 1, 0, 0, 0, 0, 45.0, 7.6, 10.0, 0)
    (ack,) = down.on_message(item, 0.1)
    assert ack.get_type() == "MISSION_ACK" and down.succeeded
    assert down.items[0].lat_deg == pytest.approx(45.0)


def test_upload_ignores_other_systems_and_other_mission_types() -> None:
    up = UploadTransfer(items(2), CONFIG, mav=GCS)
    up.start(0.0)
    other = mavlink.MAVLink(None, 7, 1)
    msg = wire(other.mission_request_int_encode(255, 190, 0, 0), other)
    assert up.on_message(msg, 0.1) == []
    assert up.on_message(from_vehicle("mission_request_int", 255, 190, 0, 1), 0.1) == []
    assert up.on_message(from_vehicle("mission_ack", 255, 190, 3, 1), 0.1) == []
    assert not up.done


def test_upload_ignores_a_stale_accept_before_the_last_item() -> None:
    up = UploadTransfer(items(3), CONFIG, mav=GCS)
    up.start(0.0)
    up.on_message(from_vehicle("mission_request_int", 255, 190, 0, 0), 0.1)
    up.on_message(from_vehicle("mission_ack", 255, 190, 0, 0), 0.2)
    assert not up.done


def test_upload_request_beyond_count_is_a_protocol_error() -> None:
    up = UploadTransfer(items(3), CONFIG, mav=GCS)
    up.start(0.0)
    (ack,) = up.on_message(from_vehicle("mission_request_int", 255, 190, 3, 0), 0.1)
    assert ack.get_type() == "MISSION_ACK"
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert type(up.error) is TransferError and "item 3" in str(up.error)


@pytest.mark.parametrize("result", sorted(MISSION_RESULT_TEXT))
def test_every_ack_error_is_a_typed_rejection(result: int) -> None:
    up = UploadTransfer(items(3), CONFIG, mav=GCS)
    up.start(0.0)
    if result != mavlink.MAV_MISSION_INVALID_SEQUENCE:  # not fatal while sending: see below
        up.on_message(from_vehicle("mission_request_int", 255, 190, 0, 0), 0.1)
    up.on_message(from_vehicle("mission_ack", 255, 190, result, 0), 0.2)
    assert isinstance(up.error, TransferRejectedError)
    assert up.error.result == result
    assert up.error.result_name == mavlink.enums["MAV_MISSION_RESULT"][result].name
    if result == mavlink.MAV_MISSION_DENIED:
        assert isinstance(up.error, VehicleBusyError)
        assert "another ground station is uploading to the vehicle" in str(up.error)
    else:
        assert MISSION_RESULT_TEXT[result] in str(up.error)
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    down.on_message(from_vehicle("mission_ack", 255, 190, result, 0), 0.1)
    if result in (1, 13, 15):  # answers to an earlier upload: MISSION_REQUEST_LIST never gets them
        assert not down.done
        (req,) = down.on_message(from_vehicle("mission_count", 255, 190, 1, 0), 0.2)
        for k in range(3):  # two may be late answers to the upload; the third is a refusal
            down.on_message(from_vehicle("mission_ack", 255, 190, result, 0), 0.3 + 0.01 * k)
    assert isinstance(down.error, TransferRejectedError) and down.error.result == result


def test_upload_timeout_after_items_resends_the_last_item() -> None:
    up = UploadTransfer(items(2), CONFIG, mav=GCS)
    up.start(0.0)
    up.on_message(from_vehicle("mission_request_int", 255, 190, 0, 0), 0.0)
    up.on_message(from_vehicle("mission_request_int", 255, 190, 1, 0), 0.0)
    (again,) = up.on_tick(1.6)
    assert again.get_type() == "MISSION_ITEM_INT" and again.seq == 1
    up.on_message(from_vehicle("mission_ack", 255, 190, 0, 0), 1.7)
    assert up.succeeded


def test_cancel_sends_cancelled_ack() -> None:
    up = UploadTransfer(items(3), CONFIG, mav=GCS)
    up.start(0.0)
    (ack,) = up.cancel(0.1)
    assert ack.get_type() == "MISSION_ACK" and ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert isinstance(up.error, TransferCancelledError)
    assert up.cancel(0.2) == []
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    down.cancel(0.1)
    assert isinstance(down.error, TransferCancelledError)


def test_download_ignores_wrong_sequence_and_rerequests_after_250_ms() -> None:
    down = DownloadTransfer(CONFIG, mav=GCS)
    (req_list,) = down.start(0.0)
    assert req_list.get_type() == "MISSION_REQUEST_LIST"
    (req,) = down.on_message(from_vehicle("mission_count", 255, 190, 2, 0), 0.0)
    assert req.get_type() == "MISSION_REQUEST_INT" and req.seq == 0
    # a stray item 1 while waiting for 0 is ignored; a repeated count too
    stray = items(2)[1].to_mavlink(VEHICLE, seq=1, target_system=255, target_component=190)
    assert down.on_message(wire(stray, VEHICLE), 0.1) == []
    assert down.on_message(from_vehicle("mission_count", 255, 190, 2, 0), 0.1) == []
    assert down.on_tick(0.2) == []
    (again,) = down.on_tick(0.26)
    assert again.seq == 0
    first = items(2)[0].to_mavlink(VEHICLE, seq=0, target_system=255, target_component=190)
    (req1,) = down.on_message(wire(first, VEHICLE), 0.3)
    assert req1.seq == 1
    assert down.on_message(wire(first, VEHICLE), 0.31) == []  # a repeated item 0
    (ack,) = down.on_message(wire(stray, VEHICLE), 0.35)
    assert ack.get_type() == "MISSION_ACK" and ack.type == 0
    assert down.succeeded and len(down.items) == 2


def test_download_times_out_after_five_item_retries() -> None:
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    down.on_message(from_vehicle("mission_count", 255, 190, 5, 0), 0.0)
    t, requests = 0.0, 0
    while not down.done:
        t += 0.25
        requests += len(down.on_tick(t))
    assert requests == 5
    assert isinstance(down.error, TransferTimeoutError) and "item 0 of 5" in str(down.error)


def test_download_resumes_with_known_items() -> None:
    server = MissionServer(mav=VEHICLE)
    up = UploadTransfer(items(10), CONFIG, mav=GCS)
    run_pair(up, server)
    first = DownloadTransfer(CONFIG, mav=GCS)
    run_pair(first, server)
    known = {seq: first.items[seq] for seq in range(0, 10, 2)}
    down = DownloadTransfer(CONFIG, mav=GCS, known=known)
    requested: list[int] = []
    down.start(0.0)
    out = down.on_message(from_vehicle("mission_count", 255, 190, 10, 0), 0.0)
    while out and out[0].get_type() == "MISSION_REQUEST_INT":
        requested.append(out[0].seq)
        (reply,) = server.handle(wire(out[0], GCS), 0.0)
        out = down.on_message(wire(reply, VEHICLE), 0.0)
    assert requested == [1, 3, 5, 7, 9]
    assert down.succeeded and len(down.items) == 10


def test_empty_download_acks_at_once() -> None:
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    (ack,) = down.on_message(from_vehicle("mission_count", 255, 190, 0, 0), 0.0)
    assert ack.get_type() == "MISSION_ACK"
    assert down.succeeded and down.items == ()


def test_clear_retries_until_ack() -> None:
    clear = ClearTransfer(TransferConfig(mission_type=1), mav=GCS)
    (msg,) = clear.start(0.0)
    assert msg.get_type() == "MISSION_CLEAR_ALL" and msg.mission_type == 1
    (again,) = clear.on_tick(1.5)
    assert again.get_type() == "MISSION_CLEAR_ALL"
    clear.on_message(from_vehicle("mission_ack", 255, 190, 0, 1), 1.6)
    assert clear.succeeded


@pytest.mark.parametrize(("autopilot", "firmware"), [(3, "ardupilot"), (12, "px4"), (0, "generic")])
def test_firmware_from_heartbeat(autopilot: int, firmware: str) -> None:
    hb = from_vehicle("heartbeat", 2, autopilot, 0, 0, 0)
    assert firmware_from_heartbeat(hb) == firmware


def test_config_is_validated() -> None:
    with pytest.raises(TransferError):
        TransferConfig(mission_type=5)
    with pytest.raises(TransferError):
        TransferConfig(item_timeout_s=0.0)


def stored_matches(stored: tuple[object, ...], sent: list[MissionItem], firmware: str) -> bool:
    back = []
    for s in stored:
        msg = VEHICLE.mission_item_int_encode(
            0, 0, s.seq, s.frame, s.command, 0, int(s.autocontinue), s.param1,  # type: ignore[attr-defined]
            s.param2, s.param3, s.param4, s.x, s.y, s.z, 0,  # type: ignore[attr-defined]
        )  # fmt: skip
        back.append(MissionItem.from_mavlink(msg))
    return same(sent, tuple(back), firmware)


@settings(max_examples=25, deadline=None)
@given(
    n=st.integers(min_value=0, max_value=25),
    loss=st.floats(min_value=0.0, max_value=0.5),
    dup=st.floats(min_value=0.0, max_value=0.5),
    seed=st.integers(min_value=0, max_value=2**16),
)
def test_property_transfer_succeeds_exactly_or_fails_typed(
    n: int, loss: float, dup: float, seed: int
) -> None:
    """Over any lossy, duplicating, reordering channel an upload to a PX4-like vehicle (which
    switches lists only once complete) either stores exactly the mission or ends with a
    TransferError, and the vehicle then holds the old mission or (when only the final
    acknowledgement was lost) exactly the new one, never a mix."""
    server = MissionServer(mav=VEHICLE, flavour="px4")
    before = items(3)
    run_pair(UploadTransfer(before, CONFIG, mav=GCS), server)
    kept = server.lists[0]
    sent = items(n) if n else []
    up = UploadTransfer(sent, TransferConfig(retries=8), mav=GCS)
    run_pair(up, server, loss=loss, dup=dup, seed=seed, max_time_s=120.0)
    assert up.done
    stored = server.lists[0]
    if up.succeeded:
        assert stored_matches(stored, sent, "px4")
    else:
        assert isinstance(up.error, TransferError)
        assert stored == kept or stored_matches(stored, sent, "px4")


def test_invalid_sequence_while_sending_is_not_fatal() -> None:
    """ArduPilot answers a duplicated item with INVALID_SEQUENCE and keeps requesting."""
    sent = items(3)
    up = UploadTransfer(sent, CONFIG, mav=GCS)
    up.start(0.0)
    up.on_message(from_vehicle("mission_request", 255, 190, 0, 0), 0.1)
    up.on_message(from_vehicle("mission_request", 255, 190, 1, 0), 0.2)
    assert up.on_message(from_vehicle("mission_ack", 255, 190, 13, 0), 0.25) == []
    assert not up.done
    (item,) = up.on_message(from_vehicle("mission_request", 255, 190, 2, 0), 0.3)
    assert item.get_type() == "MISSION_ITEM_INT" and item.seq == 2
    up.on_message(from_vehicle("mission_ack", 255, 190, 0, 0), 0.4)
    assert up.succeeded


def test_a_vehicle_that_rerequests_forever_hits_the_overall_deadline() -> None:
    """Requests keep coming (so no retry timer ever fires): the deadline still ends it."""
    config = TransferConfig()
    up = UploadTransfer(items(4), config, mav=GCS)
    up.start(0.0)
    budget = config.budget_s(4)
    assert budget == pytest.approx(16.0)  # 10 s + 1.5 s per item
    t = 0.0
    while not up.done:
        t += 0.1
        up.on_message(from_vehicle("mission_request", 255, 190, int(t * 10) % 2, 0), t)
        out = up.on_tick(t)
    assert t == pytest.approx(budget, abs=0.11)
    assert isinstance(up.error, TransferTimeoutError)
    assert "did not finish within 16 s" in str(up.error)
    assert [m.get_type() for m in out] == ["MISSION_ACK"]  # the vehicle is told: cancelled
    assert out[0].type == mavlink.MAV_MISSION_OPERATION_CANCELLED


def test_a_dripping_download_ends_at_the_capped_deadline() -> None:
    """A vehicle claiming 65535 items and sending one every 200 ms is cut off at 600 s."""
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    (req,) = down.on_message(from_vehicle("mission_count", 255, 190, 65535, 0), 0.0)
    t = 0.0
    while not down.done:
        t += 0.2
        seq = len(down.received)
        item = items(2)[1].to_mavlink(VEHICLE, seq=seq, target_system=255, target_component=190)
        down.on_message(wire(item, VEHICLE), t)
        down.on_tick(t)
    assert t == pytest.approx(600.0, abs=0.21)
    assert isinstance(down.error, TransferTimeoutError)
    assert "65535 items" in str(down.error) and "did not finish within 600 s" in str(down.error)


def test_denied_download_names_the_other_ground_station() -> None:
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    down.on_message(from_vehicle("mission_ack", 255, 190, mavlink.MAV_MISSION_DENIED, 0), 0.1)
    assert isinstance(down.error, VehicleBusyError)
    assert "receiving a mission from another ground station" in str(down.error)


def test_error_after_the_last_item_is_unconfirmed_not_rejected() -> None:
    """ArduPilot answers our repeat of the last item (its ACCEPTED was lost) with MISSION_ERROR:
    stored or not, only a download can tell."""
    up = UploadTransfer(items(2), CONFIG, mav=GCS)
    up.start(0.0)
    up.on_message(from_vehicle("mission_request", 255, 190, 0, 0), 0.1)
    up.on_message(from_vehicle("mission_request", 255, 190, 1, 0), 0.2)
    (repeat,) = up.on_tick(1.8)  # the ACCEPTED never came
    assert repeat.seq == 1
    up.on_message(from_vehicle("mission_ack", 255, 190, mavlink.MAV_MISSION_ERROR, 0), 1.9)
    assert isinstance(up.error, TransferUnconfirmedError)
    early = UploadTransfer(items(3), CONFIG, mav=GCS)
    early.start(0.0)
    early.on_message(from_vehicle("mission_request", 255, 190, 0, 0), 0.1)
    early.on_message(from_vehicle("mission_ack", 255, 190, mavlink.MAV_MISSION_ERROR, 0), 0.2)
    assert isinstance(early.error, TransferRejectedError)  # mid-upload: a real rejection


def test_a_late_error_ack_from_the_upload_does_not_fail_the_verification_download() -> None:
    """A duplicated item that reached ArduPilot after the upload ended gets MISSION_ERROR; it
    can arrive in the middle of the verification download and must not end it."""
    down = DownloadTransfer(CONFIG, mav=GCS)
    down.start(0.0)
    (req,) = down.on_message(from_vehicle("mission_count", 255, 190, 2, 0), 0.0)
    assert req.seq == 0
    assert down.on_message(from_vehicle("mission_ack", 255, 190, 1, 0), 0.01) == []
    item = items(2)[0].to_mavlink(VEHICLE, seq=0, target_system=255, target_component=190)
    (req,) = down.on_message(wire(item, VEHICLE), 0.02)
    assert req.seq == 1 and not down.done
    for k in range(3):  # but a vehicle that keeps answering with errors is refusing
        down.on_message(from_vehicle("mission_ack", 255, 190, 1, 0), 0.03 + k * 0.01)
    assert down.done and isinstance(down.error, TransferRejectedError)
