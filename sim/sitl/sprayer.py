"""The SITL's own sprayer log: where and when the pump was switched, as the vehicle did it.

ArduPilot's sprayer (AC_Sprayer) sends nothing over MAVLink when it switches; a real vehicle
keeps this in its dataflash log. The SITL keeps it in memory (`Autopilot.spray_log`), so a
test that runs the SITL can check what was sprayed from the vehicle's side, not from what the
ground station believes.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SprayEvent"]


@dataclass(frozen=True, slots=True, kw_only=True)
class SprayEvent:
    """One pump switch: simulated time, on/off, whether the pump really runs (a dry tank does
    not), the mission seq that switched it (-1 outside a mission) and the vehicle's position."""

    t_s: float
    on: bool
    pumping: bool
    seq: int
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL
