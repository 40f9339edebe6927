"""Point Fast DDS at xr1's participant profile (a shared-memory segment big enough for images).

Must run before rclpy.init() in each process; importing xr1_msgs_py.qos (which every node
does to create its subscriptions) calls it. It changes nothing when the user already set
FASTRTPS_DEFAULT_PROFILES_FILE, when another RMW is selected, or when XR1_FASTDDS_PROFILE=0.
"""

from __future__ import annotations

import os
from pathlib import Path

PROFILE = Path(__file__).with_name("fastdds_profile.xml")


def configure_fastdds() -> bool:
    """Set FASTRTPS_DEFAULT_PROFILES_FILE to xr1's profile if nothing else is chosen."""
    if os.environ.get("XR1_FASTDDS_PROFILE", "1") == "0":
        return False
    if os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return False
    if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") or os.environ.get("FASTDDS_DEFAULT_PROFILES_FILE"):
        return False
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(PROFILE)
    return True
