"""The firmware the SITL presents itself as: ArduCopter 4.5.7, an official release.

AUTOPILOT_VERSION carries `flight_sw_version` as major << 24 | minor << 16 | patch << 8 | type
(FIRMWARE_VERSION_TYPE_OFFICIAL = 255), and `flight_custom_version` as the first 8 characters
of the git hash (GCS_MAVLINK::send_autopilot_version); the banner a ground station sees after
PARAM_REQUEST_LIST (GCS_MAVLINK::send_banner) names the same version.
"""

from __future__ import annotations

__all__ = ["BANNER", "FLIGHT_SW_VERSION", "GIT_HASH", "VERSION", "VERSION_TEXT"]

VERSION = (4, 5, 7)
FIRMWARE_TYPE_OFFICIAL = 255
GIT_HASH = "2a3dc4b7"  # 8 hex characters, as ArduPilot reports its git hash (not the real tag's)
FLIGHT_SW_VERSION = (
    (VERSION[0] << 24) | (VERSION[1] << 16) | (VERSION[2] << 8) | FIRMWARE_TYPE_OFFICIAL
)
VERSION_TEXT = f"ArduCopter V{VERSION[0]}.{VERSION[1]}.{VERSION[2]} ({GIT_HASH})"
BANNER = (VERSION_TEXT, "spray-gcs SITL (simulated vehicle)", "Frame: QUAD/X")
