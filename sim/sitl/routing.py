"""Which of the SITL's vehicles a received message is for (several autopilots on one link).

K vehicles in one SITL look to a ground station like K ArduCopter instances behind a MAVLink
router: one port, K system ids. ArduPilot's rule (libraries/GCS_MAVLink/MAVLink_routing.cpp,
`MAVLink_routing::check_and_forward`): a vehicle acts on a message that has no target_system
field, or target_system 0 (broadcast), or its own system id; with no other component behind
it, a message for its system id with any target_component is its own too (nothing to forward
it to). A message for a system id no vehicle here has is dropped. HEARTBEAT and other
untargeted messages reach every vehicle.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

__all__ = ["recipients", "target_system_of"]


def target_system_of(msg: Any) -> int | None:
    """The message's target_system (None when the message has no such field)."""
    value = getattr(msg, "target_system", None)
    if value is None:
        return None
    try:
        return int(value)
    except (TypeError, ValueError):
        return None


def recipients(msg: Any, sysids: Sequence[int]) -> list[int]:
    """Indexes into `sysids` of the vehicles that handle `msg` (see the module docstring)."""
    target = target_system_of(msg)
    if target is None or target == 0:
        return list(range(len(sysids)))
    return [i for i, sysid in enumerate(sysids) if sysid == target]
