"""Which vehicle on the link is the operator's drone: system k when the link carries several,
the one vehicle when it carries one (whatever its SYSID_THISMAV), an error naming the ids heard
when drone k has no vehicle."""

from __future__ import annotations

import pytest

from gcs.errors import GcsError
from gcs.tui.vehicles import system_for


def test_one_vehicle_on_the_link_is_every_drone() -> None:
    assert system_for(2, (1,)) is None  # its own radio: whichever vehicle answers
    assert system_for(1, ()) is None  # nobody yet: the wait for the vehicle says so


def test_drone_k_is_system_k_when_several_share_the_link() -> None:
    assert system_for(2, (1, 2, 3)) == 2
    with pytest.raises(GcsError, match=r"drone 4: the link carries vehicles 1, 2, 3 but none"):
        system_for(4, (1, 2, 3))
