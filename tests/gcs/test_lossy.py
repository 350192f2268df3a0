"""Uploads through a lossy loopback proxy: drops, duplicates and reordering, seeded.

The slow tests use the protocol's timing (250 ms item retry); the default ones scale the
timeouts to loopback (40 ms) so the same loss patterns run in seconds.
"""

from __future__ import annotations

import pytest
from lossy import Impairment, LossyProxy
from sitl_helpers import free_udp_port, running_sitl, survey

from gcs.mavlink.link import Link, Timing, upload_mission
from gcs.mavlink.verify import verify_mission
from gcs.mission.items import Mission
from sim.sitl.autopilot import AutopilotConfig

LOSSY = Impairment(drop=0.2, duplicate=0.05, reorder=0.05)
HARSH = Impairment(drop=0.3, duplicate=0.2, reorder=0.2)
FAST = Timing(ack_timeout_s=0.3, item_timeout_s=0.04, retries=10)
FAST_VEHICLE = AutopilotConfig(mission_item_timeout_s=0.04, mission_retries=40)


def lossy_upload(
    mission: Mission,
    imp: Impairment,
    seed: int,
    timing: Timing | None,
    vehicle: AutopilotConfig | None,
) -> None:
    port = free_udp_port()
    with (
        running_sitl(f"udpin:127.0.0.1:{port}", config=vehicle) as sitl,
        LossyProxy(("127.0.0.1", port), uplink=imp, downlink=imp, seed=seed) as proxy,
        Link(f"udpout:127.0.0.1:{proxy.port}") as link,
    ):
        link.wait_vehicle(10.0)
        result = upload_mission(link, mission, timing=timing)
        stored = sitl.ap.server.lists[0]
    verify_mission(mission, result.downloaded, firmware="ardupilot")  # as ArduPilot stores it
    assert proxy.stats["dropped"] > 0.5 * imp.drop * (proxy.stats["up"] + proxy.stats["down"])
    # what the vehicle stores is the mission, item by item, never a mix
    assert len(stored) == len(mission.items) + 1
    for seq, (sent, kept) in enumerate(zip(mission.items, stored[1:], strict=True), start=1):
        assert (kept.seq, kept.command) == (seq, sent.command)  # frames: verify_mission
        assert kept.x == (round(sent.lat_deg * 1e7) if sent.has_position else 0)


def test_100_items_at_20_percent_loss_each_way_scaled_timeouts() -> None:
    lossy_upload(survey(100), LOSSY, 1, FAST, FAST_VEHICLE)


@pytest.mark.parametrize("seed", [11])
def test_seeded_harsh_trials_never_corrupt_scaled_timeouts(seed: int) -> None:
    lossy_upload(survey(30), HARSH, seed, FAST, FAST_VEHICLE)


@pytest.mark.slow
def test_300_items_upload_and_verify_at_20_percent_loss_each_way() -> None:
    lossy_upload(survey(300), LOSSY, 1, None, None)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [21, 22, 23, 24, 25])
def test_repeated_seeded_trials_never_store_a_corrupted_mission(seed: int) -> None:
    lossy_upload(survey(60), HARSH, seed, Timing(retries=10), None)
