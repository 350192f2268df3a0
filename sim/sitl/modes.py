"""ArduCopter's flight modes as the SITL knows them: numbers, names and what each mode allows.

Numbers are ArduCopter's custom modes (ArduCopter/mode.h, `Mode::Number`). Which modes may arm
and which take a MAV_CMD_NAV_TAKEOFF from the ground follow each mode's `allows_arming` and
`has_user_takeoff` there: AUTO arms only with AUTO_OPTIONS bit 0 (AllowArming); RTL, LAND,
BRAKE and CIRCLE never arm; ALT_HOLD takes off only when horizontal navigation by the pilot is
acceptable (NAV_TAKEOFF param3 != 0).
"""

from __future__ import annotations

from typing import ClassVar

__all__ = ["Mode"]


class Mode:
    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17
    NAMES: ClassVar[dict[int, str]] = {
        0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND",
        17: "BRAKE",
    }  # fmt: skip
    ALL: ClassVar[frozenset[int]] = frozenset(NAMES)
    #: modes that arm from a ground station (AUTO only with AUTO_OPTIONS AllowArming)
    ARMABLE: ClassVar[frozenset[int]] = frozenset({STABILIZE, ALT_HOLD, GUIDED, LOITER})
    #: modes whose position controller holds where the vehicle stops (no pilot sticks here)
    HOLDING: ClassVar[frozenset[int]] = frozenset({STABILIZE, ALT_HOLD, LOITER, BRAKE})
    #: modes that take a MAV_CMD_NAV_TAKEOFF from the ground (ALT_HOLD: param3 != 0 only)
    USER_TAKEOFF: ClassVar[frozenset[int]] = frozenset({GUIDED, LOITER, ALT_HOLD})
    #: AUTO_OPTIONS bit 0
    AUTO_ALLOW_ARMING = 1
